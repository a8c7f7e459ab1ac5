//! Muscle path geometry: straight lines between points on segments, arcs
//! wrapping a circle centred on a hinge, and paths that end on such an arc.
//!
//! A wrap `wrap JOINT radius R cw|ccw` between an origin P and an insertion
//! Q (positions relative to the circle's centre) follows the circle in the
//! declared direction sigma. With theta the angle from P to Q measured in
//! that direction and gaps = acos(R/|P|) + acos(R/|Q|) (the angles between
//! each point and its tangent point), the arc angle is theta - gaps; the
//! path is straight when that is negative, which is exactly when the line
//! P-Q misses the circle. theta is taken in (0, 2 pi], not as atan2's
//! principal value: an arc then continues smoothly past half a circle
//! between P and Q (a principal value would snap it to a straight line
//! through the circle). The one jump left, at theta = 2 pi, lies beyond an
//! arc of more than half the circle, which `check` refuses; `check` also
//! sweeps every muscle's length and moment arm for jumps
//! (`continuity.rs`).

use super::Ctx;
use super::mechanics::JointGeom;
use super::sanity::{GeomCheck, PathCheck};
use crate::diag::Diagnostic;
use crate::ir::Switch;
use crate::ir::expr::{Func, Node, NodeId};
use crate::syntax::ast::*;
use crate::units::Dim;
use std::collections::HashMap;

/// A point (x, y) in the path's frame.
type Xy = (NodeId, NodeId);

/// A wrapping circle, in the coordinates of the path's frame.
#[derive(Clone, Copy)]
struct Circle {
    cx: NodeId,
    cy: NodeId,
    r: NodeId,
}

/// What the wrap needs from the point before it.
struct WrapStart {
    /// Origin relative to the centre, its distance, tangent length and gap angle.
    px: NodeId,
    py: NodeId,
    tp: NodeId,
    ap: NodeId,
    sigma: f64,
    circle: Circle,
    joint: usize,
    /// The check that the origin lies outside the circle.
    outside: usize,
}

/// The path being built: its length so far, last point, and the straight
/// segments and circles to check against each other.
struct PathState {
    total: NodeId,
    prev: (NodeId, NodeId),
    segments: Vec<(Xy, Xy, Span)>,
    circles: Vec<(Circle, String)>,
}

impl Ctx<'_> {
    /// A condition `expr > 0` checked over the whole range by `sanity`.
    pub(super) fn check(&mut self, expr: NodeId, message: String, span: Span, help: &str) -> usize {
        self.check_if(expr, message, span, help, Vec::new())
    }

    /// A check that only means something where the checks `requires` hold
    /// (an arc angle, where both points lie outside the circle).
    fn check_if(
        &mut self,
        expr: NodeId,
        message: String,
        span: Span,
        help: &str,
        requires: Vec<usize>,
    ) -> usize {
        self.geometry.push(GeomCheck {
            expr,
            message,
            span,
            help: help.to_string(),
            requires,
        });
        self.geometry.len() - 1
    }

    /// Registers a muscle's length and moment arms for the continuity sweep.
    pub(super) fn check_continuity(&mut self, m: &Muscle, length: NodeId, arms: Vec<NodeId>) {
        self.paths.push(PathCheck {
            muscle: m.name.name.clone(),
            span: m.path_span.unwrap_or(m.name.span),
            length,
            arms,
        });
    }

    /// A point on a segment, in the coordinates of the path's reference frame.
    fn seg_point(&mut self, seg: &Ident, at: &Point, frame: &str) -> Option<(NodeId, NodeId)> {
        if !self.mech.frames.contains_key(&seg.name) {
            let hint = super::names::closest(
                &seg.name,
                self.file.segments.iter().map(|s| s.name.name.as_str()),
            );
            let mut d = Diagnostic::error(format!("unknown segment `{}`", seg.name)).at(seg.span);
            if let Some(h) = hint {
                d = d.help(format!("did you mean `{h}`?"));
            }
            self.push(d);
            return None;
        }
        let (u, v) = self.point(at);
        let pose = self.pose_in(&seg.name, frame);
        Some(self.apply(pose, u, v))
    }

    /// Length of the whole path.
    pub(super) fn path_length(&mut self, m: &Muscle) -> Option<NodeId> {
        let name = &m.name.name;
        let Some(PathNode::Point { segment, at, .. }) = m.path.first() else {
            let span = m.path_span.unwrap_or(m.name.span);
            let d = if m.path.is_empty() {
                Diagnostic::error(format!("muscle `{name}` has no path"))
                    .at(m.name.span)
                    .help("add `path SEGMENT at D -> SEGMENT at D`")
            } else {
                Diagnostic::error("a path must start at a point on a segment").at(span)
            };
            self.push(d);
            return None;
        };
        // Everything is computed in the frame of the first point's segment:
        // lengths and angles are frame-invariant, and only relative joint
        // angles then appear (cheaper, simpler equations).
        let frame = segment.name.clone();
        let first = self.seg_point(segment, at, &frame)?;
        let mut st = PathState {
            total: self.dag.constant(0.0),
            prev: first,
            segments: Vec::new(),
            circles: Vec::new(),
        };
        let mut i = 1;
        while i < m.path.len() {
            match &m.path[i] {
                PathNode::Point { segment, at, span } => {
                    let p = self.seg_point(segment, at, &frame)?;
                    let d = self.distance(st.prev, p);
                    st.segments.push((st.prev, p, *span));
                    st.total = self.dag.add(st.total, d);
                    st.prev = p;
                    i += 1;
                }
                PathNode::Wrap {
                    joint,
                    radius,
                    dir,
                    span,
                } => {
                    let w = self.wrap_start(m, &st, joint, radius, *dir, *span, &frame)?;
                    st.circles.push((w.circle, joint.name.clone()));
                    let Some(next) = m.path.get(i + 1) else {
                        self.push(
                            Diagnostic::error(
                                "a wrap must be followed by a point or `SEGMENT on arc ...`",
                            )
                            .at(*span),
                        );
                        return None;
                    };
                    let l = match next {
                        PathNode::Point {
                            segment,
                            at,
                            span: nspan,
                        } => {
                            let q = self.seg_point(segment, at, &frame)?;
                            let l =
                                self.wrap_to_point(m, &w, st.prev, q, &joint.name, *span, *nspan);
                            st.prev = q;
                            l
                        }
                        PathNode::ArcEnd {
                            segment,
                            coordinate,
                            at,
                            span: aspan,
                        } => {
                            if i + 2 != m.path.len() {
                                self.push(
                                    Diagnostic::error("a path attached to an arc must end there")
                                        .at(*aspan),
                                );
                                return None;
                            }
                            self.wrap_to_arc(m, &w, segment, coordinate, at, *aspan, &frame)?
                        }
                        PathNode::Wrap { span, .. } => {
                            self.push(
                                Diagnostic::error(
                                    "two wraps in a row need a via point between them",
                                )
                                .at(*span),
                            );
                            return None;
                        }
                    };
                    st.total = self.dag.add(st.total, l);
                    i += 2;
                }
                PathNode::ArcEnd { span, .. } => {
                    self.push(Diagnostic::error("`on arc` must follow a `wrap`").at(*span));
                    return None;
                }
            }
        }
        if m.path.len() < 2 {
            self.push(
                Diagnostic::error(format!("the path of `{name}` needs at least two points"))
                    .at(m.path_span.unwrap_or(m.name.span)),
            );
            return None;
        }
        self.segments_clear_circles(name, &st);
        Some(st.total)
    }

    /// Every straight segment between two points must miss every wrapping
    /// circle of the same path (a line through a circle is a path through
    /// the bone it stands for).
    fn segments_clear_circles(&mut self, name: &str, st: &PathState) {
        for &(a, b, span) in &st.segments {
            for (c, joint) in &st.circles {
                let margin = self.segment_clearance(a, b, *c);
                self.check(
                    margin,
                    format!("a straight part of the path of `{name}` passes through the wrapping circle around `{joint}`"),
                    span,
                    "move the via point outside the circle, or wrap the path around it",
                );
            }
        }
    }

    /// Distance from the circle's centre to the segment a-b, minus the
    /// radius (slightly shrunk, so a tangent line counts as clear).
    fn segment_clearance(&mut self, a: (NodeId, NodeId), b: (NodeId, NodeId), c: Circle) -> NodeId {
        let ex = self.dag.sub(b.0, a.0);
        let ey = self.dag.sub(b.1, a.1);
        let wx = self.dag.sub(c.cx, a.0);
        let wy = self.dag.sub(c.cy, a.1);
        let e1 = self.dag.mul(ex, wx);
        let e2 = self.dag.mul(ey, wy);
        let dot = self.dag.add(e1, e2);
        let len2 = {
            let x2 = self.dag.powi(ex, 2);
            let y2 = self.dag.powi(ey, 2);
            self.dag.add(x2, y2)
        };
        let s = self.dag.div(dot, len2);
        // clamp(s, 0, 1) = (|s| - |s - 1| + 1) / 2: the nearest point of the segment.
        let one = self.dag.constant(1.0);
        let s1 = self.dag.sub(s, one);
        let abs_s = self.dag.func(Func::Abs, s);
        let abs_s1 = self.dag.func(Func::Abs, s1);
        let cl = self.dag.sub(abs_s, abs_s1);
        let cl = self.dag.add(cl, one);
        let half = self.dag.constant(0.5);
        let cl = self.dag.mul(cl, half);
        let nx = self.dag.mul(cl, ex);
        let ny = self.dag.mul(cl, ey);
        let dx = self.dag.sub(wx, nx);
        let dy = self.dag.sub(wy, ny);
        let dist = self.norm(dx, dy);
        let shrink = self.dag.constant(1.0 - 1e-9);
        let r = self.dag.mul(c.r, shrink);
        self.dag.sub(dist, r)
    }

    /// Resolves the joint and radius of a wrap and the origin's tangent.
    #[allow(clippy::too_many_arguments)]
    fn wrap_start(
        &mut self,
        m: &Muscle,
        st: &PathState,
        joint: &Ident,
        radius: &Expr,
        dir: WrapDir,
        span: Span,
        frame: &str,
    ) -> Option<WrapStart> {
        let name = &m.name.name;
        let Some(ji) = self
            .file
            .joints
            .iter()
            .position(|j| j.name.name == joint.name)
        else {
            let hint = super::names::closest(
                &joint.name,
                self.file.joints.iter().map(|j| j.name.name.as_str()),
            );
            let mut d = Diagnostic::error(format!("unknown joint `{}`", joint.name)).at(joint.span);
            if let Some(h) = hint {
                d = d.help(format!("did you mean `{h}`?"));
            }
            self.push(d);
            return None;
        };
        if self.file.joints[ji].kind != JointKind::Hinge {
            self.push(
                Diagnostic::error("a path can only wrap around a hinge joint").at(joint.span),
            );
            return None;
        }
        let (r, rv) = self.lower_value(radius, Dim::LENGTH, "a wrapping radius")?;
        if !(rv > 0.0) {
            self.push(Diagnostic::error("a wrapping radius must be positive").at(radius.span));
            return None;
        }
        let g: JointGeom = self.mech.joints[ji].clone();
        let jp = self.pose_in(&g.parent, frame);
        let (cx, cy) = self.apply(jp, g.pu, g.pv);
        let circle = Circle { cx, cy, r };
        let px = self.dag.sub(st.prev.0, cx);
        let py = self.dag.sub(st.prev.1, cy);
        let (tp, ap, out) = self.tangent_from(px, py, r);
        let outside = self.check(
            out,
            format!(
                "the path of `{name}` starts inside the wrapping circle around `{}`",
                joint.name
            ),
            span,
            "a wrap needs its origin outside the arc: make the radius smaller than the origin's distance from the joint",
        );
        Some(WrapStart {
            px,
            py,
            tp,
            ap,
            sigma: if dir == WrapDir::Ccw { 1.0 } else { -1.0 },
            circle,
            joint: ji,
            outside,
        })
    }

    /// Tangent length and gap angle from a point (relative to the centre)
    /// to a circle of radius r, and the margin by which it lies outside.
    fn tangent_from(&mut self, x: NodeId, y: NodeId, r: NodeId) -> (NodeId, NodeId, NodeId) {
        let d = self.norm(x, y);
        let t = self.tangent(d, r);
        let ratio = self.dag.div(r, d);
        let gap = self.dag.func(Func::Acos, ratio);
        // Outside by more than rounding: a point on the circle is
        // degenerate (no tangent), however the sum rounds.
        let tol = self.dag.constant(1.0 + 1e-9);
        let r_tol = self.dag.mul(r, tol);
        let out = self.dag.sub(d, r_tol);
        (t, gap, out)
    }

    /// A wrap from the previous point to a point: tangent, arc, tangent
    /// while the line between them would cross the circle, else straight.
    #[allow(clippy::too_many_arguments)]
    fn wrap_to_point(
        &mut self,
        m: &Muscle,
        w: &WrapStart,
        p: (NodeId, NodeId),
        q: (NodeId, NodeId),
        joint: &str,
        span: Span,
        qspan: Span,
    ) -> NodeId {
        let name = &m.name.name;
        let c = w.circle;
        let qx = self.dag.sub(q.0, c.cx);
        let qy = self.dag.sub(q.1, c.cy);
        let (tq, aq, out_q) = self.tangent_from(qx, qy, c.r);
        let q_outside = self.check(
            out_q,
            format!("the insertion of `{name}` lies on or inside the wrapping circle around `{joint}`"),
            qspan,
            "this geometry is degenerate (OpenSim returns NaN, MuJoCo a wrong length); if the path is attached to the arc, write `SEGMENT on arc straight at COORD = VALUE`",
        );
        let gaps = self.dag.add(w.ap, aq);
        let delta = self.arc_angle(w, qx, qy, gaps);
        let pi = self.dag.constant(std::f64::consts::PI);
        let room = self.dag.sub(pi, delta);
        let both_outside = vec![w.outside, q_outside];
        self.check_if(
            room,
            format!(
                "the path of `{name}` would wrap more than half of the circle around `{joint}`"
            ),
            span,
            "split the wrap with a via point, or check the wrap direction (cw/ccw)",
            both_outside.clone(),
        );
        let sw = self.add_switch(Switch {
            name: format!("{name}.wrapped"),
            zero_crossing: delta,
            guard: None,
            init_only: false,
            description: format!("the path of `{name}` touches the circle around `{joint}`"),
        });
        let arc = self.dag.mul(c.r, delta);
        let t = self.dag.add(w.tp, tq);
        let wrapped = self.dag.add(t, arc);
        let straight = self.distance(p, q);
        // The straight branch must clear the circle (it does by the choice
        // of window; checked so that no future change can break it unseen).
        let clear = self.segment_clearance(p, q, c);
        let one = self.dag.constant(1.0);
        let clear = self.dag.select(sw, one, clear);
        self.check_if(
            clear,
            format!(
                "the straight path of `{name}` passes through the wrapping circle around `{joint}`"
            ),
            span,
            "check the wrap direction (cw/ccw)",
            both_outside,
        );
        self.dag.select(sw, wrapped, straight)
    }

    /// Arc angle (negative when the path is straight) from the origin to
    /// the point (qx, qy), both relative to the centre: theta - gaps with
    /// theta in (0, 2 pi] (see the module comment).
    fn arc_angle(&mut self, w: &WrapStart, qx: NodeId, qy: NodeId, gaps: NodeId) -> NodeId {
        let a = self.dag.mul(w.px, qy);
        let b = self.dag.mul(w.py, qx);
        let cross = self.dag.sub(a, b);
        let a = self.dag.mul(w.px, qx);
        let b = self.dag.mul(w.py, qy);
        let dot = self.dag.add(a, b);
        // atan2 of the reversed vector lies in (-pi, pi]; adding pi gives
        // the angle in (0, 2 pi] without a cut inside the physical range.
        let s = self.dag.constant(-w.sigma);
        let y = self.dag.mul(s, cross);
        let x = self.dag.neg(dot);
        let reversed = self.dag.atan2(y, x);
        let pi = self.dag.constant(std::f64::consts::PI);
        let theta = self.dag.add(reversed, pi);
        self.dag.sub(theta, gaps)
    }

    /// A wrap from the previous point that ends attached to the arc of one
    /// of the joint's segments, straight at a given coordinate value.
    #[allow(clippy::too_many_arguments)]
    fn wrap_to_arc(
        &mut self,
        m: &Muscle,
        w: &WrapStart,
        segment: &Ident,
        coordinate: &Ident,
        at: &Expr,
        aspan: Span,
        frame: &str,
    ) -> Option<NodeId> {
        let name = &m.name.name;
        let g = self.mech.joints[w.joint].clone();
        let file = self.file;
        let joint = &file.joints[w.joint].name.name;
        if !self.mech.frames.contains_key(&segment.name) {
            self.push(
                Diagnostic::error(format!("unknown segment `{}`", segment.name)).at(segment.span),
            );
            return None;
        }
        if segment.name != g.child && segment.name != g.parent {
            self.push(
                Diagnostic::error(format!(
                    "the arc around `{joint}` belongs to one of its two segments"
                ))
                .at(segment.span),
            );
            return None;
        }
        let arc_angle = self.pose_in(&segment.name, frame).angle;
        let Some(ci) = self.coords.iter().position(|c| c.name == coordinate.name) else {
            self.push(
                Diagnostic::error(format!("`{}` is not a coordinate", coordinate.name))
                    .at(coordinate.span)
                    .help("name the coordinate at which the path is straight, e.g. `straight at theta = 180 deg`"),
            );
            return None;
        };
        let cdim = if self.file.joints[self.coords[ci].joint].kind == JointKind::Hinge {
            Dim::ANGLE
        } else {
            Dim::LENGTH
        };
        let (qref, _) = self.lower_value(at, cdim, "the coordinate at which the arc is empty")?;
        let mut map = HashMap::new();
        map.insert(Node::State(ci as u32), qref);
        let refs = self.dag.substitute(&[arc_angle, w.px, w.py, w.ap], &map);
        let (phi_r, px_r, py_r, ap_r) = (refs[0], refs[1], refs[2], refs[3]);
        let dphi = self.dag.sub(arc_angle, phi_r);
        // Rotation of the origin's direction since the reference (none when
        // it is fixed to the joint's frame).
        let dpsi = if px_r == w.px && py_r == w.py {
            self.dag.constant(0.0)
        } else {
            let a = self.dag.mul(px_r, w.py);
            let b = self.dag.mul(py_r, w.px);
            let cr = self.dag.sub(a, b);
            let a = self.dag.mul(px_r, w.px);
            let b = self.dag.mul(py_r, w.py);
            let dt = self.dag.add(a, b);
            self.dag.atan2(cr, dt)
        };
        let turn = self.dag.sub(dphi, dpsi);
        let s = self.dag.constant(w.sigma);
        let turn = self.dag.mul(s, turn);
        let dap = self.dag.sub(w.ap, ap_r);
        let delta = self.dag.sub(turn, dap);
        let tol = self.dag.constant(1e-9);
        let chk = self.dag.add(delta, tol);
        self.check_if(
            chk,
            format!(
                "the path of `{name}` would unwind past its attachment on the arc (it is straight at {} and wraps {})",
                self.src.text.get(at.span.start..at.span.end).unwrap_or("?"),
                if w.sigma > 0.0 { "counter-clockwise" } else { "clockwise" }
            ),
            aspan,
            "check the wrap direction (cw/ccw), the reference angle, or narrow the joint's `range`",
            vec![w.outside],
        );
        let arc = self.dag.mul(w.circle.r, delta);
        Some(self.dag.add(w.tp, arc))
    }

    pub(super) fn distance(&mut self, a: (NodeId, NodeId), b: (NodeId, NodeId)) -> NodeId {
        let dx = self.dag.sub(b.0, a.0);
        let dy = self.dag.sub(b.1, a.1);
        self.norm(dx, dy)
    }

    fn norm(&mut self, x: NodeId, y: NodeId) -> NodeId {
        let a = self.dag.powi(x, 2);
        let b = self.dag.powi(y, 2);
        let s = self.dag.add(a, b);
        self.dag.sqrt(s)
    }

    fn tangent(&mut self, d: NodeId, r: NodeId) -> NodeId {
        let d2 = self.dag.powi(d, 2);
        let r2 = self.dag.powi(r, 2);
        let s = self.dag.sub(d2, r2);
        self.dag.sqrt(s)
    }
}
