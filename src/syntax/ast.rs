//! The abstract syntax tree of a `.msk` file. Every node keeps the byte span
//! of its source text so that any later stage can point at it.

use crate::units::Unit;

/// Byte range in the source text.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub struct Span {
    pub start: usize,
    pub end: usize,
}

impl Span {
    pub fn new(start: usize, end: usize) -> Span {
        Span { start, end }
    }
    pub fn join(self, other: Span) -> Span {
        Span {
            start: self.start.min(other.start),
            end: self.end.max(other.end),
        }
    }
}

/// A name with where it was written.
#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    pub name: String,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    /// A number in SI (already scaled) with the unit it was written in.
    Number {
        value: f64,
        unit: Option<Unit>,
    },
    /// A name, possibly qualified: `theta`, `biceps.force`.
    Name(Vec<Ident>),
    Neg(Box<Expr>),
    Binary(BinOp, Box<Expr>, Box<Expr>),
    Call(Ident, Vec<Expr>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    pub kind: ExprKind,
    pub span: Span,
}

impl Expr {
    /// The dotted name if this expression is a bare name.
    pub fn as_name(&self) -> Option<String> {
        match &self.kind {
            ExprKind::Name(parts) => Some(
                parts
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join("."),
            ),
            _ => None,
        }
    }
}

/// A point in a segment's frame: distance along its axis, and optionally
/// across it (counter-clockwise side).
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub along: Expr,
    pub across: Option<Expr>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum GravityDir {
    Down,
    /// Direction of gravity rotated counter-clockwise from straight down.
    Angle(Expr),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Gravity {
    pub magnitude: Expr,
    pub direction: GravityDir,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ParamDecl {
    pub name: Ident,
    pub unit: Option<(Unit, Span)>,
    pub value: Option<Expr>,
    pub estimate: Option<Estimate>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    pub lower: Option<Expr>,
    pub upper: Option<Expr>,
    pub guess: Option<Expr>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct LetDecl {
    pub name: Ident,
    pub value: Expr,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Assign {
    pub name: Ident,
    pub value: Expr,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Subject {
    pub name: Ident,
    pub is_default: bool,
    pub values: Vec<Assign>,
    /// Parameters this subject did not measure: estimated for it, with
    /// bounds and a guess (the guess is its value until fitted).
    pub estimates: Vec<SubjectEstimate>,
    pub span: Span,
}

/// `estimate NAME in [LO, HI] guess G` inside a subject block.
#[derive(Clone, Debug, PartialEq)]
pub struct SubjectEstimate {
    pub name: Ident,
    pub estimate: Estimate,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum About {
    Com,
    Joint,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShapeKind {
    /// Rectangular bar, length along the axis and width across it.
    Bar,
    /// Solid cylinder along the axis (thesis Eqn 5.4).
    Cylinder,
    /// Thin rod.
    Rod,
}

#[derive(Clone, Debug, PartialEq)]
pub enum InertiaSpec {
    Value(Expr),
    Shape {
        kind: ShapeKind,
        args: Vec<(Ident, Expr)>,
        span: Span,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Inertia {
    pub spec: InertiaSpec,
    pub about: About,
    /// `check inertia ...`: compared with the inertia used, never used itself.
    pub check_only: bool,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Load {
    pub mass: Expr,
    pub at: Point,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SegmentBody {
    pub mass: Option<Expr>,
    pub com: Option<Point>,
    pub inertia: Vec<Inertia>,
    pub loads: Vec<Load>,
    pub drag: Option<Expr>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum SegmentKind {
    Fixed { angle: Option<Expr> },
    Moving(Box<SegmentBody>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    pub name: Ident,
    pub kind: SegmentKind,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Hinge,
    Slider,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitSide {
    Above,
    Below,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Limit {
    pub side: LimitSide,
    pub at: Expr,
    pub stiffness: Expr,
    pub damping: Option<Expr>,
    /// The damping acts only while moving further into the limit.
    pub only_entering: bool,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Coordinate {
    pub name: Ident,
    pub absolute: bool,
    pub start: Option<Expr>,
    pub velocity: Option<Expr>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: Ident,
    pub kind: JointKind,
    pub parent: Ident,
    pub child: Ident,
    pub at: Option<Point>,
    pub coordinate: Option<Coordinate>,
    pub offset: Option<Expr>,
    pub axis: Option<Expr>,
    pub range: Option<(Expr, Expr, Span)>,
    pub damping: Option<Expr>,
    pub friction: Option<Expr>,
    pub limits: Vec<Limit>,
    /// A constant torque (force for a slider).
    pub torque: Option<Expr>,
    /// A linear spring: (stiffness, rest position).
    pub spring: Option<(Expr, Expr)>,
    /// Exponential passive torques past a position.
    pub passive: Vec<Passive>,
    /// `flexion increases|decreases`: true when flexing raises the
    /// coordinate (muscle roles are checked against it).
    pub flexion: Option<(bool, Span)>,
    pub span: Span,
}

/// `passive above AT stiffness K curvature C`: past AT, the torque
/// -K (exp(C d) - 1) / C of the depth d (stiffness K at AT, growing
/// exponentially, Riener and Edrich style).
#[derive(Clone, Debug, PartialEq)]
pub struct Passive {
    pub side: LimitSide,
    pub at: Expr,
    pub stiffness: Expr,
    pub curvature: Expr,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrapDir {
    Cw,
    Ccw,
}

#[derive(Clone, Debug, PartialEq)]
pub enum PathNode {
    /// A point fixed on a segment.
    Point {
        segment: Ident,
        at: Point,
        span: Span,
    },
    /// A circle of the given radius centred on a joint; the path wraps it
    /// when it would otherwise cut through.
    Wrap {
        joint: Ident,
        radius: Expr,
        dir: WrapDir,
        span: Span,
    },
    /// The path ends on the wrapping arc itself, which is part of this
    /// segment; the arc is empty (path straight) at `coordinate = at`.
    ArcEnd {
        segment: Ident,
        coordinate: Ident,
        at: Expr,
        span: Span,
    },
}

impl PathNode {
    pub fn span(&self) -> Span {
        match self {
            PathNode::Point { span, .. }
            | PathNode::Wrap { span, .. }
            | PathNode::ArcEnd { span, .. } => *span,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MuscleKind {
    /// Parallel spring, damper and contractile element (thesis 4.2.3).
    ModifiedHill,
    /// Series spring with [damper || CE], all in parallel with a spring
    /// (thesis 4.2.1): one internal state.
    ClassicalHill,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Tendon {
    Rigid(Expr),
    Compliant { slack: Expr, stiffness: Expr },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Contractile {
    pub input: Ident,
    pub activation: Option<Expr>,
    /// `max F`: the input is an activation in [0, 1] and F the force at
    /// full activation (and optimal length); without it the input is a force.
    pub max: Option<Expr>,
    /// `force_length gaussian(...)` or `sarcomere(...)`.
    pub force_length: Option<Curve>,
    /// `force_velocity hill(...)`.
    pub force_velocity: Option<Curve>,
    pub span: Span,
}

/// A named characteristic curve with named arguments:
/// `gaussian(optimal = 200 mm, width = 60 mm)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Curve {
    pub kind: Ident,
    pub args: Vec<(Ident, Expr)>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Muscle {
    pub name: Ident,
    pub kind: MuscleKind,
    pub path: Vec<PathNode>,
    pub path_span: Option<Span>,
    pub tendon: Option<Tendon>,
    pub rest: Option<Expr>,
    pub spring: Option<Expr>,
    pub series: Option<(Expr, Expr)>,
    pub damper: Option<Expr>,
    pub contractile: Option<Contractile>,
    /// A constant contractile force (resting tone).
    pub tone: Option<Expr>,
    /// What the muscle is declared to do at joints (`flexes elbow`).
    pub roles: Vec<MuscleRole>,
    pub span: Span,
}

/// `flexes JOINT` or `extends JOINT` in a muscle.
#[derive(Clone, Debug, PartialEq)]
pub struct MuscleRole {
    pub flexes: bool,
    pub joint: Ident,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TorqueInput {
    pub name: Ident,
    pub unit: (Unit, Span),
    /// Written `force on` (where), rather than `torque on`: for a slider.
    pub force: Option<Span>,
    pub joint: Ident,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Sensor {
    pub name: Ident,
    pub value: Expr,
    pub offset: Option<Expr>,
    pub delay: Option<Expr>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Experiment {
    pub name: Ident,
    pub settings: Vec<Assign>,
    pub data: Option<(String, Span)>,
    pub duration: Option<Expr>,
    pub span: Span,
}

/// A whole `.msk` file.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct File {
    pub name: Option<Ident>,
    pub title: Option<String>,
    pub gravity: Vec<Gravity>,
    pub params: Vec<ParamDecl>,
    pub lets: Vec<LetDecl>,
    pub subjects: Vec<Subject>,
    pub segments: Vec<Segment>,
    pub joints: Vec<Joint>,
    pub muscles: Vec<Muscle>,
    pub torque_inputs: Vec<TorqueInput>,
    pub outputs: Vec<Expr>,
    pub sensors: Vec<Sensor>,
    pub experiments: Vec<Experiment>,
}
