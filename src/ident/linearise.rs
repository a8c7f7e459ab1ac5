//! Exact linearisation of a compiled model at an experiment's operating
//! point: the DAG is differentiated symbolically (`Dag::diff`) and every
//! node is then evaluated exactly (`exact`), known parameters as rationals
//! and the estimated ones as symbols, into rational functions of the
//! estimated parameters.
//!
//! The mechanical part is M(q) q'' = f(q, q', u, p). At an equilibrium
//! f = 0, so M d(q'') = df: the linear model is kept in descriptor form
//! E dx' = A dx + B du with M in E, never inverted (the transfer functions
//! come from determinants, `tf`). The other states x' = g(x, u, p) are
//! differentiated directly.

use super::exact::{Exact, R};
use super::poly::{Q, RatFunc, rational_from_f64};
pub use super::rest::depends_on_time;
use super::rest::{SideVisit, branches_entered, find_rest, modes_at, round_to, sides_visited};
use crate::eval::Evaluator;
use crate::ir::expr::{Node, NodeId};
use crate::ir::{Model, StateKind};
use crate::units::Dim;
use num_traits::Zero;
use serde::Serialize;
use std::cell::RefCell;
use std::collections::{BTreeSet, HashMap};

/// The estimated parameters of an analysis: the symbols of the rational
/// functions. Rational functions carry one more variable, `s` (last).
#[derive(Clone, Debug)]
pub struct Symbols {
    pub names: Vec<String>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Values in the compiled model (the subject's, else the guess).
    pub nominal: Vec<f64>,
}

impl Symbols {
    pub fn len(&self) -> usize {
        self.names.len()
    }
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }
    /// Number of variables of the rational functions (symbols and s).
    pub fn nv(&self) -> usize {
        self.names.len() + 1
    }
    pub fn s(&self) -> usize {
        self.names.len()
    }
    /// Names including `s`, for printing.
    pub fn all_names(&self) -> Vec<String> {
        let mut v = self.names.clone();
        v.push("s".into());
        v
    }
    pub fn nominal_point(&self) -> Vec<f64> {
        let mut v = self.nominal.clone();
        v.push(0.0);
        v
    }
}

/// Where the model was linearised.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OpKind {
    /// The start state is an equilibrium for every parameter value.
    StartEquilibrium,
    /// The rest state (equilibrium at the nominal parameter values, or
    /// given), the start state is not one: the release is an initial
    /// condition about it.
    Rest,
    /// A linear system given directly.
    Given,
}

/// One switch at the operating point.
#[derive(Clone, Debug, Serialize)]
pub struct SwitchAt {
    pub name: String,
    pub description: String,
    pub on: bool,
    /// The switch function's value (at the nominal parameter values).
    pub value: f64,
    /// On (or within rounding of) its switching surface.
    pub boundary: bool,
}

/// A linear state-space model dx' = A dx + B du, dy = C dx + D du with
/// entries rational in the estimated parameters, and the deviation of the
/// start state from the operating point.
#[derive(Clone, Debug)]
pub struct Linear {
    pub state_names: Vec<String>,
    pub input_names: Vec<String>,
    pub output_names: Vec<String>,
    pub a: Vec<Vec<RatFunc>>,
    pub b: Vec<Vec<RatFunc>>,
    pub c: Vec<Vec<RatFunc>>,
    pub d: Vec<Vec<RatFunc>>,
    /// x(0) - x_op when the start is not the operating point.
    pub x0: Option<Vec<RatFunc>>,
    /// The descriptor matrix of E dx' = A dx + B du (the mass matrix in
    /// the velocity rows); None: the identity.
    pub e: Option<Vec<Vec<RatFunc>>>,
    /// Per output: a pure delay T, which multiplies its responses by
    /// e^(-sT) (not rational: analysed as a coefficient of its own).
    pub delays: Vec<Option<RatFunc>>,
    /// The side of the switching surfaces this linearisation holds on, when
    /// the experiment visits several.
    pub side: Option<String>,
}

/// The operating point and everything said about it.
#[derive(Clone, Debug)]
pub struct Operating {
    pub kind: OpKind,
    /// Exact state values (rational in the estimated parameters).
    pub states: Vec<RatFunc>,
    /// The same at the nominal values, SI.
    pub states_f64: Vec<f64>,
    pub start_f64: Vec<f64>,
    pub switches: Vec<SwitchAt>,
    /// The static balance f(x_op, u_op) = 0 where it is not an identity
    /// (the rest case): equations the parameters obey if the rest state is
    /// observed.
    pub static_eqs: Vec<(String, RatFunc)>,
    /// The measured outputs' readings at the operating point where they
    /// depend on the estimated parameters (a sensor offset): observed with
    /// the rest state.
    pub static_readings: Vec<(String, RatFunc)>,
    pub notes: Vec<String>,
    /// Transcendental constants evaluated to rationals (parameter-free).
    pub approximated: BTreeSet<String>,
    /// Whether the rest state was given rather than found.
    pub rest_given: bool,
}

/// What to linearise for.
#[derive(Clone, Debug, Default)]
pub struct LinOptions {
    /// Measured outputs (quantity names); empty: the default rule.
    pub outputs: Vec<String>,
    /// Rest coordinates given as observed (state name, SI value).
    pub rest: Vec<(String, f64)>,
}

/// The measured outputs: those asked for, else the model's outputs that
/// are coordinates, their velocities or sensors, without a velocity whose
/// coordinate is measured too (it adds nothing).
pub fn measured_outputs(model: &Model, asked: &[String]) -> R<(Vec<String>, Vec<String>)> {
    let mut notes = Vec::new();
    if !asked.is_empty() {
        for a in asked {
            if model.quantity(a).is_none() {
                let known: Vec<&str> = model.quantities.iter().map(|q| q.name.as_str()).collect();
                return Err(format!(
                    "no output `{a}` in the model (outputs: {})",
                    known.join(", ")
                ));
            }
        }
        return Ok((asked.to_vec(), notes));
    }
    let mut picked: Vec<String> = Vec::new();
    let mut skipped: Vec<String> = Vec::new();
    for name in &model.outputs {
        let Some(q) = model.quantity(name) else {
            continue;
        };
        let kinematic =
            matches!(model.dag.node(q.expr), Node::State(_)) || q.description == "sensor";
        if kinematic {
            picked.push(name.clone());
        } else {
            skipped.push(name.clone());
        }
    }
    // Drop velocities of measured coordinates.
    let n = model.dynamics.dof;
    let pos_measured = |i: usize| {
        picked.iter().any(|p| {
            model
                .quantity(p)
                .is_some_and(|q| model.dag.node(q.expr) == Node::State(i as u32))
        })
    };
    let mut out = Vec::new();
    for p in &picked {
        let q = model.quantity(p).map(|q| model.dag.node(q.expr));
        if let Some(Node::State(j)) = q
            && (j as usize) >= n
            && (j as usize) < 2 * n
            && pos_measured(j as usize - n)
        {
            notes.push(format!(
                "`{p}` is the derivative of a measured output and adds nothing"
            ));
            continue;
        }
        out.push(p.clone());
    }
    if !skipped.is_empty() {
        notes.push(format!(
            "not measured by default (internal forces cannot be measured in vivo; ask for them as outputs): {}",
            skipped.join(", ")
        ));
    }
    if out.is_empty() {
        return Err("the model has no measurable output (a coordinate, its velocity or a sensor); name the outputs to use".into());
    }
    Ok((out, notes))
}

/// Everything fixed for one experiment's linearisation.
struct Ctx<'a> {
    model: &'a Model,
    ev: Evaluator,
    nv: usize,
    n: usize,
    ns: usize,
    params: Vec<f64>,
    param_q: Vec<Q>,
    param_names: Vec<String>,
    sym_of_param: &'a [Option<usize>],
    nominal: Vec<f64>,
    /// Input values at t = 0, in f64 and exactly.
    u0: Vec<f64>,
    u_exact: Vec<RatFunc>,
    approximated: RefCell<BTreeSet<String>>,
}

impl<'a> Ctx<'a> {
    fn new(model: &'a Model, syms: &Symbols, sym_of_param: &'a [Option<usize>]) -> R<Ctx<'a>> {
        let params = model.param_values();
        let mut nominal = syms.nominal.clone();
        nominal.push(0.0);
        let ev = Evaluator::new(model.clone());
        let ns = model.states.len();
        let (modes0, _) = modes_at(
            &ev,
            &params,
            0.0,
            &vec![0.0; ns],
            &vec![0.0; model.inputs.len()],
        );
        let mut u0 = vec![0.0; model.inputs.len()];
        {
            let mut ws = ev.workspace_with(&params);
            ev.input_signals(&mut ws, 0.0, &modes0, &mut u0);
        }
        let mut ctx = Ctx {
            model,
            ev,
            nv: syms.nv(),
            n: model.dynamics.dof,
            ns,
            param_q: params
                .iter()
                .map(|v| rational_from_f64(*v).unwrap_or_else(Q::zero))
                .collect(),
            params,
            param_names: model.params.iter().map(|p| p.name.clone()).collect(),
            sym_of_param,
            nominal,
            u0,
            u_exact: Vec::new(),
            approximated: RefCell::new(BTreeSet::new()),
        };
        let u_exact = {
            let mut cx = ctx.exact(vec![None; ns], &[], &modes0);
            let out: R<Vec<RatFunc>> = model.inputs.iter().map(|u| cx.eval(u.signal)).collect();
            ctx.approximated.borrow_mut().extend(cx.approximated);
            out?
        };
        ctx.u_exact = u_exact;
        Ok(ctx)
    }

    fn exact<'b>(
        &'b self,
        states: Vec<Option<RatFunc>>,
        inputs: &'b [RatFunc],
        modes: &'b [bool],
    ) -> Exact<'b> {
        Exact {
            dag: &self.model.dag,
            nv: self.nv,
            sym_of_param: self.sym_of_param,
            param_q: &self.param_q,
            param_names: &self.param_names,
            nominal: self.nominal.clone(),
            states,
            inputs,
            modes,
            memo: HashMap::new(),
            approximated: BTreeSet::new(),
            notes: BTreeSet::new(),
        }
    }

    /// Values of `roots` at exact states (None: not needed), the inputs at
    /// t = 0 and the modes.
    fn values(&self, states: &[RatFunc], modes: &[bool], roots: &[NodeId]) -> Vec<R<RatFunc>> {
        let mut cx = self.exact(
            states.iter().cloned().map(Some).collect(),
            &self.u_exact,
            modes,
        );
        let out = roots.iter().map(|r| cx.eval(*r)).collect();
        self.approximated.borrow_mut().extend(cx.approximated);
        out
    }

    /// The start state exactly (internal states may use the coordinates),
    /// with the coordinates and velocities given or from the model.
    fn start_states(&self, coords: Option<&[RatFunc]>, modes: &[bool]) -> R<Vec<RatFunc>> {
        let (n, ns, model) = (self.n, self.ns, self.model);
        let mut states: Vec<Option<RatFunc>> = vec![None; ns];
        if let Some(c) = coords {
            for i in 0..2 * n {
                states[i] = Some(c[i].clone());
            }
        }
        for _pass in 0..=ns {
            let mut progress = false;
            for i in 0..ns {
                if states[i].is_some() {
                    continue;
                }
                let mut cx = self.exact(states.clone(), &self.u_exact, modes);
                match cx.eval(model.states[i].start) {
                    Ok(v) => {
                        states[i] = Some(v);
                        self.approximated.borrow_mut().extend(cx.approximated);
                        progress = true;
                    }
                    Err(e) if e.contains("not yet known") => {}
                    Err(e) => return Err(format!("start of `{}`: {e}", model.states[i].name)),
                }
            }
            if !progress {
                break;
            }
        }
        states
            .into_iter()
            .enumerate()
            .map(|(i, s)| {
                s.ok_or_else(|| format!("cannot evaluate the start of `{}`", model.states[i].name))
            })
            .collect()
    }

    /// The static residual f and g at a state (velocities as given).
    fn residual(&self, states: &[RatFunc], modes: &[bool]) -> Vec<R<RatFunc>> {
        let d = &self.model.dynamics;
        let roots: Vec<NodeId> = d.forces.iter().chain(&d.other).copied().collect();
        self.values(states, modes, &roots)
    }

    fn modes_at(&self, x: &[f64]) -> (Vec<bool>, Vec<f64>) {
        modes_at(&self.ev, &self.params, 0.0, x, &self.u0)
    }

    /// Estimated parameters the dynamics involve with the given modes.
    fn params_reached(&self, modes: &[bool]) -> BTreeSet<usize> {
        let mut todo = self.model.dynamics.roots();
        let mut seen = std::collections::HashSet::new();
        let mut out = BTreeSet::new();
        while let Some(id) = todo.pop() {
            if !seen.insert(id) {
                continue;
            }
            match self.model.dag.node(id) {
                Node::Select(s, a, b) => {
                    todo.push(if modes.get(s as usize).copied().unwrap_or(false) {
                        a
                    } else {
                        b
                    })
                }
                Node::Param(i) => {
                    if let Some(k) = self.sym_of_param.get(i as usize).copied().flatten() {
                        out.insert(k);
                    }
                }
                node => todo.extend(node.children()),
            }
        }
        out
    }
}

/// The operating point before its switch modes are settled.
struct Point {
    kind: OpKind,
    exact: Vec<RatFunc>,
    f64: Vec<f64>,
    static_eqs: Vec<(String, RatFunc)>,
}

/// The start as the operating point when it is an equilibrium for every
/// parameter value. An observed rest given with it then only says that the
/// start equals it: a static equation, kept apart from the transient.
fn start_as_rest(ctx: &Ctx, start: &[RatFunc], start_f64: &[f64], opts: &LinOptions) -> R<Point> {
    let mut static_eqs = Vec::new();
    for (name, v) in &opts.rest {
        let i = rest_index(ctx.model, name)?;
        let q = rational_from_f64(*v).ok_or("rest state is not finite")?;
        let g = start[i].sub(&RatFunc::constant(ctx.nv, q));
        if g.is_zero() {
            continue;
        }
        if g.as_constant().is_some() {
            return Err(format!(
                "--rest {name}: the start is an equilibrium for every parameter value and lies at {} (SI), not at the given rest",
                start_f64[i]
            ));
        }
        static_eqs.push((format!("observed rest of `{name}` equals its start"), g));
    }
    Ok(Point {
        kind: OpKind::StartEquilibrium,
        exact: start.to_vec(),
        f64: start_f64.to_vec(),
        static_eqs,
    })
}

fn rest_index(model: &Model, name: &str) -> R<usize> {
    model
        .state_index(name)
        .filter(|&i| i < model.dynamics.dof)
        .ok_or_else(|| format!("--rest {name}: not a coordinate of the model"))
}

/// The rest state, given or found at the nominal values, as the operating
/// point; the static balance there is what the parameters obey.
fn rest_point(ctx: &Ctx, start: &[f64], opts: &LinOptions, notes: &mut Vec<String>) -> R<Point> {
    let (n, ns, nv, model) = (ctx.n, ctx.ns, ctx.nv, ctx.model);
    let rest_given = !opts.rest.is_empty();
    let mut x = start.to_vec();
    if rest_given {
        x[n..2 * n].fill(0.0);
        for (name, v) in &opts.rest {
            x[rest_index(model, name)?] = *v;
        }
    } else {
        x = find_rest(&ctx.ev, model, &ctx.params, start, &ctx.u0).ok_or_else(|| {
            "the start state is not an equilibrium and no stable rest state was found near it; \
             give the observed rest with --rest"
                .to_string()
        })?;
        // An observed angle is read to 0.01 deg, a length to 0.01 mm.
        for (xi, st) in x.iter_mut().zip(&model.states).take(n) {
            let angle = st.unit.dim == Dim::ANGLE && matches!(st.kind, StateKind::Position(_));
            *xi = round_to(*xi, if angle { 0.01f64.to_radians() } else { 1e-5 });
        }
    }
    let mut coords: Vec<RatFunc> = Vec::with_capacity(2 * n);
    for (i, xi) in x.iter().enumerate().take(2 * n) {
        let q = if i < n {
            rational_from_f64(*xi).ok_or("rest state is not finite")?
        } else {
            Q::zero()
        };
        coords.push(RatFunc::constant(nv, q));
    }
    let (m, _) = ctx.modes_at(&x);
    let mut op = ctx.start_states(Some(&coords), &m)?;
    let res = ctx.residual(&op, &m);
    // Internal states at their equilibrium given the coordinates.
    if res[n..].iter().any(|v| !matches!(v, Ok(v) if v.is_zero())) {
        // Not an identity: use the numbers found.
        for i in 2 * n..ns {
            op[i] = RatFunc::constant(nv, rational_from_f64(x[i]).unwrap_or_else(Q::zero));
        }
        notes.push(
            "the internal states at rest are taken at their values for the nominal parameters"
                .into(),
        );
    }
    let mut xf = x.clone();
    for i in 2 * n..ns {
        xf[i] = op[i].eval_f64(&ctx.nominal);
    }
    let mut static_eqs = Vec::new();
    for (k, r) in res.iter().enumerate().take(n) {
        let what = format!("static balance of `{}`", model.states[k].name);
        match r {
            Ok(r) if r.is_zero() => {}
            // Found at the nominal values and read to 0.01 deg: a constant
            // left is the rounding, not information.
            Ok(r) if r.as_constant().is_some() && !rest_given => {}
            Ok(r) if r.as_constant().is_some() => {
                return Err(format!(
                    "--rest: the given rest is not an equilibrium for any value of the estimated parameters: \
                     the net generalised force on `{}` there is {} (SI) whatever they are, so the model drifts from it; \
                     give the rest the experiment settles to",
                    model.states[k].name,
                    crate::ir::print::fmt_sig(r.eval_f64(&ctx.nominal))
                ));
            }
            Ok(r) => static_eqs.push((what, r.clone())),
            Err(e) => notes.push(format!("the {what} is not used: {e}")),
        }
    }
    Ok(Point {
        kind: OpKind::Rest,
        exact: op,
        f64: xf,
        static_eqs,
    })
}

/// The linearisation's sides: one set of modes per side of the switching
/// surfaces the experiment visits, with its initial condition.
struct Side {
    modes: Vec<bool>,
    label: Option<String>,
    /// Start of this side's free response (None: the release's start).
    entry: Option<Vec<f64>>,
}

/// Switch modes at the operating point. A switch exactly on its surface
/// takes the branch the experiment moves it into; a release that crosses
/// the surface gets one linearisation per side it visits.
fn sides(
    ctx: &Ctx,
    pt: &Point,
    start: &[f64],
    notes: &mut Vec<String>,
) -> (Vec<Side>, Vec<SwitchAt>) {
    let model = ctx.model;
    let (mut modes, z) = ctx.modes_at(&pt.f64);
    // A guarded switch whose guard is off does not act: left alone.
    let guard_on = |k: usize, modes: &[bool]| {
        model.switches[k]
            .guard
            .is_none_or(|(g, want)| modes.get(g).copied() == Some(want))
    };
    let on_surface: Vec<usize> = (0..z.len())
        .filter(|&k| {
            z[k].abs() <= 1e-9
                && guard_on(k, &modes)
                && !depends_on_time(model, model.switches[k].zero_crossing)
        })
        .collect();
    let released = matches!(pt.kind, OpKind::Rest);
    let mut visits: Vec<SideVisit> = Vec::new();
    if !on_surface.is_empty() {
        if released {
            visits = sides_visited(&ctx.ev, &ctx.params, start, model.duration, &on_surface);
        } else {
            let entered =
                branches_entered(&ctx.ev, &ctx.params, &pt.f64, model.duration, &on_surface);
            for &(k, on) in &entered {
                modes[k] = on;
            }
            for &k in &on_surface {
                let why = if entered.iter().any(|&(j, _)| j == k) {
                    "the branch the experiment moves it into"
                } else {
                    "the experiment never moves it off the surface"
                };
                notes.push(format!(
                    "`{}` is on its switching surface at the operating point ({}): linearised with it {} ({why}); the linearisation holds on that side only",
                    model.switches[k].name,
                    model.switches[k].description,
                    if modes[k] { "on" } else { "off" }
                ));
            }
        }
    }
    let switches = switch_report(model, &modes, &z);
    if visits.is_empty() {
        if released && !on_surface.is_empty() {
            notes.push("the release could not be simulated to see which sides of the switching surfaces it visits: linearised with them off; the verdicts hold on that side only".into());
        }
        return (
            vec![Side {
                modes,
                label: None,
                entry: None,
            }],
            switches,
        );
    }
    let name_side = |v: &SideVisit| -> String {
        v.modes
            .iter()
            .map(|&(k, on)| {
                format!(
                    "{} {}",
                    model.switches[k].name,
                    if on { "on" } else { "off" }
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    let surfaces: Vec<String> = on_surface
        .iter()
        .map(|&k| {
            format!(
                "`{}` ({})",
                model.switches[k].name, model.switches[k].description
            )
        })
        .collect();
    if visits.len() == 1 {
        notes.push(format!(
            "{} on its switching surface at the rest: the release stays on one side ({}) and is linearised there",
            surfaces.join(", "),
            name_side(&visits[0])
        ));
    } else {
        notes.push(format!(
            "{} on its switching surface at the rest, and the release crosses it: each side it visits ({}) is linearised, the first from the start, the others from the state where the release first enters them (simulated at the nominal values); the verdicts are from all sides together",
            surfaces.join(", "),
            visits.iter().map(&name_side).collect::<Vec<_>>().join("; ")
        ));
    }
    let out = visits
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let mut m = modes.clone();
            for &(k, on) in &v.modes {
                m[k] = on;
            }
            Side {
                modes: m,
                label: (visits.len() > 1).then(|| name_side(v)),
                entry: (i > 0).then(|| v.entry.clone()),
            }
        })
        .collect();
    (out, switches)
}

fn switch_report(model: &Model, modes: &[bool], z: &[f64]) -> Vec<SwitchAt> {
    model
        .switches
        .iter()
        .enumerate()
        .filter(|(_, s)| !depends_on_time(model, s.zero_crossing))
        .map(|(k, s)| {
            let guard_off = s
                .guard
                .is_some_and(|(g, want)| modes.get(g).copied() != Some(want));
            SwitchAt {
                name: s.name.clone(),
                description: s.description.clone(),
                on: modes[k],
                value: z[k],
                boundary: !guard_off && z[k].abs() <= 1e-9,
            }
        })
        .collect()
}

/// A release that starts in a region the rest does not see (inside a soft
/// limit, a slack muscle): the linearisation misses what only that region
/// involves. Said here as `msk check` says it of the start.
fn regions_missed(
    ctx: &Ctx,
    syms: &Symbols,
    start: &[f64],
    op_modes: &[bool],
    notes: &mut Vec<String>,
) {
    let model = ctx.model;
    let (start_modes, _) = ctx.modes_at(start);
    let at_rest = ctx.params_reached(op_modes);
    let at_start = ctx.params_reached(&start_modes);
    let missed: Vec<&str> = at_start
        .difference(&at_rest)
        .map(|&k| syms.names[k].as_str())
        .collect();
    let differ: Vec<String> = model
        .switches
        .iter()
        .enumerate()
        .filter(|(k, s)| {
            start_modes[*k] != op_modes[*k] && !depends_on_time(model, s.zero_crossing)
        })
        .map(|(k, s)| {
            format!(
                "`{}` ({}) is {} at the start",
                s.name,
                s.description,
                if start_modes[k] { "on" } else { "off" }
            )
        })
        .collect();
    if missed.is_empty() || differ.is_empty() {
        return;
    }
    let inside_limit =
        model.switches.iter().enumerate().any(|(k, s)| {
            start_modes[k] && !op_modes[k] && s.description.starts_with("inside the")
        });
    notes.push(format!(
        "{}{}, not at the rest: the release passes through a region the linearisation about the rest does not see, so {} (which only that region involves) {} judged from the rest alone here; the release itself may identify {}",
        if inside_limit { "the start lies inside a soft joint limit, which pushes from the release on: " } else { "" },
        differ.join(", "),
        missed.join(", "),
        if missed.len() == 1 { "is" } else { "are" },
        if missed.len() == 1 { "it" } else { "them" },
    ));
}

/// The derivative DAG: d(root)/d(known) for the forces, the other states'
/// rates and the outputs, with the knowns the states then the excited
/// inputs.
struct Derivs {
    dag: crate::ir::expr::Dag,
    /// Per root (forces, other, outputs), per known.
    rows: Vec<Vec<NodeId>>,
    nk: usize,
}

fn derivatives(model: &Model, excited: &[usize], out_nodes: &[NodeId]) -> Derivs {
    let ns = model.states.len();
    let mut dag = model.dag.clone();
    let mut knowns: Vec<Node> = (0..ns).map(|i| Node::State(i as u32)).collect();
    knowns.extend(excited.iter().map(|&j| Node::Input(j as u32)));
    let d = &model.dynamics;
    let roots: Vec<NodeId> = d
        .forces
        .iter()
        .chain(&d.other)
        .chain(out_nodes)
        .copied()
        .collect();
    let rows = roots
        .iter()
        .map(|r| knowns.iter().map(|k| dag.diff(*r, *k)).collect())
        .collect();
    Derivs {
        dag,
        rows,
        nk: knowns.len(),
    }
}

/// The linear model on one side: E dx' = A dx + B du, dy = C dx + D du.
fn linear_at(
    ctx: &Ctx,
    der: &Derivs,
    op: &[RatFunc],
    modes: &[bool],
    names: (&[usize], &[String]),
    notes: &mut Vec<String>,
) -> R<Linear> {
    let (n, ns, nv, model) = (ctx.n, ctx.ns, ctx.nv, ctx.model);
    let (excited, outputs) = names;
    let mut cx = ctx.exact(op.iter().cloned().map(Some).collect(), &ctx.u_exact, modes);
    cx.dag = &der.dag;
    let mut e = super::tf::identity(ns, nv);
    for i in 0..n {
        for j in 0..n {
            e[n + i][n + j] = cx.eval(model.dynamics.mass_matrix[i * n + j])?;
        }
    }
    let mut dvals: Vec<Vec<RatFunc>> = Vec::with_capacity(der.rows.len());
    for row in &der.rows {
        dvals.push(row.iter().map(|id| cx.eval(*id)).collect::<R<Vec<_>>>()?);
    }
    ctx.approximated
        .borrow_mut()
        .extend(cx.approximated.iter().cloned());
    notes.extend(cx.notes.iter().cloned());
    let ni = excited.len();
    let mut a = vec![vec![RatFunc::zero(nv); ns]; ns];
    let mut b = vec![vec![RatFunc::zero(nv); ni]; ns];
    for i in 0..n {
        a[i][n + i] = RatFunc::one(nv);
    }
    // Rows n.. of A and B: the forces' then the other states' derivatives.
    for (k, row) in dvals.iter().take(ns - n).enumerate() {
        for col in 0..der.nk {
            if col < ns {
                a[n + k][col] = row[col].clone();
            } else {
                b[n + k][col - ns] = row[col].clone();
            }
        }
    }
    let no = outputs.len();
    let mut c = vec![vec![RatFunc::zero(nv); ns]; no];
    let mut dd = vec![vec![RatFunc::zero(nv); ni]; no];
    for (o, row) in dvals.iter().skip(ns - n).enumerate() {
        for col in 0..der.nk {
            if col < ns {
                c[o][col] = row[col].clone();
            } else {
                dd[o][col - ns] = row[col].clone();
            }
        }
    }
    let is_identity = (0..n).all(|i| {
        (0..n).all(|j| {
            let v = &e[n + i][n + j];
            if i == j {
                v.as_constant()
                    .is_some_and(|q| q == Q::from_integer(1.into()))
            } else {
                v.is_zero()
            }
        })
    });
    Ok(Linear {
        state_names: model.states.iter().map(|s| s.name.clone()).collect(),
        input_names: excited
            .iter()
            .map(|&j| model.inputs[j].name.clone())
            .collect(),
        output_names: outputs.to_vec(),
        a,
        b,
        c,
        d: dd,
        x0: None,
        e: (!is_identity).then_some(e),
        delays: Vec::new(),
        side: None,
    })
}

/// The delays of the outputs, exactly (a delay that is not rational in the
/// estimated parameters is left out with a note).
fn output_delays(
    ctx: &Ctx,
    op: &[RatFunc],
    modes: &[bool],
    outputs: &[String],
    notes: &mut Vec<String>,
) -> Vec<Option<RatFunc>> {
    outputs
        .iter()
        .map(|o| {
            let d = ctx.model.quantity(o).and_then(|q| q.delay)?;
            match ctx.values(op, modes, &[d]).pop()? {
                Ok(v) if v.is_zero() => None,
                Ok(v) => Some(v),
                Err(e) => {
                    notes.push(format!("the delay of `{o}` is left out: {e}"));
                    None
                }
            }
        })
        .collect()
}

/// Linearises `model` (compiled for one experiment) about its operating
/// point: one linear model per side of a switching surface the experiment
/// visits. `sym_of_param[i]` is the symbol of parameter i when it is
/// estimated.
pub fn linearise(
    model: &Model,
    syms: &Symbols,
    sym_of_param: &[Option<usize>],
    opts: &LinOptions,
) -> R<(Operating, Vec<Linear>)> {
    if !model.frictions.is_empty() {
        return Err(
            "Coulomb friction is a set-valued law with no linearisation at rest; remove it for the analysis"
                .into(),
        );
    }
    let (outputs, mut notes) = measured_outputs(model, &opts.outputs)?;
    // Inputs: excited when their signal changes in time, else fixed.
    let excited: Vec<usize> = (0..model.inputs.len())
        .filter(|&j| model.experiment.is_none() || depends_on_time(model, model.inputs[j].signal))
        .collect();
    let ctx = Ctx::new(model, syms, sym_of_param)?;
    let (n, ns, nv) = (ctx.n, ctx.ns, ctx.nv);
    let start = {
        let zero_x = vec![0.0; ns];
        let mut ws = ctx.ev.workspace_with(&ctx.params);
        let (m, _) = ctx.modes_at(&zero_x);
        let x = ctx.ev.start_state(&mut ws, 0.0, &ctx.u0, &m);
        let (m2, _) = ctx.modes_at(&x);
        ctx.ev.start_state(&mut ws, 0.0, &ctx.u0, &m2)
    };
    let (start_modes, _) = ctx.modes_at(&start);
    let start_exact = ctx.start_states(None, &start_modes)?;
    let start_is_rest = (n..2 * n).all(|i| start_exact[i].is_zero())
        && ctx
            .residual(&start_exact, &start_modes)
            .iter()
            .all(|v| matches!(v, Ok(v) if v.is_zero()));
    let pt = if start_is_rest {
        start_as_rest(&ctx, &start_exact, &start, opts)?
    } else {
        rest_point(&ctx, &start, opts, &mut notes)?
    };
    let (sides, switches) = sides(&ctx, &pt, &start, &mut notes);
    if pt.kind == OpKind::Rest {
        regions_missed(&ctx, syms, &start, &sides[0].modes, &mut notes);
    }
    let out_nodes: Vec<NodeId> = outputs
        .iter()
        .map(|o| {
            model
                .quantity(o)
                .map(|q| q.expr)
                .ok_or(format!("no output `{o}`"))
        })
        .collect::<R<_>>()?;
    let readings = ctx.values(&pt.exact, &sides[0].modes, &out_nodes);
    let static_readings: Vec<(String, RatFunc)> = outputs
        .iter()
        .zip(readings)
        .filter_map(|(o, r)| match r {
            Ok(r) if r.as_constant().is_none() => Some((format!("reading of `{o}` at rest"), r)),
            _ => None,
        })
        .collect();
    let der = derivatives(model, &excited, &out_nodes);
    let mut lins = Vec::with_capacity(sides.len());
    for side in &sides {
        let mut lin = linear_at(
            &ctx,
            &der,
            &pt.exact,
            &side.modes,
            (&excited, &outputs),
            &mut notes,
        )?;
        lin.delays = output_delays(&ctx, &pt.exact, &side.modes, &outputs, &mut notes);
        lin.side = side.label.clone();
        lin.x0 = match (&side.entry, pt.kind == OpKind::Rest) {
            (Some(entry), _) => Some(
                entry
                    .iter()
                    .zip(&pt.exact)
                    .map(|(v, o)| {
                        RatFunc::constant(nv, rational_from_f64(*v).unwrap_or_else(Q::zero)).sub(o)
                    })
                    .collect(),
            ),
            (None, true) => {
                let dx: Vec<RatFunc> = start_exact
                    .iter()
                    .zip(&pt.exact)
                    .map(|(s, o)| s.sub(o))
                    .collect();
                (!dx.iter().all(|v| v.is_zero())).then_some(dx)
            }
            (None, false) => None,
        };
        lins.push(lin);
    }
    dedup(&mut notes);
    let op = Operating {
        kind: pt.kind,
        states: pt.exact,
        states_f64: pt.f64,
        start_f64: start,
        switches,
        static_eqs: pt.static_eqs,
        static_readings,
        notes,
        approximated: ctx.approximated.into_inner(),
        rest_given: !opts.rest.is_empty(),
    };
    Ok((op, lins))
}

fn dedup(v: &mut Vec<String>) {
    let mut seen = BTreeSet::new();
    v.retain(|s| seen.insert(s.clone()));
}
