//! The checker and compiler: AST -> resolved, unit-checked model -> IR.
//!
//! Order of work: collect every name (duplicates), pick the subject and
//! experiment, resolve parameter values (lazily, so a value may use other
//! parameters), build the kinematic tree and the equations of motion,
//! the muscles, joint torques, outputs, and finally check physical sanity
//! over the whole joint range.

// `!(x > 0.0)` is written on purpose: it refuses NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod continuity;
pub mod contractile;
pub mod lower;
mod magnitude;
mod mechanics;
mod muscle_laws;
mod muscles;
pub mod names;
mod params;
mod passive;
mod recursive;
mod roles;
mod sanity;
pub mod session;
mod wrapping;

pub use mechanics::{Form, RECURSIVE_FROM};

use crate::diag::{Diagnostic, Error, Result, Source};
use crate::ir::expr::{Dag, NodeId};
use crate::ir::{Dynamics, Friction, Input, Model, Param, Quantity, State, Switch};
use crate::syntax::{self, ast::*};
use crate::units::Dim;
use lower::Binding;
use std::collections::{HashMap, HashSet};
use std::path::Path;
use std::sync::Arc;

/// What to compile: which subject and experiment, and `--set` overrides
/// (`NAME=VALUE` with a unit, parsed by the command line).
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct Options {
    pub subject: Option<String>,
    pub experiment: Option<String>,
    pub sets: Vec<crate::syntax::Assignment>,
}

/// A compiled model with the warnings the checker found.
#[derive(Clone, Debug)]
pub struct Compiled {
    pub model: Model,
    pub warnings: Vec<Diagnostic>,
    pub source: Arc<Source>,
    pub subjects: Vec<String>,
    pub experiments: Vec<String>,
}

impl Compiled {
    pub fn render_warnings(&self) -> String {
        crate::diag::render_all(Some(&self.source), &self.warnings)
    }
}

/// Reads and compiles a `.msk` file.
pub fn compile_path(path: &Path, opts: &Options) -> Result<Compiled> {
    compile_path_with(path, opts, Form::Auto)
}

/// Reads and compiles a `.msk` file with the equations in the given form.
pub fn compile_path_with(path: &Path, opts: &Options, form: Form) -> Result<Compiled> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::msg(format!("{}: cannot read: {e}", path.display())))?;
    compile_with(&Source::new(path.display().to_string(), text), opts, form)
}

/// Compiles source text.
pub fn compile(source: &Arc<Source>, opts: &Options) -> Result<Compiled> {
    compile_with(source, opts, Form::Auto)
}

/// Compiles source text with the equations of motion in the given form
/// (`msk ode` shows the symbolic one).
pub fn compile_with(source: &Arc<Source>, opts: &Options, form: Form) -> Result<Compiled> {
    compile_parsed_with(source, &syntax::parse(source)?, opts, form)
}

/// Compiles a file already parsed from `source` (its spans index it).
pub fn compile_parsed(source: &Arc<Source>, file: &File, opts: &Options) -> Result<Compiled> {
    compile_parsed_with(source, file, opts, Form::Auto)
}

fn compile_parsed_with(
    source: &Arc<Source>,
    file: &File,
    opts: &Options,
    form: Form,
) -> Result<Compiled> {
    let mut cx = Ctx::new(source, file);
    cx.mech.form = form;
    cx.run(opts)?;
    let errors = cx.diags.iter().any(|d| d.is_error());
    if errors {
        let mut diags = cx.diags;
        // Errors first, then warnings, each in source order.
        diags.sort_by_key(|d| (!d.is_error(), d.span.map(|s| s.start).unwrap_or(usize::MAX)));
        return Err(Error::in_source(source, diags));
    }
    let warnings: Vec<Diagnostic> = cx.diags.iter().filter(|d| !d.is_error()).cloned().collect();
    let model = cx.finish();
    Ok(Compiled {
        model,
        warnings,
        source: source.clone(),
        subjects: file.subjects.iter().map(|s| s.name.name.clone()).collect(),
        experiments: file
            .experiments
            .iter()
            .map(|e| e.name.name.clone())
            .collect(),
    })
}

/// A coordinate of the model (one per joint).
#[derive(Clone, Debug)]
pub(crate) struct Coord {
    pub name: String,
    pub joint: usize,
    #[allow(dead_code)] // where it is declared, for diagnostics to come
    pub span: Span,
}

/// Start values and signals overridden by the experiment or `--set`.
#[derive(Clone, Debug)]
pub(crate) enum Override {
    /// A start state or input signal from the experiment block.
    Expr(Expr),
    /// A number from `--set` (SI) and the text it came from.
    Value(f64, Option<crate::units::Unit>, String),
}

/// The state of one compilation. The stages of `Ctx::run` fill it in
/// order; each group of fields below names the stage that writes it (as
/// mjdata.h does), and later stages only read it. `finish` moves the
/// results into the `ir::Model`.
pub(crate) struct Ctx<'a> {
    // --- Inputs (set by `Ctx::new`, never written).
    pub src: Arc<Source>,
    pub file: &'a File,

    // --- Written by every stage.
    /// Errors and warnings, in the order found.
    pub diags: Vec<Diagnostic>,
    /// The expression DAG every stage appends to (hash-consed).
    pub dag: Dag,

    // --- Written by `collect_names` (mod.rs): the name table.
    /// Every global name with its kind and declaration.
    pub name_kinds: HashMap<String, (&'static str, Span)>,
    /// Parameters (value NaN until `resolve_params`), one per declared or
    /// subject-set name.
    pub params: Vec<Param>,
    /// For each parameter, its `param` declaration (None: set in a subject).
    pub param_decl: Vec<Option<usize>>,
    /// What a name means in an expression. Parameters and lets here;
    /// coordinates (`build_tree`), muscle and input quantities
    /// (`build_muscles`, `build_torque_inputs`) and sensors
    /// (`build_sensors`) are added by the stages that define them.
    pub bindings: HashMap<String, Binding>,

    // --- Written by `select`, `apply_sets` and `resolve_params` (params.rs).
    pub subject: Option<usize>,
    pub experiment: Option<usize>,
    /// Start values and signals from the experiment and `--set`.
    pub overrides: HashMap<String, (Override, Option<Span>)>,
    pub duration_expr: Option<Expr>,
    pub duration: Option<f64>,
    /// Progress of each parameter's resolution (cycle detection).
    pub param_done: Vec<params::Resolution>,

    // --- Written by `lower` (lower.rs) while any stage lowers expressions.
    /// Each `let`'s lowered value, once lowered, and the ones in progress.
    pub let_values: Vec<Option<(NodeId, Dim)>>,
    pub let_busy: Vec<bool>,
    /// Depth of nested `lower` calls: expression levels plus the `let`s and
    /// parameters resolved inside each other. Bounded by `MAX_CHAIN`, so a
    /// long chain of definitions is an error, not a stack overflow.
    pub chain: usize,
    /// Switches (`if`, `max`, slack, limits) in the order created.
    pub switches: Vec<Switch>,

    // --- Written by `build_gravity`, `build_tree`, `build_bodies`,
    // `build_joint_torques` and `build_equations` (mechanics.rs).
    /// Kinematics, masses and the mass matrix.
    pub mech: mechanics::Mechanics,
    /// One per joint with a coordinate, in state order.
    pub coords: Vec<Coord>,
    /// Coordinate ranges the geometry is checked over (a full turn for an
    /// undeclared hinge range), and the declared ones (for the IR).
    pub ranges: Vec<(f64, f64)>,
    pub declared_ranges: Vec<Option<(f64, f64)>>,
    pub frictions: Vec<Friction>,

    // --- Written by the mechanics and by `build_muscles`,
    // `build_torque_inputs` (muscles.rs, mechanics.rs).
    pub states: Vec<State>,
    pub inputs: Vec<Input>,
    /// Generalised forces, one per coordinate.
    pub forces: Vec<NodeId>,
    /// Derivatives of the states after the coordinates and velocities.
    pub other_derivs: Vec<NodeId>,
    pub quantities: Vec<Quantity>,
    /// Elastic energies, summed into `energy.*`.
    pub elastic: Vec<NodeId>,
    /// Muscle-path geometry for `sanity` to check over the ranges.
    pub geometry: Vec<sanity::GeomCheck>,
    /// Muscle lengths and moment arms for `continuity` to sweep for jumps.
    pub paths: Vec<sanity::PathCheck>,
    /// Sensors being lowered (a sensor may not read itself).
    pub pending_dynamic: HashSet<String>,

    // --- Written by `build_outputs` (sanity.rs).
    pub outputs: Vec<String>,
}

/// The deepest nesting of expression levels, `let`s and parameters lowered:
/// room for the deepest expression the parser takes (256 levels) and for
/// chains of about a hundred definitions, within a 2 MB thread stack even
/// in a debug build.
pub(crate) const MAX_CHAIN: usize = 300;

impl<'a> Ctx<'a> {
    fn new(src: &Arc<Source>, file: &'a File) -> Ctx<'a> {
        Ctx {
            src: src.clone(),
            file,
            diags: Vec::new(),
            dag: Dag::new(),
            params: Vec::new(),
            param_decl: Vec::new(),
            param_done: Vec::new(),
            bindings: HashMap::new(),
            let_values: vec![None; file.lets.len()],
            let_busy: vec![false; file.lets.len()],
            pending_dynamic: HashSet::new(),
            switches: Vec::new(),
            states: Vec::new(),
            inputs: Vec::new(),
            quantities: Vec::new(),
            frictions: Vec::new(),
            coords: Vec::new(),
            subject: None,
            experiment: None,
            overrides: HashMap::new(),
            mech: mechanics::Mechanics::default(),
            forces: Vec::new(),
            other_derivs: Vec::new(),
            outputs: Vec::new(),
            ranges: Vec::new(),
            declared_ranges: Vec::new(),
            duration: None,
            duration_expr: None,
            geometry: Vec::new(),
            paths: Vec::new(),
            elastic: Vec::new(),
            name_kinds: HashMap::new(),
            chain: 0,
        }
    }

    pub fn push(&mut self, d: Diagnostic) {
        self.diags.push(d);
    }

    pub fn has_errors(&self) -> bool {
        self.diags.iter().any(|d| d.is_error())
    }

    /// Evaluates a parameter-only node with the current parameter values.
    pub fn eval_static(&self, n: NodeId) -> f64 {
        let value = |i: u32| {
            self.params
                .get(i as usize)
                .map(|p| p.value)
                .unwrap_or(f64::NAN)
        };
        self.dag.eval_static(n, &value)
    }

    fn run(&mut self, opts: &Options) -> Result<()> {
        self.collect_names();
        if self.has_errors() {
            return Ok(());
        }
        self.select(opts)?;
        self.apply_sets(opts)?;
        self.resolve_params();
        if self.has_errors() {
            return Ok(());
        }
        self.check_other_subjects();
        self.warn_absurd_magnitudes();
        self.build_gravity();
        self.build_tree();
        if self.has_errors() {
            return Ok(());
        }
        self.build_bodies();
        self.build_joint_torques();
        self.build_passive_torques();
        self.build_muscles();
        self.build_torque_inputs();
        if self.has_errors() {
            return Ok(());
        }
        self.build_equations();
        self.build_outputs();
        self.check_unused_lets();
        self.apply_start_overrides();
        self.apply_input_overrides();
        if self.has_errors() {
            return Ok(());
        }
        self.sanity();
        Ok(())
    }

    /// Every global name once; bindings for parameters and lets.
    fn collect_names(&mut self) {
        let mut seen: HashMap<String, (&'static str, Span)> = HashMap::new();
        self.declare_globals(&mut seen);
        let implicit = self.subject_values(&seen);
        self.check_subject_estimates(&seen);
        self.check_duplicate_blocks();
        self.name_kinds = seen;
        self.declare_params(implicit);
    }

    /// Declares one global name of a kind; a reserved or repeated name is
    /// an error.
    fn declare(
        &mut self,
        seen: &mut HashMap<String, (&'static str, Span)>,
        name: &Ident,
        kind: &'static str,
    ) {
        if ["t", "pi", "energy", "gravity"].contains(&name.name.as_str()) {
            self.push(
                Diagnostic::error(format!(
                    "`{}` is reserved and cannot name a {kind}",
                    name.name
                ))
                .at(name.span)
                .help("`t` is time, `pi` the constant, `energy.*` and `gravity.*` are outputs"),
            );
            return;
        }
        if let Some((k, sp)) = seen.get(&name.name) {
            let (l, c) = self.src.line_col(sp.start);
            self.push(
                Diagnostic::error(format!(
                    "duplicate name `{}`: already declared as a {k} at line {l}",
                    name.name
                ))
                .at(name.span)
                .label("declared again here")
                .help(format!(
                    "the first declaration is at {}:{l}:{c}; names must be unique in a model",
                    self.src.name
                )),
            );
        } else {
            seen.insert(name.name.clone(), (kind, name.span));
        }
    }

    /// The names the file declares: parameters, lets, segments, joints and
    /// their coordinates, muscles, inputs and sensors.
    fn declare_globals(&mut self, seen: &mut HashMap<String, (&'static str, Span)>) {
        let f = self.file;
        for p in &f.params {
            self.declare(seen, &p.name, "parameter");
        }
        for l in &f.lets {
            self.declare(seen, &l.name, "let");
        }
        for s in &f.segments {
            self.declare(seen, &s.name, "segment");
        }
        for j in &f.joints {
            self.declare(seen, &j.name, "joint");
            if let Some(c) = &j.coordinate {
                self.declare(seen, &c.name, "coordinate");
                let dot = Ident {
                    name: format!("{}_dot", c.name.name),
                    span: c.name.span,
                };
                self.declare(seen, &dot, "coordinate velocity");
            } else {
                // Reported here, before its uses elsewhere turn up as
                // unknown names.
                self.push(
                    Diagnostic::error(format!("joint `{}` has no coordinate", j.name.name))
                        .at(j.name.span)
                        .help("add `coordinate theta` (and optionally `start 90 deg`) inside the joint"),
                );
            }
        }
        for m in &f.muscles {
            self.declare(seen, &m.name, "muscle");
            if let Some(c) = &m.contractile {
                self.declare(seen, &c.input, "input");
            }
        }
        for u in &f.torque_inputs {
            self.declare(seen, &u.name, "input");
        }
        for s in &f.sensors {
            self.declare(seen, &s.name, "sensor");
        }
    }

    /// Checks what each subject sets; names set but declared nowhere are
    /// returned, to become parameters.
    fn subject_values(&mut self, seen: &HashMap<String, (&'static str, Span)>) -> Vec<Ident> {
        let f = self.file;
        // Names set in subjects but declared nowhere become parameters.
        let mut implicit: Vec<Ident> = Vec::new();
        for s in &f.subjects {
            let mut in_this: HashSet<&str> = HashSet::new();
            for a in &s.values {
                if !in_this.insert(&a.name.name) {
                    self.push(
                        Diagnostic::error(format!(
                            "`{}` is set twice in subject `{}`",
                            a.name.name, s.name.name
                        ))
                        .at(a.name.span),
                    );
                }
                match seen.get(&a.name.name).map(|(k, s)| (*k, *s)) {
                    Some(("parameter", _)) => {}
                    Some((k, _)) => self.push(
                        Diagnostic::error(format!(
                            "subject `{}` sets `{}`, which is a {k}, not a parameter",
                            s.name.name, a.name.name
                        ))
                        .at(a.name.span),
                    ),
                    None => {
                        if !implicit.iter().any(|i| i.name == a.name.name) {
                            implicit.push(a.name.clone());
                        }
                    }
                }
            }
        }
        implicit
    }

    /// A subject's `estimate NAME`: a declared parameter it did not measure.
    fn check_subject_estimates(&mut self, seen: &HashMap<String, (&'static str, Span)>) {
        let f = self.file;
        for s in &f.subjects {
            for e in &s.estimates {
                let what = match seen.get(&e.name.name).map(|(k, _)| *k) {
                    Some("parameter") => None,
                    Some(k) => Some(format!("`{}` is a {k}, not a parameter", e.name.name)),
                    None => Some(format!("`{}` is not declared", e.name.name)),
                };
                if let Some(what) = what {
                    self.push(
                        Diagnostic::error(format!(
                            "subject `{}` estimates {what}",
                            s.name.name
                        ))
                        .at(e.name.span)
                        .help("a subject may only estimate a parameter the model declares (`param NAME : UNIT`)"),
                    );
                } else if s.values.iter().any(|a| a.name.name == e.name.name) {
                    self.push(
                        Diagnostic::error(format!(
                            "subject `{}` both sets and estimates `{}`",
                            s.name.name, e.name.name
                        ))
                        .at(e.name.span),
                    );
                }
            }
        }
    }

    /// Subjects and experiments are named once; one subject at most is the
    /// default.
    fn check_duplicate_blocks(&mut self) {
        let f = self.file;
        let mut subject_names: HashMap<&str, Span> = HashMap::new();
        for s in &f.subjects {
            if let Some(sp) = subject_names.insert(&s.name.name, s.name.span) {
                let _ = sp;
                self.push(
                    Diagnostic::error(format!("duplicate subject `{}`", s.name.name))
                        .at(s.name.span),
                );
            }
        }
        if f.subjects.iter().filter(|s| s.is_default).count() > 1 {
            let second = f
                .subjects
                .iter()
                .filter(|s| s.is_default)
                .nth(1)
                .map(|s| s.name.span)
                .unwrap_or_default();
            self.push(Diagnostic::error("more than one subject is marked `default`").at(second));
        }
        let mut exp_names: HashMap<&str, Span> = HashMap::new();
        for e in &f.experiments {
            if exp_names.insert(&e.name.name, e.name.span).is_some() {
                self.push(
                    Diagnostic::error(format!("duplicate experiment `{}`", e.name.name))
                        .at(e.name.span),
                );
            }
        }
    }

    /// The parameters (declared, then set only in subjects) and the
    /// bindings of parameters and lets.
    fn declare_params(&mut self, implicit: Vec<Ident>) {
        let f = self.file;
        for (i, p) in f.params.iter().enumerate() {
            let unit = p
                .unit
                .as_ref()
                .map(|(u, _)| u.clone())
                .unwrap_or_else(crate::units::Unit::dimensionless);
            self.params.push(Param {
                name: p.name.name.clone(),
                unit,
                value: f64::NAN,
                role: crate::ir::Role::Known,
            });
            self.param_decl.push(Some(i));
            self.param_done.push(params::Resolution::Pending);
            self.bindings
                .insert(p.name.name.clone(), Binding::Param(self.params.len() - 1));
        }
        for id in implicit {
            self.name_kinds
                .insert(id.name.clone(), ("parameter", id.span));
            self.params.push(Param {
                name: id.name.clone(),
                unit: crate::units::Unit::dimensionless(),
                value: f64::NAN,
                role: crate::ir::Role::Known,
            });
            self.param_decl.push(None);
            self.param_done.push(params::Resolution::Pending);
            self.bindings
                .insert(id.name.clone(), Binding::Param(self.params.len() - 1));
        }
        for (i, l) in f.lets.iter().enumerate() {
            self.bindings.insert(l.name.name.clone(), Binding::Let(i));
        }
        if f.gravity.len() > 1 {
            self.push(Diagnostic::error("gravity declared twice").at(f.gravity[1].span));
        }
    }

    fn finish(self) -> Model {
        let n = self.mech.dof;
        let f = self.file;
        Model {
            name: f.name.as_ref().map(|n| n.name.clone()).unwrap_or_default(),
            title: f.title.clone().unwrap_or_default(),
            subject: self.subject.map(|i| f.subjects[i].name.name.clone()),
            experiment: self.experiment.map(|i| f.experiments[i].name.name.clone()),
            dag: self.dag,
            params: self.params,
            states: self.states,
            inputs: self.inputs,
            switches: self.switches,
            frictions: self.frictions,
            dynamics: Dynamics {
                dof: n,
                mass_matrix: self.mech.mass_matrix,
                forces: self.forces,
                other: self.other_derivs,
            },
            quantities: self.quantities,
            outputs: self.outputs,
            duration: self.duration,
            data: self
                .experiment
                .and_then(|i| f.experiments[i].data.as_ref().map(|d| d.0.clone())),
            ranges: self.declared_ranges,
            sensors: f
                .sensors
                .iter()
                .map(|s| crate::ir::Sensor {
                    name: s.name.name.clone(),
                    reads: s.value.as_name(),
                })
                .collect(),
        }
    }
}
