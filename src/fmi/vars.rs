//! The FMU's variables, derived from the compiled model. One function for
//! the modelDescription.xml writer and the runtime in `fmu/`, so that value
//! references, start values and dependencies agree by construction.
//!
//! Value reference = position in the list (0-based); the ModelStructure
//! index = position + 1. Order: parameters, start values of the
//! coordinates and velocities (`theta.start`), inputs, outputs, internal
//! states, state derivatives, other quantities.

use crate::eval::Evaluator;
use crate::ir::expr::{Dag, Node, NodeId};
use crate::ir::{Model, Role, StateKind};
use crate::sim::{Inputs, Method, Stepper};
use crate::units::Dim;
use std::collections::{BTreeSet, HashSet};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A model parameter (index into `model.params`).
    Param(usize),
    /// The start value of a coordinate or velocity state.
    Start(usize),
    /// A model input.
    Input(usize),
    /// A quantity (index into `model.quantities`), output or local.
    Quantity(usize),
    /// An internal state (muscle length, activation) as a local.
    State(usize),
    /// The time derivative of state i.
    Derivative(usize),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    Input,
    Output,
    Local,
}

impl Causality {
    pub fn as_str(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Local => "local",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    Fixed,
    Tunable,
    Continuous,
}

impl Variability {
    pub fn as_str(self) -> &'static str {
        match self {
            Variability::Fixed => "fixed",
            Variability::Tunable => "tunable",
            Variability::Continuous => "continuous",
        }
    }
}

#[derive(Clone, Debug)]
pub struct Var {
    pub name: String,
    pub kind: Kind,
    pub causality: Causality,
    pub variability: Variability,
    /// `exact` for parameters, none for inputs, `calculated` otherwise.
    pub initial: Option<&'static str>,
    pub dim: Dim,
    pub start: Option<f64>,
    pub min: Option<f64>,
    pub max: Option<f64>,
    pub description: String,
    /// Display unit name and factor (display = factor * SI value).
    pub display: Option<(&'static str, f64)>,
    /// For a derivative: the index (0-based) of the variable it derives.
    pub derivative_of: Option<usize>,
    /// The state this variable's value is (outputs that are coordinates too).
    pub state: Option<usize>,
}

/// The variable list with the cross references the runtime needs.
#[derive(Clone, Debug)]
pub struct Vars {
    pub vars: Vec<Var>,
    /// State i -> the variable holding its value.
    pub state_var: Vec<usize>,
    /// State i -> the variable of its derivative.
    pub deriv_var: Vec<usize>,
    /// Input j -> its variable.
    pub input_var: Vec<usize>,
    /// Parameter k -> its variable.
    pub param_var: Vec<usize>,
    /// Position/velocity state i -> its start parameter, if any.
    pub start_var: Vec<Option<usize>>,
    /// Things left out, with the reason (for `msk build` to print).
    pub warnings: Vec<String>,
}

/// Display unit of a dimension (angles in degrees, lengths in mm when declared so).
fn display_for(dim: Dim, declared_mm: bool) -> Option<(&'static str, f64)> {
    let deg = 180.0 / std::f64::consts::PI;
    if dim == Dim::ANGLE {
        Some(("deg", deg))
    } else if dim == Dim::ANGULAR_VELOCITY {
        Some(("deg/s", deg))
    } else if dim == Dim::LENGTH && declared_mm {
        Some(("mm", 1000.0))
    } else {
        None
    }
}

/// Default input values: the experiment's signal at t = 0 with the compiled
/// parameters (an FMU holds an input at its start value until the master
/// sets it).
pub fn input_defaults(model: &Model) -> Vec<f64> {
    let p = model.param_values();
    let nsw = model.switches.len();
    let modes = vec![false; nsw];
    let zeros = vec![0.0; model.states.len()];
    let roots: Vec<NodeId> = model.inputs.iter().map(|u| u.signal).collect();
    let leaves = crate::ir::expr::Leaves {
        params: &p,
        states: &zeros,
        inputs: &[],
        time: 0.0,
        modes: &modes,
    };
    model.dag.eval_many(&roots, &leaves)
}

/// The start state the runtime computes from the compiled parameters with
/// the experiment's input signals (the XML start of `theta.start` is this).
pub fn default_start(ev: &Evaluator, method: Method) -> Result<Vec<f64>, String> {
    let st = Stepper::new(ev, None, 0.0, None, Inputs::Model, method).map_err(|e| e.render())?;
    Ok(st.state().to_vec())
}

/// Which parameters, inputs and states a set of expressions reads.
#[derive(Default, Debug, Clone)]
pub struct Leaves {
    pub params: BTreeSet<usize>,
    pub states: BTreeSet<usize>,
    pub inputs: BTreeSet<usize>,
}

pub fn leaves(dag: &Dag, roots: &[NodeId]) -> Leaves {
    let mut l = Leaves::default();
    for id in dag.reachable(roots) {
        match dag.node(id) {
            Node::Param(i) => {
                l.params.insert(i as usize);
            }
            Node::State(i) => {
                l.states.insert(i as usize);
            }
            Node::Input(i) => {
                l.inputs.insert(i as usize);
            }
            _ => {}
        }
    }
    l
}

/// Builds the variable list. `start` is the default start state
/// (`default_start`).
pub fn variables(model: &Model, start: &[f64]) -> Vars {
    let mut b = Builder {
        model,
        vars: Vec::new(),
        names: HashSet::new(),
        warnings: Vec::new(),
        state_var: vec![usize::MAX; model.states.len()],
    };
    let param_var = b.params();
    let start_var = b.starts(start);
    let input_var = b.inputs();
    let out_q = b.output_quantities();
    for &qi in &out_q {
        b.quantity(qi, true);
    }
    b.internal_states();
    let deriv_var = b.derivatives();
    let input_names: HashSet<&str> = model.inputs.iter().map(|u| u.name.as_str()).collect();
    for qi in 0..model.quantities.len() {
        if !out_q.contains(&qi) && !input_names.contains(model.quantities[qi].name.as_str()) {
            b.quantity(qi, false);
        }
    }
    Vars {
        vars: b.vars,
        state_var: b.state_var,
        deriv_var,
        input_var,
        param_var,
        start_var,
        warnings: b.warnings,
    }
}

/// The variable list as it is built, in value-reference order.
struct Builder<'m> {
    model: &'m Model,
    vars: Vec<Var>,
    names: HashSet<String>,
    warnings: Vec<String>,
    /// State i -> its variable (usize::MAX until known).
    state_var: Vec<usize>,
}

/// A variable with the fields most variables share.
fn plain(name: String, kind: Kind, causality: Causality, dim: Dim, description: String) -> Var {
    Var {
        name,
        kind,
        causality,
        variability: Variability::Continuous,
        initial: Some("calculated"),
        dim,
        start: None,
        min: None,
        max: None,
        description,
        display: display_for(dim, false),
        derivative_of: None,
        state: None,
    }
}

impl Builder<'_> {
    /// `base`, or `base` with underscores appended until no variable has it.
    fn unique(&mut self, base: String) -> String {
        let mut name = base;
        while self.names.contains(&name) {
            name.push('_');
        }
        self.names.insert(name.clone());
        name
    }

    fn push(&mut self, var: Var) -> usize {
        self.vars.push(var);
        self.vars.len() - 1
    }

    fn is_coord(&self, name: &str) -> bool {
        self.model.states.iter().any(|s| {
            s.name == name && matches!(s.kind, StateKind::Position(_) | StateKind::Velocity(_))
        })
    }

    /// Parameters: tunable when the dynamics, outputs or input signals read
    /// them, fixed when only start expressions do.
    fn params(&mut self) -> Vec<usize> {
        let model = self.model;
        let dynamic_params = leaves(&model.dag, &dynamic_roots(model)).params;
        let mut param_var = Vec::new();
        for (k, p) in model.params.iter().enumerate() {
            let (mut min, mut max) = (None, None);
            if let Role::Estimated { lower, upper, .. } = p.role {
                let (lo, hi) = (lower.min(p.value), upper.max(p.value));
                if lo < lower || hi > upper {
                    self.warnings.push(format!("parameter `{}` = {} lies outside its declared bounds [{lower}, {upper}]; min/max widened", p.name, p.value));
                }
                min = Some(lo);
                max = Some(hi);
            }
            self.names.insert(p.name.clone());
            let mut var = plain(
                p.name.clone(),
                Kind::Param(k),
                Causality::Parameter,
                p.unit.dim,
                match &p.role {
                    Role::Known => "known parameter".into(),
                    Role::Estimated { guess, .. } => {
                        format!("parameter to estimate (guess {guess})")
                    }
                },
            );
            var.variability = if dynamic_params.contains(&k) {
                Variability::Tunable
            } else {
                Variability::Fixed
            };
            var.initial = Some("exact");
            var.start = Some(p.value);
            var.min = min;
            var.max = max;
            var.display = display_for(p.unit.dim, p.unit.text == "mm");
            param_var.push(self.push(var));
        }
        param_var
    }

    /// `theta.start` for every coordinate and velocity: exact parameters,
    /// the only way to set where a state starts (states are not settable).
    fn starts(&mut self, start: &[f64]) -> Vec<Option<usize>> {
        let model = self.model;
        let mut start_var = vec![None; model.states.len()];
        for (i, s) in model.states.iter().enumerate() {
            if !matches!(s.kind, StateKind::Position(_) | StateKind::Velocity(_)) {
                continue;
            }
            let name = self.unique(format!("{}.start", s.name));
            let l = leaves(&model.dag, &[s.start]);
            let follows = if l.params.is_empty() && l.states.is_empty() && l.inputs.is_empty() {
                String::new()
            } else {
                "; the model computes it from its parameters, but as an exact start it keeps this value when they change".into()
            };
            let mut var = plain(
                name,
                Kind::Start(i),
                Causality::Parameter,
                s.unit.dim,
                format!(
                    "start value of {} (set this to start elsewhere: the state itself cannot be set){follows}",
                    s.name
                ),
            );
            var.variability = Variability::Fixed;
            var.initial = Some("exact");
            var.start = Some(start[i]);
            start_var[i] = Some(self.push(var));
        }
        start_var
    }

    /// Inputs: they play the experiment's signal until the host sets them.
    fn inputs(&mut self) -> Vec<usize> {
        let model = self.model;
        let defaults = input_defaults(model);
        let mut input_var = Vec::new();
        for (j, u) in model.inputs.iter().enumerate() {
            if self.names.contains(&u.name) {
                self.warnings
                    .push(format!("input `{}` has the name of a parameter", u.name));
            }
            self.names.insert(u.name.clone());
            let contractile = matches!(u.kind, crate::ir::InputKind::Contractile(_));
            let what = match &u.kind {
                crate::ir::InputKind::Contractile(m) => {
                    format!("contractile-element tension of {m}")
                }
                crate::ir::InputKind::Torque(j) => format!("external torque on {j}"),
            };
            let signal = crate::ir::print::Namer::new(model, &[u.signal]).expr(u.signal);
            let mut var = plain(
                u.name.clone(),
                Kind::Input(j),
                Causality::Input,
                u.unit.dim,
                format!(
                    "{what}; plays its signal {signal} (the experiment's input) until the host sets it, then holds the host's value"
                ),
            );
            var.initial = None;
            var.start = Some(defaults[j]);
            var.min = contractile.then(|| 0.0f64.min(defaults[j]));
            var.display = None;
            input_var.push(self.push(var));
        }
        input_var
    }

    /// The outputs: the declared ones (not inputs), then every coordinate
    /// and velocity that has a quantity of its name.
    fn output_quantities(&self) -> Vec<usize> {
        let model = self.model;
        let input_names: HashSet<&str> = model.inputs.iter().map(|u| u.name.as_str()).collect();
        let mut out_q: Vec<usize> = Vec::new();
        for name in &model.outputs {
            if let Some(qi) = model.quantities.iter().position(|q| &q.name == name)
                && !out_q.contains(&qi)
                && !input_names.contains(name.as_str())
            {
                out_q.push(qi);
            }
        }
        for s in &model.states {
            if self.is_coord(&s.name)
                && let Some(qi) = model.quantities.iter().position(|q| q.name == s.name)
                && !out_q.contains(&qi)
            {
                out_q.push(qi);
            }
        }
        out_q
    }

    fn quantity(&mut self, qi: usize, output: bool) {
        let q = &self.model.quantities[qi];
        if q.delay.is_some() {
            self.warnings.push(format!("quantity `{}` has a measurement delay, which the FMU runtime does not model; left out", q.name));
            return;
        }
        if self.names.contains(&q.name) {
            return;
        }
        self.names.insert(q.name.clone());
        let state = self
            .model
            .states
            .iter()
            .position(|s| s.name == q.name && self.is_coord(&s.name));
        if let Some(s) = state {
            self.state_var[s] = self.vars.len();
        }
        let causality = if output {
            Causality::Output
        } else {
            Causality::Local
        };
        let mut var = plain(
            q.name.clone(),
            Kind::Quantity(qi),
            causality,
            q.dim,
            q.description.clone(),
        );
        var.state = state;
        self.push(var);
    }

    /// States without a quantity of their name, as locals.
    fn internal_states(&mut self) {
        for (i, s) in self.model.states.iter().enumerate() {
            if self.state_var[i] != usize::MAX {
                continue;
            }
            let name = self.unique(s.name.clone());
            let description = match &s.kind {
                StateKind::MuscleLength(m) => format!("internal length of {m}"),
                StateKind::Activation(m) => format!("filtered contractile force of {m}"),
                _ => "state".into(),
            };
            let mut var = plain(
                name,
                Kind::State(i),
                Causality::Local,
                s.unit.dim,
                description,
            );
            var.state = Some(i);
            self.state_var[i] = self.push(var);
        }
    }

    fn derivatives(&mut self) -> Vec<usize> {
        let mut deriv_var = Vec::new();
        for (i, s) in self.model.states.iter().enumerate() {
            let name = self.unique(format!("der({})", self.vars[self.state_var[i]].name));
            let dim = s.unit.dim.div(Dim::TIME);
            let mut var = plain(
                name,
                Kind::Derivative(i),
                Causality::Local,
                dim,
                format!("time derivative of {}", s.name),
            );
            var.derivative_of = Some(self.state_var[i]);
            deriv_var.push(self.push(var));
        }
        deriv_var
    }
}

/// Roots of everything that runs while stepping: the dynamics, switches,
/// quantities, input signals and friction.
fn dynamic_roots(model: &Model) -> Vec<NodeId> {
    let mut roots = model.dynamics.roots();
    roots.extend(model.switches.iter().map(|s| s.zero_crossing));
    roots.extend(model.quantities.iter().map(|q| q.expr));
    roots.extend(model.quantities.iter().filter_map(|q| q.delay));
    roots.extend(model.inputs.iter().map(|u| u.signal));
    for f in &model.frictions {
        roots.push(f.velocity);
        roots.push(f.torque);
        roots.extend(&f.jacobian);
    }
    roots
}

/// The parameters the signals of these inputs read: an input the host has
/// not set plays its signal, so at initialization they act through it.
fn signal_params(model: &Model, v: &Vars, l: &Leaves) -> Vec<usize> {
    let signals: Vec<NodeId> = l.inputs.iter().map(|&u| model.inputs[u].signal).collect();
    leaves(&model.dag, &signals)
        .params
        .iter()
        .map(|&p| v.param_var[p])
        .collect()
}

/// Dependencies for ModelStructure, as 0-based variable indices.
pub struct Structure {
    /// Per output variable: the states and inputs it depends on.
    pub outputs: Vec<(usize, Vec<usize>)>,
    /// Per derivative variable: the states and inputs it depends on.
    pub derivatives: Vec<(usize, Vec<usize>)>,
    /// Outputs, states and derivatives at initialization: the parameters,
    /// start values and inputs they depend on. Sorted by index.
    pub initial: Vec<(usize, Vec<usize>)>,
}

pub fn structure(model: &Model, v: &Vars) -> Structure {
    let dag = &model.dag;
    let d = &model.dynamics;
    let n = d.dof;
    let to_vars = |l: &Leaves| -> Vec<usize> {
        let mut out: Vec<usize> = l
            .states
            .iter()
            .map(|&s| v.state_var[s])
            .chain(l.inputs.iter().map(|&u| v.input_var[u]))
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    };
    // Right-hand side roots of each state's derivative.
    let mut accel: Vec<NodeId> = d.mass_matrix.iter().chain(&d.forces).copied().collect();
    for f in &model.frictions {
        accel.push(f.velocity);
        accel.push(f.torque);
        accel.extend(&f.jacobian);
    }
    let deriv_leaves: Vec<Leaves> = (0..model.states.len())
        .map(|i| {
            if i < n {
                let mut l = Leaves::default();
                l.states.insert(n + i);
                l
            } else if i < 2 * n {
                leaves(dag, &accel)
            } else {
                leaves(dag, &[d.other[i - 2 * n]])
            }
        })
        .collect();
    let mut outputs = Vec::new();
    let mut derivatives = Vec::new();
    for (k, var) in v.vars.iter().enumerate() {
        match (var.kind, var.causality) {
            (Kind::Quantity(qi), Causality::Output) => {
                outputs.push((k, to_vars(&leaves(dag, &[model.quantities[qi].expr]))))
            }
            (Kind::Derivative(i), _) => derivatives.push((k, to_vars(&deriv_leaves[i]))),
            _ => {}
        }
    }
    // Initialization: what each state's start value depends on.
    let ns = model.states.len();
    let mut start_deps: Vec<Option<BTreeSet<usize>>> = vec![None; ns];
    fn start_of(
        model: &Model,
        v: &Vars,
        i: usize,
        memo: &mut Vec<Option<BTreeSet<usize>>>,
        depth: usize,
    ) -> BTreeSet<usize> {
        if let Some(s) = &memo[i] {
            return s.clone();
        }
        let mut out = BTreeSet::new();
        if let Some(sv) = v.start_var[i] {
            out.insert(sv);
        }
        let l = leaves(&model.dag, &[model.states[i].start]);
        out.extend(l.params.iter().map(|&p| v.param_var[p]));
        out.extend(l.inputs.iter().map(|&u| v.input_var[u]));
        out.extend(signal_params(model, v, &l));
        if depth < model.states.len() {
            for &s in &l.states {
                if s != i {
                    out.extend(start_of(model, v, s, memo, depth + 1));
                }
            }
        }
        memo[i] = Some(out.clone());
        out
    }
    let init_of = |roots: &[NodeId],
                   extra_states: &BTreeSet<usize>,
                   memo: &mut Vec<Option<BTreeSet<usize>>>|
     -> Vec<usize> {
        let l = leaves(dag, roots);
        let mut out: BTreeSet<usize> = l.params.iter().map(|&p| v.param_var[p]).collect();
        out.extend(l.inputs.iter().map(|&u| v.input_var[u]));
        out.extend(signal_params(model, v, &l));
        for &s in l.states.iter().chain(extra_states) {
            out.extend(start_of(model, v, s, memo, 0));
        }
        out.into_iter().collect()
    };
    let mut initial = Vec::new();
    for (k, var) in v.vars.iter().enumerate() {
        let deps = match var.kind {
            Kind::Quantity(qi) if var.causality == Causality::Output => init_of(
                &[model.quantities[qi].expr],
                &BTreeSet::new(),
                &mut start_deps,
            ),
            Kind::State(i) => {
                let one: BTreeSet<usize> = [i].into();
                init_of(&[], &one, &mut start_deps)
            }
            Kind::Derivative(i) => {
                let mut roots = Vec::new();
                let mut st = BTreeSet::new();
                if i < n {
                    st.insert(n + i);
                } else if i < 2 * n {
                    roots = accel.clone();
                } else {
                    roots.push(d.other[i - 2 * n]);
                }
                init_of(&roots, &st, &mut start_deps)
            }
            _ => continue,
        };
        initial.push((k, deps));
    }
    Structure {
        outputs,
        derivatives,
        initial,
    }
}
