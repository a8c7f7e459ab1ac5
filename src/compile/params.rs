//! Parameter values: declarations, subjects, experiments and `--set`.
//!
//! Precedence, highest first: `--set`, the experiment, the subject, the
//! declaration's value, an estimate's guess. Values are resolved lazily so
//! that one may be written in terms of others; a cycle is an error.

use super::lower::{Binding, Scope, is_bare_nonzero_number, show_dim};
use super::{Ctx, Override};
use crate::diag::{Diagnostic, Error, Result};
use crate::ir::Role;
use crate::syntax::ast::{Expr, ExprKind, Span};
use crate::units::{Dim, Unit, si_name};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Resolution {
    Pending,
    Busy,
    Done,
    Failed,
}

/// Where a parameter's value comes from.
enum Source {
    Set(f64, Option<Unit>, String),
    Expr(Expr, &'static str),
    Guess,
    Missing,
}

impl Ctx<'_> {
    /// Picks the subject and experiment asked for (or the defaults).
    pub(super) fn select(&mut self, opts: &super::Options) -> Result<()> {
        let f = self.file;
        let names = |v: Vec<&str>| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        self.subject = match &opts.subject {
            Some(s) => match f.subjects.iter().position(|x| &x.name.name == s) {
                Some(i) => Some(i),
                None => {
                    return Err(Error::msg(format!(
                        "--subject {s}: {} has no subject `{s}` (it defines: {})",
                        self.src.name,
                        names(f.subjects.iter().map(|x| x.name.name.as_str()).collect())
                    )));
                }
            },
            None => f
                .subjects
                .iter()
                .position(|s| s.is_default)
                .or(if f.subjects.is_empty() { None } else { Some(0) }),
        };
        self.experiment = match &opts.experiment {
            Some(e) => match f.experiments.iter().position(|x| &x.name.name == e) {
                Some(i) => Some(i),
                None => {
                    return Err(Error::msg(format!(
                        "--experiment {e}: {} has no experiment `{e}` (it defines: {})",
                        self.src.name,
                        names(f.experiments.iter().map(|x| x.name.name.as_str()).collect())
                    )));
                }
            },
            None => None,
        };
        // Every experiment's settings must name something it can set.
        for (ei, e) in f.experiments.iter().enumerate() {
            for a in &e.settings {
                match self.kind_of(&a.name.name) {
                    Some("parameter" | "coordinate" | "coordinate velocity" | "input") => {
                        if Some(ei) == self.experiment && self.kind_of(&a.name.name) != Some("parameter") {
                            self.overrides.insert(a.name.name.clone(), (Override::Expr(a.value.clone()), Some(a.span)));
                        }
                    }
                    Some(k) => self.push(
                        Diagnostic::error(format!("experiment `{}` cannot set `{}`: it is a {k}", e.name.name, a.name.name))
                            .at(a.name.span)
                            .help("an experiment sets parameters, start states (coordinates and their _dot) and input signals"),
                    ),
                    None => {
                        let hint = super::names::closest(&a.name.name, self.name_kinds.keys().map(|s| s.as_str()));
                        let mut d = Diagnostic::error(format!("unknown name `{}` in experiment `{}`", a.name.name, e.name.name))
                            .at(a.name.span);
                        if let Some(h) = hint {
                            d = d.help(format!("did you mean `{h}`?"));
                        }
                        self.push(d);
                    }
                }
            }
            if let Some(d) = &e.duration
                && Some(ei) == self.experiment
            {
                self.duration_expr = Some(d.clone());
            }
        }
        Ok(())
    }

    pub(super) fn kind_of(&self, name: &str) -> Option<&'static str> {
        self.name_kinds.get(name).map(|(k, _)| *k)
    }

    /// `--set NAME=VALUE` arguments (parsed by the command line) as overrides.
    pub(super) fn apply_sets(&mut self, opts: &super::Options) -> Result<()> {
        for a in &opts.sets {
            let s = &a.text;
            let (name, v, unit) = (a.name.as_str(), a.value, a.unit.clone());
            match self.kind_of(name) {
                Some("parameter" | "coordinate" | "coordinate velocity" | "input") => {
                    self.overrides.insert(
                        name.to_string(),
                        (Override::Value(v, unit, s.clone()), None),
                    );
                }
                Some(k) => {
                    return Err(Error::msg(format!(
                        "--set {s}: `{name}` is a {k}; --set takes a parameter, a start state or an input"
                    )));
                }
                None => {
                    let hint =
                        super::names::closest(name, self.name_kinds.keys().map(|s| s.as_str()))
                            .map(|h| format!(" (did you mean `{h}`?)"))
                            .unwrap_or_default();
                    return Err(Error::msg(format!(
                        "--set {s}: `{name}` is not a parameter, start state or input of {}{hint}",
                        self.src.name
                    )));
                }
            }
        }
        Ok(())
    }

    pub(super) fn resolve_params(&mut self) {
        for i in 0..self.params.len() {
            self.resolve_param(i);
        }
        if let Some(d) = self.duration_expr.clone()
            && let Some((_, v)) = self.lower_value(&d, Dim::TIME, "an experiment's duration")
        {
            if v.is_finite() && v > 0.0 {
                self.duration = Some(v);
            } else {
                self.push(
                    Diagnostic::error("an experiment's duration must be positive").at(d.span),
                );
            }
        }
    }

    fn value_source(&self, i: usize) -> Source {
        if let Some((Override::Value(v, u, text), _)) = self.overrides.get(&self.params[i].name) {
            return Source::Set(*v, u.clone(), text.clone());
        }
        self.file_value(i)
    }

    /// Where the value comes from without `--set`.
    fn file_value(&self, i: usize) -> Source {
        let f = self.file;
        let name = &self.params[i].name;
        if let Some(e) = self.experiment.map(|e| &f.experiments[e])
            && let Some(a) = e.settings.iter().find(|a| &a.name.name == name)
        {
            return Source::Expr(a.value.clone(), "experiment");
        }
        if let Some(s) = self.subject.map(|s| &f.subjects[s]) {
            if let Some(a) = s.values.iter().find(|a| &a.name.name == name) {
                return Source::Expr(a.value.clone(), "subject");
            }
            // Not measured on this subject: its guess until it is fitted.
            if s.estimates.iter().any(|e| &e.name.name == name) {
                return Source::Guess;
            }
        }
        if let Some(d) = self.param_decl[i].map(|d| &f.params[d]) {
            if let Some(v) = &d.value {
                return Source::Expr(v.clone(), "declaration");
            }
            if d.estimate.as_ref().is_some_and(|e| e.guess.is_some()) {
                return Source::Guess;
            }
        }
        Source::Missing
    }

    /// Resolves one parameter's unit, value and role (idempotent).
    pub fn resolve_param(&mut self, i: usize) -> bool {
        match self.param_done[i] {
            Resolution::Done => return true,
            Resolution::Failed => return false,
            Resolution::Busy => {
                let span = self.param_span(i);
                self.push(
                    Diagnostic::error(format!(
                        "the value of `{}` depends on itself",
                        self.params[i].name
                    ))
                    .at(span)
                    .help("parameter values may use other parameters, but not in a cycle"),
                );
                self.param_done[i] = Resolution::Failed;
                return false;
            }
            Resolution::Pending => {}
        }
        self.param_done[i] = Resolution::Busy;
        // A parameter resolved inside another takes more stack than a level
        // of an expression: it counts as two more levels (see `MAX_CHAIN`).
        self.chain += 2;
        let ok = self.resolve_inner(i);
        self.chain -= 2;
        if self.param_done[i] == Resolution::Busy {
            self.param_done[i] = if ok {
                Resolution::Done
            } else {
                Resolution::Failed
            };
        }
        self.param_done[i] == Resolution::Done
    }

    fn param_span(&self, i: usize) -> Span {
        match self.param_decl[i] {
            Some(d) => self.file.params[d].name.span,
            None => self
                .file
                .subjects
                .iter()
                .flat_map(|s| &s.values)
                .find(|a| a.name.name == self.params[i].name)
                .map(|a| a.name.span)
                .unwrap_or_default(),
        }
    }

    fn resolve_inner(&mut self, i: usize) -> bool {
        let f = self.file;
        let decl = self.param_decl[i].map(|d| &f.params[d]);
        let declared: Option<Unit> = decl.and_then(|d| d.unit.as_ref().map(|(u, _)| u.clone()));
        let name = self.params[i].name.clone();
        let resolved = match self.value_source(i) {
            Source::Set(v, u, text) => self.set_value(i, (v, u, &text), declared.as_ref()),
            Source::Expr(e, from) => self.expr_value(&name, &e, from, declared.as_ref()),
            Source::Guess => Some((
                f64::NAN,
                declared.as_ref().map(|d| d.dim).unwrap_or(Dim::NONE),
                None,
            )),
            Source::Missing => {
                self.missing_value(i, decl.is_some());
                None
            }
        };
        let Some((value, dim, unit_from_value)) = resolved else {
            return false;
        };
        let unit = declared
            .clone()
            .or(unit_from_value.filter(|u| u.dim.compatible(dim)))
            .unwrap_or_else(|| Unit::si(dim));
        self.params[i].unit = Unit { dim, ..unit };
        self.params[i].value = value;
        // The role: estimated parameters carry bounds and a guess in SI.
        let subject_est = self
            .subject
            .and_then(|s| f.subjects[s].estimates.iter().find(|e| e.name.name == name))
            .map(|e| &e.estimate);
        if let Some(est) = subject_est.or(decl.and_then(|d| d.estimate.as_ref()))
            && !self.estimate_role(i, est)
        {
            return false;
        }
        if !self.params[i].value.is_finite() {
            let span = self.param_span(i);
            self.push(
                Diagnostic::error(format!("the value of `{name}` is not a finite number")).at(span),
            );
            return false;
        }
        true
    }

    /// A value from `--set`: its unit must match the parameter's (declared,
    /// or that of its value in the file); a bare number is taken in SI.
    fn set_value(
        &mut self,
        i: usize,
        (v, u, text): (f64, Option<Unit>, &str),
        declared: Option<&Unit>,
    ) -> Option<(f64, Dim, Option<Unit>)> {
        let name = self.params[i].name.clone();
        let expected = match declared {
            Some(d) => Some(d.dim),
            None => match self.file_value(i) {
                Source::Expr(e, _) => self.lower(&e, Scope::Static).map(|(_, d)| d),
                _ => None,
            },
        };
        if let (Some(u), Some(d)) = (&u, expected)
            && !u.dim.compatible(d)
        {
            self.push(Diagnostic::error(format!(
                "--set {text}: unit mismatch: `{name}` is in {}, the value is in {}",
                show_dim(d),
                show_dim(u.dim)
            )));
            return None;
        }
        let dim = expected.or(u.as_ref().map(|u| u.dim)).unwrap_or(Dim::NONE);
        Some((v, dim, u))
    }

    /// A value written in the file (`from` says where: the parameter's
    /// line, a subject or an experiment), checked against the declared unit.
    fn expr_value(
        &mut self,
        name: &str,
        e: &Expr,
        from: &str,
        declared: Option<&Unit>,
    ) -> Option<(f64, Dim, Option<Unit>)> {
        let (n, dim) = self.lower(e, Scope::Static)?;
        if let Some(d) = declared {
            if !dim.compatible(d.dim) {
                self.value_unit_mismatch(name, e, from, d, dim);
                return None;
            }
            if d.dim == Dim::ANGLE && is_bare_nonzero_number(e) {
                self.push(
                    Diagnostic::warning(format!(
                        "`{name}` is an angle but its value has no unit; taken as radians"
                    ))
                    .at(e.span)
                    .help("write `deg` or `rad` after the number"),
                );
            }
        }
        let unit = match &e.kind {
            ExprKind::Number { unit: Some(u), .. } => Some(u.clone()),
            _ => None,
        };
        Some((
            self.eval_static(n),
            declared.map(|d| d.dim).unwrap_or(dim),
            unit,
        ))
    }

    fn value_unit_mismatch(&mut self, name: &str, e: &Expr, from: &str, d: &Unit, dim: Dim) {
        let f = self.file;
        let what = match from {
            "subject" => format!(
                " in subject `{}`",
                self.subject
                    .map(|s| f.subjects[s].name.name.as_str())
                    .unwrap_or("")
            ),
            "experiment" => format!(
                " in experiment `{}`",
                self.experiment
                    .map(|s| f.experiments[s].name.name.as_str())
                    .unwrap_or("")
            ),
            _ => String::new(),
        };
        self.push(
            Diagnostic::error(format!(
                "unit mismatch: `{name}` is declared in {} but its value{what} is {}",
                show_dim(d.dim),
                show_dim(dim)
            ))
            .at(e.span)
            .label(format!("this is {}", show_dim(dim)))
            .help(format!(
                "give the value in {} (e.g. `{} {}`)",
                si_name(d.dim),
                1,
                d.text
            )),
        );
    }

    /// A parameter with no value: missing in the selected subject when
    /// others set it (`declared` false), or nowhere.
    fn missing_value(&mut self, i: usize, declared: bool) {
        let f = self.file;
        let name = &self.params[i].name;
        let span = self.param_span(i);
        let (msg, at) = match self.subject {
            Some(s) if !declared => (
                format!(
                    "subject `{}` does not set `{name}`, which other subjects set",
                    f.subjects[s].name.name
                ),
                f.subjects[s].name.span,
            ),
            _ => (format!("parameter `{name}` has no value"), span),
        };
        self.push(
            Diagnostic::error(msg)
                .at(at)
                .help("give it a value with `param NAME = VALUE`, in the subject, or a `guess` for an estimate"),
        );
    }

    /// An estimated parameter: its bounds and guess in SI (bare numbers in
    /// the parameter's unit), checked, and its value the guess if it has none.
    fn estimate_role(&mut self, i: usize, est: &crate::syntax::ast::Estimate) -> bool {
        let name = self.params[i].name.clone();
        let value = self.params[i].value;
        let du = self.params[i].unit.clone();
        let bound = |cx: &mut Ctx, e: &Option<Expr>, what: &str| -> Option<f64> {
            let e = e.as_ref()?;
            if let ExprKind::Number { value, unit: None } = &e.kind {
                return Some(value * du.scale);
            }
            if let ExprKind::Neg(inner) = &e.kind
                && let ExprKind::Number { value, unit: None } = &inner.kind
            {
                return Some(-value * du.scale);
            }
            cx.lower_value(e, du.dim, what).map(|(_, v)| v)
        };
        let lower = bound(self, &est.lower, "a lower bound").unwrap_or(f64::NEG_INFINITY);
        let upper = bound(self, &est.upper, "an upper bound").unwrap_or(f64::INFINITY);
        let guess = bound(self, &est.guess, "a guess");
        let span = self.param_span(i);
        if lower >= upper {
            self.push(
                Diagnostic::error(format!("the bounds of `{name}` are empty: lower >= upper"))
                    .at(span),
            );
            return false;
        }
        let guess = guess.unwrap_or(if value.is_finite() {
            value
        } else {
            0.5 * (lower + upper)
        });
        if !(lower..=upper).contains(&guess) {
            self.push(
                Diagnostic::error(format!("the guess for `{name}` lies outside its bounds"))
                    .at(span),
            );
            return false;
        }
        if self.params[i].value.is_nan() {
            self.params[i].value = guess;
        }
        let v = self.params[i].value;
        if !(lower..=upper).contains(&v) {
            self.push(
                Diagnostic::warning(format!(
                    "the value of `{name}` ({}) lies outside its declared bounds",
                    crate::ir::print::fmt_num(crate::units::from_si(v, &du))
                ))
                .at(span),
            );
        }
        self.params[i].role = Role::Estimated {
            lower,
            upper,
            guess,
        };
        true
    }

    /// Values in the subjects not compiled must still have the right units.
    pub(super) fn check_other_subjects(&mut self) {
        let f = self.file;
        let all: Vec<String> = f
            .subjects
            .iter()
            .flat_map(|s| s.values.iter().map(|a| a.name.name.clone()))
            .collect();
        for (si, s) in f.subjects.iter().enumerate() {
            for a in &s.values {
                let Some(Binding::Param(i)) = self.bindings.get(&a.name.name).cloned() else {
                    continue;
                };
                if self.param_done[i] != Resolution::Done || Some(si) == self.subject {
                    continue;
                }
                let want = self.params[i].unit.dim;
                if let Some((_, d)) = self.lower(&a.value, Scope::Static)
                    && !d.compatible(want)
                {
                    self.push(
                        Diagnostic::error(format!(
                            "unit mismatch: `{}` is {} but subject `{}` gives {}",
                            a.name.name,
                            show_dim(want),
                            s.name.name,
                            show_dim(d)
                        ))
                        .at(a.value.span),
                    );
                }
            }
            // Implicit parameters must be set by every subject.
            for (i, p) in self.params.iter().enumerate() {
                if self.param_decl[i].is_none()
                    && all.contains(&p.name)
                    && !s.values.iter().any(|a| a.name.name == p.name)
                {
                    let d = Diagnostic::error(format!("subject `{}` does not set `{}`, which other subjects set", s.name.name, p.name))
                        .at(s.name.span)
                        .help(format!("add `{} = ...` to the subject, or declare it with `param {} = ...` as a default", p.name, p.name));
                    self.diags.push(d);
                }
            }
        }
    }
}
