//! `.msk` text to AST (pest), with spans on every node.

pub mod ast;
mod expected;

use crate::diag::{Diagnostic, Error, Result, Source};
use crate::units::{self, Unit};
use ast::*;
use pest::Parser;
use pest::iterators::Pair;
use pest::pratt_parser::{Assoc, Op, PrattParser};
use std::sync::{Arc, OnceLock};

#[derive(pest_derive::Parser)]
#[grammar = "../grammar/msk.pest"]
struct MskParser;

fn pratt() -> &'static PrattParser<Rule> {
    static P: OnceLock<PrattParser<Rule>> = OnceLock::new();
    P.get_or_init(|| {
        PrattParser::new()
            .op(Op::infix(Rule::add, Assoc::Left) | Op::infix(Rule::sub, Assoc::Left))
            .op(Op::infix(Rule::mul, Assoc::Left) | Op::infix(Rule::div, Assoc::Left))
            .op(Op::prefix(Rule::neg))
            .op(Op::infix(Rule::pow, Assoc::Right))
    })
}

/// Parses a whole file.
pub fn parse(source: &Arc<Source>) -> Result<File> {
    let mut pairs =
        MskParser::parse(Rule::file, &source.text).map_err(|e| pest_error(source, e))?;
    let file = pairs.next().ok_or_else(|| Error::msg("empty parse"))?;
    let mut b = Builder {
        errors: Vec::new(),
        depth: 0,
    };
    let ast = b.file(file);
    if b.errors.is_empty() {
        Ok(ast)
    } else {
        Err(Error::in_source(source, b.errors))
    }
}

/// Parses a value with an optional unit, as given to `--set` (`45deg`,
/// `1 kg`, `-0.2`). Returns the value in SI and the unit if one was written.
pub fn parse_quantity(text: &str) -> std::result::Result<(f64, Option<Unit>), String> {
    let mut pairs = MskParser::parse(Rule::quantity_only, text.trim()).map_err(|_| {
        format!("`{text}` is not a number with an optional unit (e.g. 45deg, 1 kg, 0.2)")
    })?;
    let whole = pairs.next().ok_or("empty value")?;
    let negative = whole.as_str().trim_start().starts_with('-');
    let q = whole
        .into_inner()
        .find(|p| p.as_rule() == Rule::quantity)
        .ok_or("no number")?;
    let mut b = Builder {
        errors: Vec::new(),
        depth: 0,
    };
    let (v, u) = b.quantity(q);
    if let Some(e) = b.errors.first() {
        return Err(e.message.clone());
    }
    Ok((if negative { -v } else { v }, u))
}

/// A `NAME=VALUE` argument (`--set theta=45deg`, `--rest theta=126deg`):
/// the name, the value in SI, the unit if one was written, and the text as
/// given (messages quote it). The command line parses each once. Two are
/// equal when their texts are (the rest follows from the text), so that
/// compile options holding them can key a cache.
#[derive(Clone, Debug)]
pub struct Assignment {
    pub name: String,
    pub value: f64,
    pub unit: Option<Unit>,
    pub text: String,
}

impl PartialEq for Assignment {
    fn eq(&self, other: &Assignment) -> bool {
        self.text == other.text
    }
}

impl Eq for Assignment {}

impl std::hash::Hash for Assignment {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.text.hash(h);
    }
}

impl std::fmt::Display for Assignment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

/// Splits `NAME=VALUE` at its first `=` (both sides trimmed); the one
/// splitter of the command line's `NAME=...` arguments.
pub fn split_assignment(text: &str) -> Option<(&str, &str)> {
    let (name, value) = text.split_once('=')?;
    Some((name.trim(), value.trim()))
}

/// Parses `NAME=VALUE` with an optional unit on the value.
pub fn parse_assignment(text: &str) -> std::result::Result<Assignment, String> {
    let (name, value) = split_assignment(text)
        .ok_or_else(|| "expected NAME=VALUE with a unit, e.g. theta=45deg".to_string())?;
    let (value, unit) = parse_quantity(value)?;
    Ok(Assignment {
        name: name.to_string(),
        value,
        unit,
        text: text.to_string(),
    })
}

/// Parses a unit on its own, as written in a CSV header (`deg`, `N m`).
pub fn parse_unit(text: &str) -> std::result::Result<Unit, String> {
    let mut pairs = MskParser::parse(Rule::unit_only, text.trim()).map_err(|_| {
        format!(
            "`{text}` is not a unit msk knows (known: {})",
            units::atom_names().collect::<Vec<_>>().join(", ")
        )
    })?;
    let whole = pairs.next().ok_or("empty unit")?;
    let u = whole
        .into_inner()
        .find(|p| p.as_rule() == Rule::unit)
        .ok_or("no unit")?;
    let mut b = Builder {
        errors: Vec::new(),
        depth: 0,
    };
    let unit = b.unit(u);
    match b.errors.first() {
        Some(e) => Err(e.message.clone()),
        None => Ok(unit),
    }
}

fn readable(rule: &Rule) -> String {
    match rule {
        Rule::EOI => "end of file".into(),
        Rule::ident => "a name".into(),
        Rule::expr | Rule::primary | Rule::quantity | Rule::number => "a value".into(),
        Rule::unit
        | Rule::unit_atom
        | Rule::qunit
        | Rule::qunit_atom
        | Rule::unit_paren
        | Rule::qunit_paren => "a unit".into(),
        Rule::string => "a quoted string".into(),
        Rule::point => "a position".into(),
        Rule::item => {
            "a declaration (param, estimate, subject, segment, joint, muscle, ...)".into()
        }
        Rule::header => "`model NAME`".into(),
        Rule::segment_item => "a segment property (mass, com, inertia, load, drag)".into(),
        Rule::joint_item => {
            "a joint property (coordinate, range, damping, friction, limit, ...)".into()
        }
        Rule::muscle_item => {
            "a muscle property (path, tendon, rest, spring, damper, contractile)".into()
        }
        Rule::experiment_item => "an experiment setting (NAME = VALUE, data, duration)".into(),
        Rule::assign => "`NAME = VALUE`".into(),
        Rule::infix | Rule::add | Rule::sub | Rule::mul | Rule::div | Rule::pow => {
            "an operator".into()
        }
        other => format!("{other:?}").replace('_', " "),
    }
}

fn pest_error(source: &Arc<Source>, e: pest::error::Error<Rule>) -> Error {
    use pest::error::{ErrorVariant, InputLocation};
    let (start, end) = match e.location {
        InputLocation::Pos(p) => (p, p + 1),
        InputLocation::Span((a, b)) => (a, b),
    };
    let (found_desc, odd_space) = found_at(&source.text, start);
    let found = source.text.get(start..).unwrap_or("");
    // What the parse expected at the farthest point it reached, in a few
    // words (re-parsed with pest's token tracking, only on this error path).
    let detail = match &e.variant {
        ErrorVariant::ParsingError { .. } => expected::expected(&source.text),
        ErrorVariant::CustomError { .. } => None,
    };
    if let Some((pos, what)) = detail
        && pos >= start
        && pos <= source.text.len()
    {
        return located_error(source, pos, &what);
    }
    let message = match &e.variant {
        ErrorVariant::ParsingError { positives, .. } if !positives.is_empty() => {
            let mut names: Vec<String> = positives.iter().map(readable).collect();
            names.sort();
            names.dedup();
            format!(
                "syntax error: expected {}, found {found_desc}",
                names.join(" or ")
            )
        }
        ErrorVariant::ParsingError { .. } => format!("syntax error: unexpected {found_desc}"),
        ErrorVariant::CustomError { message } if message.contains("limit reached") => {
            format!("syntax error: the text is nested too deeply to parse ({message})")
        }
        ErrorVariant::CustomError { message } => format!("syntax error: {message}"),
    };
    let end = end.min(source.text.len()).max(start);
    let mut d = Diagnostic::error(message)
        .at(Span::new(start, end))
        .label("here");
    if odd_space.is_some() {
        d = d.help("replace it with a plain space");
    } else if let Some(h) = number_help(found) {
        d = d.help(h);
    }
    Error::in_source(source, vec![d])
}

/// The hint for a number or a string where a statement should start.
fn number_help(found: &str) -> Option<&'static str> {
    let word: String = found.chars().take_while(|c| !c.is_whitespace()).collect();
    (word.chars().next().is_some_and(|c| c.is_ascii_digit()) || word.contains('"')).then_some(
        "statements start with a keyword; each number may be followed by a unit such as `m`, `kg`, `deg`",
    )
}

/// What was found at a byte offset, for a message: the word there, or
/// end of line / end of file, or an odd space named by its code point.
fn found_at(text: &str, start: usize) -> (String, Option<char>) {
    let found: String = text
        .get(start..)
        .unwrap_or("")
        .chars()
        .take_while(|c| !c.is_whitespace())
        .take(20)
        .collect();
    let next = text.get(start..).and_then(|s| s.chars().next());
    let odd_space = next.filter(|c| c.is_whitespace() && !matches!(c, ' ' | '\t' | '\r' | '\n'));
    let desc = match next {
        _ if !found.is_empty() => format!("`{found}`"),
        None => "end of file".to_string(),
        Some('\n' | '\r') => "end of line".to_string(),
        Some(c) if odd_space.is_some() => format!(
            "{} (U+{:04X}), which is not a space the language accepts",
            if c == '\u{a0}' {
                "a non-breaking space"
            } else {
                "a special space"
            },
            c as u32
        ),
        Some(c) => format!("`{c}`"),
    };
    (desc, odd_space)
}

/// A syntax error at `pos` naming the few alternatives that fit there.
fn located_error(source: &Arc<Source>, pos: usize, what: &[String]) -> Error {
    let (found, odd_space) = found_at(&source.text, pos);
    let expected = match what {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    };
    let end = (pos + 1).min(source.text.len()).max(pos);
    let mut d = Diagnostic::error(format!("syntax error: expected {expected}, found {found}"))
        .at(Span::new(pos, end))
        .label("here");
    if odd_space.is_some() {
        d = d.help("replace it with a plain space");
    } else if let Some(h) = number_help(source.text.get(pos..).unwrap_or("")) {
        d = d.help(h);
    }
    Error::in_source(source, vec![d])
}

struct Builder {
    errors: Vec<Diagnostic>,
    /// Nesting depth of the expression being built, counted so that no
    /// later stage (lowering, differentiation, dropping the tree) recurses
    /// deeper than `MAX_EXPR_DEPTH`.
    depth: usize,
}

/// The deepest expression tree accepted: operators chained in one
/// expression plus nested parentheses and calls. Far beyond any model, and
/// far below what a recursive walk can take on a 2 MB thread stack.
const MAX_EXPR_DEPTH: usize = 256;

/// The span of a node without the whitespace and comments pest may have
/// consumed after it, so that a caret covers just the node's own text.
fn span(p: &Pair<Rule>) -> Span {
    let s = p.as_span();
    let mut text = p.as_str();
    loop {
        let trimmed = text.trim_end();
        let last_line = trimmed.rsplit('\n').next().unwrap_or("");
        text = match last_line.find('#') {
            Some(i) if !last_line.contains('"') => &trimmed[..trimmed.len() - last_line.len() + i],
            _ => trimmed,
        };
        if text.len() == trimmed.len() {
            break;
        }
    }
    let end = if text.is_empty() {
        s.end()
    } else {
        s.start() + text.len()
    };
    Span::new(s.start(), end)
}

impl Builder {
    fn ident(&self, p: Pair<Rule>) -> Ident {
        Ident {
            name: p.as_str().to_string(),
            span: span(&p),
        }
    }

    fn file(&mut self, p: Pair<Rule>) -> File {
        let mut f = File::default();
        for item in p.into_inner() {
            let sp = span(&item);
            match item.as_rule() {
                Rule::header => {
                    let mut it = item.into_inner();
                    f.name = it.next().map(|i| self.ident(i));
                    f.title = it.next().map(|s| string_value(s));
                }
                Rule::gravity_decl => f.gravity.push(self.gravity(item, sp)),
                Rule::param_decl => f.params.push(self.param(item, sp, false)),
                Rule::estimate_decl => f.params.push(self.param(item, sp, true)),
                Rule::let_decl => {
                    let mut it = item.into_inner();
                    let name = self.ident(it.next().expect("grammar: let name"));
                    let value = self.expr(it.next().expect("grammar: let value"));
                    f.lets.push(LetDecl {
                        name,
                        value,
                        span: sp,
                    });
                }
                Rule::subject_block => f.subjects.push(self.subject(item, sp)),
                Rule::segment_decl => f.segments.push(self.segment(item)),
                Rule::joint_decl => f.joints.push(self.joint(item)),
                Rule::muscle_decl => f.muscles.push(self.muscle(item)),
                Rule::input_decl => f.torque_inputs.push(self.torque_input(item, sp)),
                Rule::output_decl => {
                    for q in item.into_inner() {
                        let e = self.qname(q);
                        f.outputs.push(e);
                    }
                }
                Rule::sensor_decl => f.sensors.push(self.sensor(item, sp)),
                Rule::experiment_block => f.experiments.push(self.experiment(item, sp)),
                _ => {}
            }
        }
        f
    }

    fn gravity(&mut self, item: Pair<Rule>, sp: Span) -> Gravity {
        let mut it = item.into_inner();
        let magnitude = self.expr(it.next().expect("grammar: gravity magnitude"));
        let direction = match it.next() {
            Some(dir) => {
                let mut d = dir.into_inner();
                match d.next().map(|k| k.as_rule()) {
                    Some(Rule::kw_angle) => {
                        GravityDir::Angle(self.expr(d.next().expect("grammar: gravity angle")))
                    }
                    _ => GravityDir::Down,
                }
            }
            None => GravityDir::Down,
        };
        Gravity {
            magnitude,
            direction,
            span: sp,
        }
    }

    /// `param NAME [UNIT] = VALUE`, or with `estimated` its bounds and guess.
    fn param(&mut self, item: Pair<Rule>, sp: Span, estimated: bool) -> ParamDecl {
        let mut name = None;
        let mut unit = None;
        let mut value = None;
        let mut est = Estimate {
            lower: None,
            upper: None,
            guess: None,
        };
        for c in item.into_inner() {
            match c.as_rule() {
                Rule::ident => name = Some(self.ident(c)),
                Rule::unit => {
                    let s = span(&c);
                    unit = Some((self.unit(c), s))
                }
                Rule::expr => value = Some(self.expr(c)),
                Rule::bounds | Rule::guess => self.estimate_part(c, &mut est),
                _ => {}
            }
        }
        ParamDecl {
            name: name.expect("grammar: param name"),
            unit,
            value,
            estimate: estimated.then_some(est),
            span: sp,
        }
    }

    fn subject(&mut self, item: Pair<Rule>, sp: Span) -> Subject {
        let mut name = None;
        let mut is_default = false;
        let mut values = Vec::new();
        let mut estimates = Vec::new();
        for c in item.into_inner() {
            match c.as_rule() {
                Rule::ident => name = Some(self.ident(c)),
                Rule::kw_default => is_default = true,
                Rule::assign => values.push(self.assign(c)),
                Rule::subject_estimate => estimates.push(self.subject_estimate(c)),
                _ => {}
            }
        }
        Subject {
            name: name.expect("grammar: subject name"),
            is_default,
            values,
            estimates,
            span: sp,
        }
    }

    fn torque_input(&mut self, item: Pair<Rule>, sp: Span) -> TorqueInput {
        let mut it = item.into_inner();
        let name = self.ident(it.next().expect("grammar: input name"));
        let u = it.next().expect("grammar: input unit");
        let us = span(&u);
        let unit = (self.unit(u), us);
        let kind = it.next().expect("grammar: input kind");
        let force = (kind.as_str() == "force").then(|| span(&kind));
        let joint = self.ident(it.next().expect("grammar: input joint"));
        TorqueInput {
            name,
            unit,
            force,
            joint,
            span: sp,
        }
    }

    fn sensor(&mut self, item: Pair<Rule>, sp: Span) -> Sensor {
        let mut name = None;
        let mut value = None;
        let mut offset = None;
        let mut delay = None;
        for c in item.into_inner() {
            match c.as_rule() {
                Rule::ident => name = Some(self.ident(c)),
                Rule::expr => value = Some(self.expr(c)),
                Rule::sensor_offset => offset = c.into_inner().next().map(|e| self.expr(e)),
                Rule::sensor_delay => delay = c.into_inner().next().map(|e| self.expr(e)),
                _ => {}
            }
        }
        Sensor {
            name: name.expect("grammar: sensor name"),
            value: value.expect("grammar: sensor value"),
            offset,
            delay,
            span: sp,
        }
    }

    fn experiment(&mut self, item: Pair<Rule>, sp: Span) -> Experiment {
        let mut name = None;
        let mut settings = Vec::new();
        let mut data = None;
        let mut duration = None;
        for c in item.into_inner() {
            match c.as_rule() {
                Rule::ident => name = Some(self.ident(c)),
                Rule::assign => settings.push(self.assign(c)),
                Rule::data_item => {
                    if let Some(s) = c.into_inner().next() {
                        let ss = span(&s);
                        data = Some((string_value(s), ss));
                    }
                }
                Rule::duration_item => duration = c.into_inner().next().map(|e| self.expr(e)),
                _ => {}
            }
        }
        Experiment {
            name: name.expect("grammar: experiment name"),
            settings,
            data,
            duration,
            span: sp,
        }
    }

    fn assign(&mut self, p: Pair<Rule>) -> Assign {
        let sp = span(&p);
        let mut it = p.into_inner();
        let name = self.ident(it.next().expect("grammar: assign name"));
        let value = self.expr(it.next().expect("grammar: assign value"));
        Assign {
            name,
            value,
            span: sp,
        }
    }

    fn point(&mut self, p: Pair<Rule>) -> Point {
        let sp = span(&p);
        let inner = p.into_inner().next().expect("grammar: point");
        match inner.as_rule() {
            Rule::tuple => {
                let mut it = inner.into_inner();
                let along = self.expr(it.next().expect("grammar: tuple x"));
                let across = it.next().map(|e| self.expr(e));
                Point {
                    along,
                    across,
                    span: sp,
                }
            }
            _ => Point {
                along: self.expr(inner),
                across: None,
                span: sp,
            },
        }
    }

    fn segment(&mut self, p: Pair<Rule>) -> Segment {
        let sp = span(&p);
        let mut it = p.into_inner();
        let name = self.ident(it.next().expect("grammar: segment name"));
        let spec = it.next().expect("grammar: segment spec");
        let kind = match spec.as_rule() {
            Rule::fixed_spec => SegmentKind::Fixed {
                angle: spec.into_inner().next().map(|e| self.expr(e)),
            },
            _ => {
                let mut body = SegmentBody {
                    mass: None,
                    com: None,
                    inertia: Vec::new(),
                    loads: Vec::new(),
                    drag: None,
                };
                for c in spec.into_inner() {
                    let csp = span(&c);
                    match c.as_rule() {
                        Rule::mass_item => {
                            let e = self.expr(c.into_inner().next().expect("grammar: mass"));
                            if body.mass.is_some() {
                                self.errors
                                    .push(Diagnostic::error("mass given twice").at(csp));
                            }
                            body.mass = Some(e);
                        }
                        Rule::com_item => {
                            body.com =
                                Some(self.point(c.into_inner().next().expect("grammar: com")))
                        }
                        Rule::inertia_item | Rule::check_item => {
                            let check_only = c.as_rule() == Rule::check_item;
                            let mut ci = c.into_inner();
                            let spec = self.inertia_spec(ci.next().expect("grammar: inertia spec"));
                            let about = match ci
                                .next()
                                .and_then(|a| a.into_inner().next())
                                .map(|r| r.as_str().to_string())
                            {
                                Some(s) if s == "com" => About::Com,
                                _ => About::Joint,
                            };
                            body.inertia.push(Inertia {
                                spec,
                                about,
                                check_only,
                                span: csp,
                            });
                        }
                        Rule::load_item => {
                            let mut li = c.into_inner();
                            let mass = self.expr(li.next().expect("grammar: load mass"));
                            let at = self.point(li.next().expect("grammar: load point"));
                            body.loads.push(Load {
                                mass,
                                at,
                                span: csp,
                            });
                        }
                        Rule::drag_item => body.drag = c.into_inner().next().map(|e| self.expr(e)),
                        _ => {}
                    }
                }
                SegmentKind::Moving(Box::new(body))
            }
        };
        Segment {
            name,
            kind,
            span: sp,
        }
    }

    fn inertia_spec(&mut self, p: Pair<Rule>) -> InertiaSpec {
        let inner = p.into_inner().next().expect("grammar: inertia spec inner");
        match inner.as_rule() {
            Rule::shape => {
                let sp = span(&inner);
                let mut it = inner.into_inner();
                let kind = match it.next().map(|k| k.as_str().to_string()).as_deref() {
                    Some("bar") => ShapeKind::Bar,
                    Some("rod") => ShapeKind::Rod,
                    _ => ShapeKind::Cylinder,
                };
                let args = it
                    .map(|a| {
                        let mut ai = a.into_inner();
                        let k = self.ident(ai.next().expect("grammar: arg name"));
                        let v = self.expr(ai.next().expect("grammar: arg value"));
                        (k, v)
                    })
                    .collect();
                InertiaSpec::Shape {
                    kind,
                    args,
                    span: sp,
                }
            }
            _ => InertiaSpec::Value(self.expr(inner)),
        }
    }

    fn joint(&mut self, p: Pair<Rule>) -> Joint {
        let sp = span(&p);
        let mut it = p.into_inner();
        let name = self.ident(it.next().expect("grammar: joint name"));
        let kind = match it.next().map(|k| k.as_str().to_string()).as_deref() {
            Some("slider") => JointKind::Slider,
            _ => JointKind::Hinge,
        };
        let parent = self.ident(it.next().expect("grammar: parent"));
        let child = self.ident(it.next().expect("grammar: child"));
        let mut j = Joint {
            name,
            kind,
            parent,
            child,
            at: None,
            coordinate: None,
            offset: None,
            axis: None,
            range: None,
            damping: None,
            friction: None,
            limits: Vec::new(),
            torque: None,
            spring: None,
            passive: Vec::new(),
            flexion: None,
            span: sp,
        };
        for c in it {
            let csp = span(&c);
            match c.as_rule() {
                Rule::point => j.at = Some(self.point(c)),
                Rule::coordinate_item => {
                    let mut name = None;
                    let mut absolute = false;
                    let mut start = None;
                    let mut velocity = None;
                    for cc in c.into_inner() {
                        match cc.as_rule() {
                            Rule::ident => name = Some(self.ident(cc)),
                            Rule::kw_absolute => absolute = true,
                            Rule::coord_start => {
                                start = cc.into_inner().next().map(|e| self.expr(e))
                            }
                            Rule::coord_velocity => {
                                velocity = cc.into_inner().next().map(|e| self.expr(e))
                            }
                            _ => {}
                        }
                    }
                    j.coordinate = Some(Coordinate {
                        name: name.expect("grammar: coordinate"),
                        absolute,
                        start,
                        velocity,
                        span: csp,
                    });
                }
                Rule::offset_item => j.offset = c.into_inner().next().map(|e| self.expr(e)),
                Rule::axis_item => j.axis = c.into_inner().next().map(|e| self.expr(e)),
                Rule::range_item => {
                    let mut ri = c.into_inner();
                    let lo = self.expr(ri.next().expect("grammar: range lo"));
                    let hi = self.expr(ri.next().expect("grammar: range hi"));
                    j.range = Some((lo, hi, csp));
                }
                Rule::damping_item => j.damping = c.into_inner().next().map(|e| self.expr(e)),
                Rule::friction_item => j.friction = c.into_inner().next().map(|e| self.expr(e)),
                Rule::torque_item => j.torque = c.into_inner().next().map(|e| self.expr(e)),
                Rule::joint_spring_item => {
                    let mut si = c.into_inner();
                    let k = self.expr(si.next().expect("grammar: spring k"));
                    let rest = self.expr(si.next().expect("grammar: spring rest"));
                    j.spring = Some((k, rest));
                }
                Rule::flexion_item => {
                    let increases = c
                        .into_inner()
                        .next()
                        .is_some_and(|k| k.as_str() == "increases");
                    if j.flexion.is_some() {
                        self.errors.push(
                            Diagnostic::error(format!(
                                "joint `{}` says twice which way flexion goes",
                                j.name.name
                            ))
                            .at(csp),
                        );
                    }
                    j.flexion = Some((increases, csp));
                }
                Rule::passive_item => {
                    let mut pi = c.into_inner();
                    let side = match pi.next().map(|s| s.as_str().to_string()).as_deref() {
                        Some("below") => LimitSide::Below,
                        _ => LimitSide::Above,
                    };
                    let at = self.expr(pi.next().expect("grammar: passive at"));
                    let stiffness = self.expr(pi.next().expect("grammar: passive k"));
                    let curvature = self.expr(pi.next().expect("grammar: passive c"));
                    j.passive.push(Passive {
                        side,
                        at,
                        stiffness,
                        curvature,
                        span: csp,
                    });
                }
                Rule::limit_item => {
                    let mut li = c.into_inner();
                    let side = match li.next().map(|s| s.as_str().to_string()).as_deref() {
                        Some("below") => LimitSide::Below,
                        _ => LimitSide::Above,
                    };
                    let at = self.expr(li.next().expect("grammar: limit at"));
                    let stiffness = self.expr(li.next().expect("grammar: limit k"));
                    let damping = li.next().map(|e| self.expr(e));
                    let only_entering = li
                        .next()
                        .is_some_and(|w| w.as_rule() == Rule::when_entering);
                    j.limits.push(Limit {
                        side,
                        at,
                        stiffness,
                        damping,
                        only_entering,
                        span: csp,
                    });
                }
                _ => {}
            }
        }
        j
    }

    fn muscle(&mut self, p: Pair<Rule>) -> Muscle {
        let sp = span(&p);
        let mut it = p.into_inner();
        let name = self.ident(it.next().expect("grammar: muscle name"));
        let kind = match it.next().map(|k| k.as_str().to_string()).as_deref() {
            Some("classical_hill") => MuscleKind::ClassicalHill,
            _ => MuscleKind::ModifiedHill,
        };
        let mut m = Muscle {
            name,
            kind,
            path: Vec::new(),
            path_span: None,
            tendon: None,
            rest: None,
            spring: None,
            series: None,
            damper: None,
            contractile: None,
            tone: None,
            roles: Vec::new(),
            span: sp,
        };
        for c in it {
            let csp = span(&c);
            match c.as_rule() {
                Rule::path_item => {
                    if m.path_span.is_some() {
                        self.errors.push(
                            Diagnostic::error(format!("muscle `{}` has two paths", m.name.name))
                                .at(csp),
                        );
                    }
                    m.path_span = Some(csp);
                    m.path = c.into_inner().map(|n| self.path_node(n)).collect();
                }
                Rule::tendon_item => {
                    let t = c.into_inner().next().expect("grammar: tendon");
                    m.tendon = Some(match t.as_rule() {
                        Rule::tendon_rigid => Tendon::Rigid(
                            self.expr(t.into_inner().next().expect("grammar: tendon len")),
                        ),
                        _ => {
                            let mut ti = t.into_inner();
                            let slack = self.expr(ti.next().expect("grammar: slack"));
                            let stiffness = self.expr(ti.next().expect("grammar: tendon k"));
                            Tendon::Compliant { slack, stiffness }
                        }
                    });
                }
                Rule::rest_item => m.rest = c.into_inner().next().map(|e| self.expr(e)),
                Rule::spring_item => m.spring = c.into_inner().next().map(|e| self.expr(e)),
                Rule::series_item => {
                    let mut si = c.into_inner();
                    let k = self.expr(si.next().expect("grammar: series k"));
                    let rest = self.expr(si.next().expect("grammar: series rest"));
                    m.series = Some((k, rest));
                }
                Rule::damper_item => m.damper = c.into_inner().next().map(|e| self.expr(e)),
                Rule::contractile_item => m.contractile = Some(self.contractile(c)),
                Rule::tone_item => m.tone = c.into_inner().next().map(|e| self.expr(e)),
                Rule::role_item => {
                    let mut ri = c.into_inner();
                    let flexes = ri.next().is_some_and(|k| k.as_str() == "flexes");
                    let joint = self.ident(ri.next().expect("grammar: role joint"));
                    m.roles.push(MuscleRole {
                        flexes,
                        joint,
                        span: csp,
                    });
                }
                _ => {}
            }
        }
        m
    }

    /// `in [LO, HI]` or `guess G` of an estimate (declaration or subject).
    fn estimate_part(&mut self, c: Pair<Rule>, est: &mut Estimate) {
        match c.as_rule() {
            Rule::bounds => {
                let mut b = c.into_inner();
                est.lower = b.next().map(|e| self.expr(e));
                est.upper = b.next().map(|e| self.expr(e));
            }
            Rule::guess => est.guess = c.into_inner().next().map(|e| self.expr(e)),
            _ => {}
        }
    }

    fn subject_estimate(&mut self, p: Pair<Rule>) -> SubjectEstimate {
        let sp = span(&p);
        let mut name = None;
        let mut estimate = Estimate {
            lower: None,
            upper: None,
            guess: None,
        };
        for c in p.into_inner() {
            match c.as_rule() {
                Rule::ident => name = Some(self.ident(c)),
                Rule::bounds | Rule::guess => self.estimate_part(c, &mut estimate),
                _ => {}
            }
        }
        SubjectEstimate {
            name: name.expect("grammar: subject estimate name"),
            estimate,
            span: sp,
        }
    }

    /// `contractile input NAME [max F] [force_length C] [force_velocity C]
    /// [activation T]`, options in any order, each at most once.
    fn contractile(&mut self, p: Pair<Rule>) -> Contractile {
        let sp = span(&p);
        let mut ci = p.into_inner();
        let input = self.ident(ci.next().expect("grammar: ce input"));
        let mut ce = Contractile {
            input,
            activation: None,
            max: None,
            force_length: None,
            force_velocity: None,
            span: sp,
        };
        for o in ci {
            let osp = span(&o);
            let rule = o.as_rule();
            let inner = o.into_inner().next().expect("grammar: ce option value");
            let (slot_taken, what) = match rule {
                Rule::ce_max => (ce.max.is_some(), "max"),
                Rule::ce_activation => (ce.activation.is_some(), "activation"),
                Rule::ce_force_length => (ce.force_length.is_some(), "force_length"),
                _ => (ce.force_velocity.is_some(), "force_velocity"),
            };
            if slot_taken {
                self.errors.push(
                    Diagnostic::error(format!(
                        "`{what}` is given twice for contractile input `{}`",
                        ce.input.name
                    ))
                    .at(osp),
                );
            }
            match rule {
                Rule::ce_max => ce.max = Some(self.expr(inner)),
                Rule::ce_activation => ce.activation = Some(self.expr(inner)),
                Rule::ce_force_length => ce.force_length = Some(self.curve(inner)),
                _ => ce.force_velocity = Some(self.curve(inner)),
            }
        }
        ce
    }

    fn curve(&mut self, p: Pair<Rule>) -> Curve {
        let sp = span(&p);
        let mut it = p.into_inner();
        let kind = self.ident(it.next().expect("grammar: curve name"));
        let args = it
            .map(|a| {
                let mut ai = a.into_inner();
                let k = self.ident(ai.next().expect("grammar: arg name"));
                let v = self.expr(ai.next().expect("grammar: arg value"));
                (k, v)
            })
            .collect();
        Curve {
            kind,
            args,
            span: sp,
        }
    }

    fn path_node(&mut self, p: Pair<Rule>) -> PathNode {
        let sp = span(&p);
        match p.as_rule() {
            Rule::wrap_node => {
                let mut it = p.into_inner();
                let joint = self.ident(it.next().expect("grammar: wrap joint"));
                let radius = self.expr(it.next().expect("grammar: wrap radius"));
                let dir = match it.next().map(|d| d.as_str().to_string()).as_deref() {
                    Some("ccw") => WrapDir::Ccw,
                    _ => WrapDir::Cw,
                };
                PathNode::Wrap {
                    joint,
                    radius,
                    dir,
                    span: sp,
                }
            }
            Rule::arc_end => {
                let mut it = p.into_inner();
                let segment = self.ident(it.next().expect("grammar: arc segment"));
                let coordinate = self.ident(it.next().expect("grammar: arc coordinate"));
                let at = self.expr(it.next().expect("grammar: arc at"));
                PathNode::ArcEnd {
                    segment,
                    coordinate,
                    at,
                    span: sp,
                }
            }
            _ => {
                let mut it = p.into_inner();
                let segment = self.ident(it.next().expect("grammar: path segment"));
                let at = self.point(it.next().expect("grammar: path point"));
                PathNode::Point {
                    segment,
                    at,
                    span: sp,
                }
            }
        }
    }

    fn qname(&mut self, p: Pair<Rule>) -> Expr {
        let sp = span(&p);
        let parts = p.into_inner().map(|i| self.ident(i)).collect();
        Expr {
            kind: ExprKind::Name(parts),
            span: sp,
        }
    }

    fn expr(&mut self, p: Pair<Rule>) -> Expr {
        let sp = span(&p);
        // Each operator may add a level to the tree; parentheses and calls
        // nest through here.
        let levels = 1 + p
            .clone()
            .into_inner()
            .filter(|q| {
                matches!(
                    q.as_rule(),
                    Rule::add | Rule::sub | Rule::mul | Rule::div | Rule::pow | Rule::neg
                )
            })
            .count();
        if self.depth + levels > MAX_EXPR_DEPTH {
            if !self
                .errors
                .iter()
                .any(|d| d.message.starts_with("expression nested too deeply"))
            {
                self.errors.push(
                    Diagnostic::error(format!(
                        "expression nested too deeply: more than {MAX_EXPR_DEPTH} levels of operators, parentheses and calls"
                    ))
                    .at(sp)
                    .help("split it into `let` definitions"),
                );
            }
            return Expr {
                kind: ExprKind::Number {
                    value: f64::NAN,
                    unit: None,
                },
                span: sp,
            };
        }
        self.depth += levels;
        let e = self.expr_tree(p);
        self.depth -= levels;
        e
    }

    fn expr_tree(&mut self, p: Pair<Rule>) -> Expr {
        let pairs = p.into_inner();
        // The closures below need &mut self; pest's Pratt parser takes three
        // separate closures, so route them through a RefCell.
        let cell = std::cell::RefCell::new(self);
        pratt()
            .map_primary(|prim| cell.borrow_mut().primary(prim))
            .map_prefix(|op, rhs| {
                let sp = span(&op).join(rhs.span);
                Expr {
                    kind: ExprKind::Neg(Box::new(rhs)),
                    span: sp,
                }
            })
            .map_infix(|lhs, op, rhs| {
                let bop = match op.as_rule() {
                    Rule::add => BinOp::Add,
                    Rule::sub => BinOp::Sub,
                    Rule::mul => BinOp::Mul,
                    Rule::div => BinOp::Div,
                    _ => BinOp::Pow,
                };
                let sp = lhs.span.join(rhs.span);
                Expr {
                    kind: ExprKind::Binary(bop, Box::new(lhs), Box::new(rhs)),
                    span: sp,
                }
            })
            .parse(pairs)
    }

    fn primary(&mut self, p: Pair<Rule>) -> Expr {
        let sp = span(&p);
        match p.as_rule() {
            Rule::quantity => {
                let (value, unit) = self.quantity(p);
                Expr {
                    kind: ExprKind::Number { value, unit },
                    span: sp,
                }
            }
            Rule::qname => self.qname(p),
            Rule::call => {
                let mut it = p.into_inner();
                let f = self.ident(it.next().expect("grammar: call name"));
                let args = it.map(|a| self.expr(a)).collect();
                Expr {
                    kind: ExprKind::Call(f, args),
                    span: sp,
                }
            }
            Rule::expr => self.expr(p),
            _ => Expr {
                kind: ExprKind::Number {
                    value: f64::NAN,
                    unit: None,
                },
                span: sp,
            },
        }
    }

    fn quantity(&mut self, p: Pair<Rule>) -> (f64, Option<Unit>) {
        let mut it = p.into_inner();
        let num = it.next().expect("grammar: number");
        let nsp = span(&num);
        let value: f64 = match num.as_str().parse() {
            Ok(v) => v,
            Err(_) => {
                self.errors
                    .push(Diagnostic::error(format!("`{}` is not a number", num.as_str())).at(nsp));
                0.0
            }
        };
        if !value.is_finite() {
            self.errors.push(
                Diagnostic::error(format!("`{}` is too large for a number", num.as_str())).at(nsp),
            );
        }
        match it.next() {
            Some(u) => {
                let usp = span(&u);
                let unit = self.unit(u);
                let si = value * unit.scale;
                if value.is_finite() && !si.is_finite() {
                    self.errors.push(
                        Diagnostic::error(format!(
                            "`{} {}` is too large for a number in SI units",
                            num.as_str(),
                            unit.text
                        ))
                        .at(nsp.join(usp)),
                    );
                }
                (si, Some(unit))
            }
            None => (value, None),
        }
    }

    /// `a * b` (or `a / b`), with an error when an exponent overflows.
    fn unit_combine(&mut self, a: &Unit, b: &Unit, divide: bool, sp: Span) -> Unit {
        let dim = if divide {
            a.dim.checked_div(b.dim)
        } else {
            a.dim.checked_mul(b.dim)
        };
        if dim.is_none() {
            self.errors
                .push(Diagnostic::error("unit exponent too large").at(sp));
        }
        if divide { a.div(b) } else { a.mul(b) }
    }

    fn unit(&mut self, p: Pair<Rule>) -> Unit {
        let text = p.as_str().to_string();
        let mut acc = Unit::dimensionless();
        for part in p.into_inner() {
            let psp = span(&part);
            match part.as_rule() {
                Rule::unit_product | Rule::qunit_product => {
                    let u = self.unit_product(part);
                    acc = self.unit_combine(&acc, &u, false, psp);
                }
                Rule::unit_div | Rule::qunit_div => {
                    let inner = part.into_inner().next().expect("grammar: unit div");
                    let d = match inner.as_rule() {
                        Rule::unit_paren | Rule::qunit_paren => {
                            self.unit_product(inner.into_inner().next().expect("grammar: paren"))
                        }
                        _ => self.unit_power(inner),
                    };
                    acc = self.unit_combine(&acc, &d, true, psp);
                }
                _ => {}
            }
        }
        acc.text = text;
        acc
    }

    fn unit_product(&mut self, p: Pair<Rule>) -> Unit {
        let mut acc = Unit::dimensionless();
        for pw in p.into_inner() {
            let psp = span(&pw);
            let u = self.unit_power(pw);
            acc = self.unit_combine(&acc, &u, false, psp);
        }
        acc
    }

    fn unit_power(&mut self, p: Pair<Rule>) -> Unit {
        let sp = span(&p);
        let mut it = p.into_inner();
        let atom = it.next().expect("grammar: unit atom");
        let base = units::atom(atom.as_str().trim()).unwrap_or_else(Unit::dimensionless);
        match it.next() {
            Some(e) => match e.as_str().parse::<i32>().ok().and_then(|n| base.powi(n)) {
                Some(u) => u,
                None => {
                    self.errors
                        .push(Diagnostic::error("unit exponent too large").at(sp));
                    base
                }
            },
            None => base,
        }
    }
}

fn string_value(p: Pair<Rule>) -> String {
    p.into_inner()
        .next()
        .map(|s| s.as_str().to_string())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(s: &str) -> Result<File> {
        parse(&Source::new("t.msk", s))
    }

    #[test]
    fn units_and_values() {
        let f = parse_str("model a\nparam k = 218 N/m\nparam g0 = 9.81 m/s^2\nparam b = 0.2 N m s/rad\nparam a = 45 deg").unwrap();
        let v = |i: usize| match &f.params[i].value.as_ref().unwrap().kind {
            ExprKind::Number { value, unit } => (*value, unit.clone().unwrap()),
            k => panic!("{k:?}"),
        };
        assert_eq!(v(0).1.dim, crate::units::Dim::new(1, 0, -2, 0));
        assert_eq!(v(1).1.dim, crate::units::Dim::ACCELERATION);
        assert_eq!(v(2).1.dim, crate::units::Dim::new(1, 2, -1, -1));
        assert!((v(3).0 - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    }

    #[test]
    fn several_assignments_on_a_line_and_unit_named_variable() {
        let f =
            parse_str("model a\nsubject S { l = 0.125 m  m = 0.136 kg  g = 9.81 m/s^2 }").unwrap();
        assert_eq!(f.subjects[0].values.len(), 3);
        assert_eq!(f.subjects[0].values[1].name.name, "m");
    }

    #[test]
    fn precedence() {
        let f = parse_str("model a\nlet x = -a^2 * b + c / d").unwrap();
        let e = &f.lets[0].value;
        match &e.kind {
            ExprKind::Binary(BinOp::Add, l, _) => match &l.kind {
                ExprKind::Binary(BinOp::Mul, n, _) => assert!(matches!(n.kind, ExprKind::Neg(_))),
                k => panic!("{k:?}"),
            },
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn syntax_error_has_location() {
        let e = parse_str("model a\nparam k = = 3").unwrap_err();
        assert_eq!(e.location().unwrap(), "t.msk:2:11");
        assert!(e.message().starts_with("syntax error"), "{}", e.message());
    }

    #[test]
    fn set_values() {
        assert!((parse_quantity("45deg").unwrap().0 - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
        assert_eq!(parse_quantity("1kg").unwrap().0, 1.0);
        assert_eq!(parse_quantity("-2 mm").unwrap().0, -0.002);
        assert!(parse_quantity("abc").is_err());
        assert_eq!(parse_unit("N m").unwrap().dim, crate::units::Dim::TORQUE);
    }
}
