//! AST expressions to DAG nodes, with name resolution and dimensional
//! analysis of every operation.

use super::Ctx;
use crate::diag::Diagnostic;
use crate::ir::Switch;
use crate::ir::expr::{Func, NodeId};
use crate::syntax::ast::{BinOp, Expr, ExprKind, Span};
use crate::units::Dim;

/// Which names an expression may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    /// Parameters, `let`s and constants: values fixed before a simulation.
    Static,
    /// Static names and time `t`: input signals of an experiment.
    Signal,
    /// Everything: coordinates, velocities, muscle quantities, inputs, t.
    Dynamic,
}

/// What a name stands for during lowering.
#[derive(Clone, Debug)]
pub enum Binding {
    Param(usize),
    /// A `let`, lowered on first use.
    Let(usize),
    /// A node with a dimension that needs the dynamic scope (coordinate,
    /// velocity, quantity, input).
    Dynamic(NodeId, Dim),
}

pub const FUNCTIONS: &[&str] = &[
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sqrt", "exp", "ln", "abs", "sign",
    "min", "max", "step",
];

impl Ctx<'_> {
    /// Lowers an expression; on error pushes a diagnostic and returns None.
    pub fn lower(&mut self, e: &Expr, scope: Scope) -> Option<(NodeId, Dim)> {
        // Names lower their definitions recursively: bound the depth, so a
        // long chain of `let`s is an error and not a stack overflow.
        if self.chain >= super::MAX_CHAIN {
            if !self
                .diags
                .iter()
                .any(|d| d.message.starts_with("expression nested too deeply"))
            {
                self.push(
                    Diagnostic::error(format!(
                        "expression nested too deeply: more than {} levels through operators, `let`s and parameters",
                        super::MAX_CHAIN
                    ))
                    .at(e.span)
                    .help("a chain of definitions, each written in terms of the next, is too long here"),
                );
            }
            return None;
        }
        self.chain += 1;
        let r = self.lower_inner(e, scope);
        self.chain -= 1;
        r
    }

    fn lower_inner(&mut self, e: &Expr, scope: Scope) -> Option<(NodeId, Dim)> {
        match &e.kind {
            ExprKind::Number { value, unit } => {
                let dim = unit.as_ref().map(|u| u.dim).unwrap_or(Dim::NONE);
                Some((self.dag.constant(*value), dim))
            }
            ExprKind::Name(parts) => {
                let name = parts
                    .iter()
                    .map(|p| p.name.as_str())
                    .collect::<Vec<_>>()
                    .join(".");
                self.lower_name(&name, e.span, scope)
            }
            ExprKind::Neg(a) => {
                let (n, d) = self.lower(a, scope)?;
                Some((self.dag.neg(n), d))
            }
            ExprKind::Binary(op, a, b) => {
                let l = self.lower(a, scope);
                let r = self.lower(b, scope);
                let ((ln, ld), (rn, rd)) = (l?, r?);
                match op {
                    BinOp::Add | BinOp::Sub => {
                        if !ld.compatible(rd) {
                            self.push(
                                Diagnostic::error(format!(
                                    "unit mismatch: cannot {} {} and {}",
                                    if *op == BinOp::Add { "add" } else { "subtract" },
                                    show_dim(ld),
                                    show_dim(rd)
                                ))
                                .at(e.span)
                                .label(format!(
                                    "{} {} {}",
                                    show_dim(ld),
                                    if *op == BinOp::Add { "+" } else { "-" },
                                    show_dim(rd)
                                ))
                                .help("both sides of + and - must have the same dimension"),
                            );
                            return None;
                        }
                        let dim = if ld.rad != 0 { ld } else { rd };
                        let n = if *op == BinOp::Add {
                            self.dag.add(ln, rn)
                        } else {
                            self.dag.sub(ln, rn)
                        };
                        Some((n, dim))
                    }
                    BinOp::Mul | BinOp::Div => {
                        let dim = if *op == BinOp::Mul {
                            ld.checked_mul(rd)
                        } else {
                            ld.checked_div(rd)
                        };
                        let Some(dim) = dim else {
                            self.push(Diagnostic::error("dimension exponent too large").at(e.span));
                            return None;
                        };
                        let n = if *op == BinOp::Mul {
                            self.dag.mul(ln, rn)
                        } else {
                            self.dag.div(ln, rn)
                        };
                        Some((n, dim))
                    }
                    BinOp::Pow => {
                        if !rd.is_dimensionless() {
                            self.push(
                                Diagnostic::error(format!(
                                    "an exponent must be a plain number, not {}",
                                    show_dim(rd)
                                ))
                                .at(b.span),
                            );
                            return None;
                        }
                        if ld.without_angle() == Dim::NONE {
                            return Some((self.dag.pow(ln, rn), Dim::NONE));
                        }
                        match self.dag.as_const(rn) {
                            Some(k) if k.fract() == 0.0 && k.abs() <= 16.0 => {
                                match ld.powi(k as i32) {
                                    Some(d) => Some((self.dag.powi(ln, k as i32), d)),
                                    None => {
                                        self.push(
                                            Diagnostic::error("dimension exponent too large")
                                                .at(e.span),
                                        );
                                        None
                                    }
                                }
                            }
                            Some(0.5) => self.sqrt_of(ln, ld, e.span),
                            _ => {
                                self.push(
                                    Diagnostic::error(format!(
                                        "a quantity with a unit ({}) can only be raised to a constant whole power",
                                        show_dim(ld)
                                    ))
                                    .at(b.span),
                                );
                                None
                            }
                        }
                    }
                }
            }
            ExprKind::Call(f, args) => self.lower_call(&f.name, f.span, args, e.span, scope),
        }
    }

    fn sqrt_of(&mut self, n: NodeId, d: Dim, span: Span) -> Option<(NodeId, Dim)> {
        match d.sqrt() {
            Some(sd) => Some((self.dag.sqrt(n), sd)),
            None => {
                self.push(
                    Diagnostic::error(format!("square root of {} has no valid unit", show_dim(d)))
                        .at(span)
                        .help("every exponent of kg, m and s must be even under a square root"),
                );
                None
            }
        }
    }

    fn lower_call(
        &mut self,
        f: &str,
        fspan: Span,
        args: &[Expr],
        span: Span,
        scope: Scope,
    ) -> Option<(NodeId, Dim)> {
        let arity = match f {
            "atan2" | "min" | "max" => 2,
            _ if FUNCTIONS.contains(&f) => 1,
            _ => {
                let hint = super::names::closest(f, FUNCTIONS.iter().copied());
                let mut d = Diagnostic::error(format!("unknown function `{f}`")).at(fspan);
                d = match hint {
                    Some(h) => d.help(format!("did you mean `{h}`?")),
                    None => d.help(format!("functions: {}", FUNCTIONS.join(", "))),
                };
                self.push(d);
                return None;
            }
        };
        if args.len() != arity {
            self.push(
                Diagnostic::error(format!(
                    "`{f}` takes {arity} argument{}, found {}",
                    if arity == 1 { "" } else { "s" },
                    args.len()
                ))
                .at(span),
            );
            return None;
        }
        let lowered: Vec<Option<(NodeId, Dim)>> =
            args.iter().map(|a| self.lower(a, scope)).collect();
        let lowered: Vec<(NodeId, Dim)> = lowered.into_iter().collect::<Option<_>>()?;
        let (a, ad) = lowered[0];
        let need_dimensionless = |this: &mut Self, d: Dim, sp: Span| -> bool {
            if d.is_dimensionless() {
                true
            } else {
                this.push(
                    Diagnostic::error(format!(
                        "`{f}` needs a plain number or an angle, found {}",
                        show_dim(d)
                    ))
                    .at(sp)
                    .help("divide by a reference quantity to make it dimensionless"),
                );
                false
            }
        };
        match f {
            "sin" | "cos" | "tan" | "exp" | "ln" => {
                if !need_dimensionless(self, ad, args[0].span) {
                    return None;
                }
                let func = match f {
                    "sin" => Func::Sin,
                    "cos" => Func::Cos,
                    "tan" => Func::Tan,
                    "exp" => Func::Exp,
                    _ => Func::Ln,
                };
                Some((self.dag.func(func, a), Dim::NONE))
            }
            "asin" | "acos" | "atan" => {
                if !need_dimensionless(self, ad, args[0].span) {
                    return None;
                }
                let func = match f {
                    "asin" => Func::Asin,
                    "acos" => Func::Acos,
                    _ => Func::Atan,
                };
                Some((self.dag.func(func, a), Dim::ANGLE))
            }
            "atan2" | "min" | "max" => {
                let (b, bd) = lowered[1];
                if !ad.compatible(bd) {
                    self.push(
                        Diagnostic::error(format!(
                            "`{f}` needs two arguments of one unit, found {} and {}",
                            show_dim(ad),
                            show_dim(bd)
                        ))
                        .at(span),
                    );
                    return None;
                }
                if f == "atan2" {
                    return Some((self.dag.atan2(a, b), Dim::ANGLE));
                }
                let z = self.dag.sub(a, b);
                let sw = self.add_switch(Switch {
                    name: format!("{f}@{}", self.source_pos(span)),
                    zero_crossing: z,
                    guard: None,
                    init_only: false,
                    description: format!("`{f}` in the source at {}", self.source_pos(span)),
                });
                let n = if f == "max" {
                    self.dag.select(sw, a, b)
                } else {
                    self.dag.select(sw, b, a)
                };
                Some((n, ad))
            }
            "sqrt" => self.sqrt_of(a, ad, span),
            "abs" => Some((self.dag.func(Func::Abs, a), ad)),
            "sign" => Some((self.dag.func(Func::Sign, a), Dim::NONE)),
            "step" => {
                let one = self.dag.constant(1.0);
                let zero = self.dag.constant(0.0);
                let sw = self.add_switch(Switch {
                    name: format!("step@{}", self.source_pos(span)),
                    zero_crossing: a,
                    guard: None,
                    init_only: false,
                    description: format!("`step` in the source at {}", self.source_pos(span)),
                });
                Some((self.dag.select(sw, one, zero), Dim::NONE))
            }
            _ => None,
        }
    }

    fn lower_name(&mut self, name: &str, span: Span, scope: Scope) -> Option<(NodeId, Dim)> {
        if name == "pi" {
            return Some((self.dag.constant(std::f64::consts::PI), Dim::NONE));
        }
        if name == "t" && scope != Scope::Static {
            return Some((self.dag.time(), Dim::TIME));
        }
        match self.bindings.get(name).cloned() {
            Some(Binding::Param(i)) => {
                if !self.resolve_param(i) {
                    return None;
                }
                Some((self.dag.param(i), self.params[i].unit.dim))
            }
            Some(Binding::Let(i)) => self.lower_let(i),
            Some(Binding::Dynamic(n, d)) => {
                if scope == Scope::Dynamic {
                    Some((n, d))
                } else {
                    let what = if scope == Scope::Static {
                        "a parameter value, which is fixed before the simulation"
                    } else {
                        "an input signal, which may depend only on parameters and time t"
                    };
                    self.push(
                        Diagnostic::error(format!(
                            "`{name}` changes during the simulation and cannot be used in {what}"
                        ))
                        .at(span),
                    );
                    None
                }
            }
            None => {
                if self.pending_dynamic.contains(name) && scope == Scope::Dynamic {
                    self.push(
                        Diagnostic::error(format!(
                            "`{name}` cannot be used here: it is defined from this very expression"
                        ))
                        .at(span),
                    );
                    return None;
                }
                let candidates: Vec<String> = self.bindings.keys().cloned().collect();
                let hint = super::names::closest(name, candidates.iter().map(|s| s.as_str()));
                let mut d = Diagnostic::error(format!("unknown name `{name}`"))
                    .at(span)
                    .label("not declared");
                if name == "t" {
                    d = d.help("time `t` can only be used in input signals and sensors");
                } else if let Some(h) = hint {
                    d = d.help(format!("did you mean `{h}`?"));
                } else {
                    d = d.help("declare it with `param NAME = VALUE` or in a subject block");
                }
                self.push(d);
                None
            }
        }
    }

    /// A `let` nothing uses is never lowered on demand: lower it here, so
    /// that its mistakes (a reference to itself, a unit error) are found,
    /// and say that it is unused.
    pub fn check_unused_lets(&mut self) {
        for i in 0..self.file.lets.len() {
            if self.let_values[i].is_some() {
                continue;
            }
            let decl = self.file.lets[i].clone();
            if self.lower_let(i).is_some() {
                self.push(
                    Diagnostic::warning(format!("`{}` is defined but never used", decl.name.name))
                        .at(decl.name.span),
                );
            }
        }
    }

    fn lower_let(&mut self, i: usize) -> Option<(NodeId, Dim)> {
        if let Some(done) = self.let_values[i] {
            return Some(done);
        }
        let decl = self.file.lets[i].clone();
        if self.let_busy[i] {
            self.push(
                Diagnostic::error(format!(
                    "`{}` is defined in terms of itself",
                    decl.name.name
                ))
                .at(decl.span),
            );
            return None;
        }
        self.let_busy[i] = true;
        let r = self.lower(&decl.value, Scope::Static);
        self.let_busy[i] = false;
        if let Some(r) = r {
            self.let_values[i] = Some(r);
        } else {
            // Report once; later uses see a harmless placeholder.
            let z = self.dag.constant(0.0);
            self.let_values[i] = Some((z, Dim::NONE));
            return None;
        }
        r
    }

    /// Lowers `e` and checks that its dimension is `want`.
    pub fn lower_as(&mut self, e: &Expr, scope: Scope, want: Dim, what: &str) -> Option<NodeId> {
        let (n, d) = self.lower(e, scope)?;
        if !d.compatible(want) {
            self.push(
                Diagnostic::error(format!(
                    "unit mismatch: {what} must be in {}, found {}",
                    show_dim(want),
                    show_dim(d)
                ))
                .at(e.span)
                .label(format!("this is {}", show_dim(d)))
                .help(format!(
                    "write a value with a unit of {}, e.g. {}",
                    show_dim(want),
                    example_unit(want)
                )),
            );
            return None;
        }
        if want == Dim::ANGLE && is_bare_nonzero_number(e) {
            self.push(
                Diagnostic::warning(format!("{what} has no unit and is taken as radians"))
                    .at(e.span)
                    .help("write `rad` or `deg` after the number"),
            );
        }
        Some(n)
    }

    /// Lowers a static expression and evaluates it with the current
    /// parameter values.
    pub fn lower_value(&mut self, e: &Expr, want: Dim, what: &str) -> Option<(NodeId, f64)> {
        let n = self.lower_as(e, Scope::Static, want, what)?;
        Some((n, self.eval_static(n)))
    }

    pub fn add_switch(&mut self, s: Switch) -> usize {
        self.switches.push(s);
        self.switches.len() - 1
    }

    fn source_pos(&self, span: Span) -> String {
        let (l, c) = self.src.line_col(span.start);
        format!("{l}:{c}")
    }
}

pub fn is_bare_nonzero_number(e: &Expr) -> bool {
    match &e.kind {
        ExprKind::Number { value, unit: None } => *value != 0.0,
        ExprKind::Neg(a) => is_bare_nonzero_number(a),
        _ => false,
    }
}

/// A dimension for messages: its SI name, with "a plain number" for 1.
pub fn show_dim(d: Dim) -> String {
    if d.without_angle() == Dim::NONE {
        if d.rad != 0 {
            "an angle (rad)".into()
        } else {
            "a plain number".into()
        }
    } else {
        format!("`{}`", crate::units::si_name(d))
    }
}

fn example_unit(d: Dim) -> String {
    let table: &[(Dim, &str)] = &[
        (Dim::MASS, "`1.2 kg`"),
        (Dim::LENGTH, "`285 mm`"),
        (Dim::TIME, "`20 ms`"),
        (Dim::ANGLE, "`45 deg`"),
        (Dim::FORCE, "`10 N`"),
        (Dim::TORQUE, "`1.5 N m`"),
        (Dim::INERTIA, "`0.03 kg m^2`"),
        (Dim::new(1, 0, -2, 0), "`218 N/m`"),
        (Dim::new(1, 0, -1, 0), "`0.2 N s/m`"),
        (Dim::new(1, 2, -2, -1), "`0.04 N m/rad`"),
        (Dim::new(1, 2, -1, -1), "`0.3 N m s/rad`"),
        (Dim::ACCELERATION, "`9.81 m/s^2`"),
    ];
    for (dd, s) in table {
        if dd.compatible(d) {
            return s.to_string();
        }
    }
    format!("`1 {}`", crate::units::si_name(d))
}
