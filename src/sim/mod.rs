//! Integration with event location (the library API that `msk simulate`,
//! the FMU runtime, the fitter and the diagnoser share).
//!
//! Between events the modes of all switches are held, so the right-hand
//! side is smooth and the solver (ode_solvers' Dopri5 or RK4) sees no
//! discontinuity. After each accepted step every switch function is
//! checked; when one has the wrong sign for its mode, its zero crossing is
//! located on the step's continuous extension (Illinois method), the
//! integration restarts there in the new mode. Results therefore do not
//! depend on the output grid. Stiff models (compliant tendons at
//! physiological stiffness) are integrated by BDF with the exact Jacobian,
//! with the same event handling (`implicit`).

pub mod csv;
pub mod dense;
pub mod grid_run;
pub mod implicit;
pub use grid_run::{GridRun, run_on_grid, run_on_grid_with};

use crate::diag::{Error, Result};
use crate::eval::{Evaluator, FrictionMode, Modes, Workspace};
use dense::{Dense, Segment};
use nalgebra::DVector;
use ode_solvers::continuous_output_model::ContinuousOutputModel;
use ode_solvers::dop_shared::{IntegrationError, OutputType};
use ode_solvers::{Dopri5, Rk4, System};
use std::cell::{Cell, RefCell};
use std::ops::Deref;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Adaptive Dormand-Prince 5(4).
    Dopri5 { rtol: f64, atol: f64 },
    /// Classical Runge-Kutta with a fixed step.
    Rk4 { step: f64 },
    /// Variable-order BDF (diffsol) with the exact Jacobian: stiff models.
    Bdf { rtol: f64, atol: f64 },
    /// Dopri5, or BDF in the modes where the model is stiff (decided per
    /// mode from the Jacobian's spectral radius, `implicit::STIFF_RATE`).
    Auto { rtol: f64, atol: f64 },
}

impl Method {
    /// The tolerances of an adaptive method.
    pub fn tolerances(self) -> Option<(f64, f64)> {
        match self {
            Method::Dopri5 { rtol, atol }
            | Method::Bdf { rtol, atol }
            | Method::Auto { rtol, atol } => Some((rtol, atol)),
            Method::Rk4 { .. } => None,
        }
    }
}

impl Default for Method {
    fn default() -> Method {
        Method::Dopri5 {
            rtol: 1e-8,
            atol: 1e-10,
        }
    }
}

/// Where input values come from.
#[derive(Clone, Debug)]
pub enum Inputs {
    /// The experiment's signals (expressions of time in the IR).
    Model,
    /// Constant values, held (an FMU master's inputs over a step).
    Held(Vec<f64>),
    /// The experiment's signals, except the inputs given a value here,
    /// which are held (an FMU whose master sets only some inputs).
    Partly(Vec<Option<f64>>),
    /// A table (data file): rows of values at increasing times, linearly
    /// interpolated, or held from each row to the next when `hold`.
    Table {
        times: Vec<f64>,
        rows: Vec<Vec<f64>>,
        hold: bool,
    },
}

/// An event that happened: time and what switched.
#[derive(Clone, Debug, PartialEq)]
pub struct EventRecord {
    pub t: f64,
    pub what: String,
}

#[derive(Clone, Copy, Debug, Default)]
pub struct Stats {
    pub rhs_evals: u64,
    pub steps: u64,
    pub events: u64,
}

/// What can trigger an event.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Cand {
    Switch(usize),
    Friction(usize),
}

struct Sys<'a> {
    ev: &'a Evaluator,
    ws: &'a RefCell<Workspace>,
    modes: &'a RefCell<Modes>,
    held: &'a RefCell<Vec<bool>>,
    inputs: &'a Inputs,
    static_u: &'a Option<Vec<f64>>,
    u: RefCell<Vec<f64>>,
    zbuf: RefCell<Vec<f64>>,
    rec: &'a Record,
    /// Start of the segment being integrated: a held table input keeps the
    /// row of this time up to the segment's end (which is a breakpoint), so
    /// the solver's last stage at that end does not see the next row.
    seg_start: f64,
}

/// What the system records while the solver owns it.
struct Record {
    evals: Cell<u64>,
    t_prev: Cell<f64>,
    t_last: Cell<f64>,
    stopped: Cell<bool>,
    bad: Cell<bool>,
    /// Steps accepted in this solver run, and the bounds they are held to.
    accepted: Cell<u64>,
    tiny_run: Cell<u32>,
    budget: Budget,
    /// The run stopped to bound the size of its dense record, not for an event.
    chunked: Cell<bool>,
    abort: Cell<Option<Abort>>,
}

impl Record {
    fn new(t: f64, budget: Budget) -> Record {
        Record {
            evals: Cell::new(0),
            t_prev: Cell::new(t),
            t_last: Cell::new(t),
            stopped: Cell::new(false),
            bad: Cell::new(false),
            accepted: Cell::new(0),
            tiny_run: Cell::new(budget.tiny_run),
            budget,
            chunked: Cell::new(false),
            abort: Cell::new(None),
        }
    }

    /// Counts an accepted step ending at t; true when the run must stop
    /// (budget exceeded, or its dense record is full).
    fn count_step(&self, t: f64) -> bool {
        let h = t - self.t_prev.get();
        let n = self.accepted.get() + 1;
        self.accepted.set(n);
        let b = &self.budget;
        if h < b.h_min {
            self.tiny_run.set(self.tiny_run.get() + 1);
        }
        let total = b.steps_before + n;
        let tiny = u64::from(self.tiny_run.get());
        let abort = if tiny > u64::from(TINY_STEPS) && 2 * tiny > total {
            Some(Abort::TinySteps { t, h })
        } else if total > b.max_steps {
            Some(Abort::Steps { t })
        } else if total >= PROJECT_AFTER && total.is_multiple_of(1000) && t > b.t_begin {
            let projected = total as f64 * (b.t_target - b.t_begin) / (t - b.t_begin);
            (projected > PROJECT_FACTOR * b.max_steps as f64)
                .then_some(Abort::Projected { t, projected })
        } else {
            None
        };
        if abort.is_some() {
            self.abort.set(abort);
            return true;
        }
        if n >= CHUNK_STEPS {
            self.chunked.set(true);
            return true;
        }
        false
    }
}

/// Steps in one dense record: a long run is cut into pieces of this many
/// steps, so that a caller sampling as it goes can drop the old ones.
const CHUNK_STEPS: u64 = 20_000;
/// Steps below the minimum step that end a run (when they are most of it).
const TINY_STEPS: u32 = 1000;
/// After this many steps, a run whose rate projects to more than
/// `PROJECT_FACTOR` times the budget ends at once instead of at the budget
/// (a stiff model's step stays at its stability limit, so its rate holds:
/// it fails after a twentieth of the budget's work, not all of it).
const PROJECT_AFTER: u64 = 100_000;
const PROJECT_FACTOR: f64 = 2.0;

/// Limits of one call that integrates toward a target time.
#[derive(Clone, Copy, Debug)]
struct Budget {
    t_begin: f64,
    t_target: f64,
    h_min: f64,
    steps_before: u64,
    max_steps: u64,
    /// Tiny steps of the previous runs of this call (events restart the
    /// solver, but not the count).
    tiny_run: u32,
}

/// Why a run was ended by its budget.
#[derive(Clone, Copy, Debug)]
enum Abort {
    TinySteps { t: f64, h: f64 },
    Steps { t: f64 },
    Projected { t: f64, projected: f64 },
}

/// What usually makes an explicit integrator crawl.
const LIKELY_CAUSE: &str = "the model is very stiff, or a value is out of scale (a stiffness, damping, gravity or mass many orders of magnitude from physical values; `msk check` warns about these)";

fn abort_error(a: Abort, b: &Budget) -> Error {
    match a {
        Abort::TinySteps { t, h } => Error::msg(format!(
            "simulation: the step size fell to {h:.1e} s (below {:.1e} s) for most of the last {TINY_STEPS} or more steps, at t = {t:.6} s; {LIKELY_CAUSE}",
            b.h_min
        )),
        Abort::Steps { t } => Error::msg(format!(
            "simulation: more than {} steps before t = {t:.6} s (of {:.6} s); {LIKELY_CAUSE}",
            b.max_steps, b.t_target
        )),
        Abort::Projected { t, projected } => {
            let steps = b.steps_before.max(PROJECT_AFTER);
            Error::msg(format!(
                "simulation: reaching t = {t:.6} s took {steps} steps (a mean step of {:.1e} s), so the run to {:.6} s would need about {projected:.1e}, over the budget of {}; {LIKELY_CAUSE}",
                (t - b.t_begin) / steps as f64,
                b.t_target,
                b.max_steps
            ))
        }
    }
}

impl Sys<'_> {
    fn inputs_at(&self, t: f64, u: &mut Vec<f64>) {
        let t_in = match self.inputs {
            Inputs::Table { hold: true, .. } => self.seg_start,
            _ => t,
        };
        fill_inputs(
            self.ev,
            &mut self.ws.borrow_mut(),
            self.inputs,
            self.static_u,
            &self.modes.borrow().switches,
            t_in,
            u,
        );
    }

    /// True when some monitored condition has the wrong sign for its mode
    /// at (t, y); guarded switches whose guard is off just follow.
    fn check(&self, t: f64, y: &[f64]) -> bool {
        let mut u = self.u.borrow_mut();
        self.inputs_at(t, &mut u);
        let mut ws = self.ws.borrow_mut();
        let mut modes = self.modes.borrow_mut();
        let mut z = self.zbuf.borrow_mut();
        self.ev
            .zero_crossings(&mut ws, t, y, &u, &modes.switches, &mut z);
        let mut hit = false;
        let mut held = self.held.borrow_mut();
        for (s, sw) in self.ev.model.switches.iter().enumerate() {
            let want = z[s] > 0.0;
            if want == modes.switches[s] || sw.init_only {
                held[s] = false;
                continue;
            }
            if held[s] {
                if field_jump(self.ev, &mut ws, (t, y, &u), &modes, s) <= HOLD_JUMP {
                    continue;
                }
                held[s] = false;
            }
            match sw.guard {
                Some((g, on)) if modes.switches[g] != on => modes.switches[s] = want,
                _ => hit = true,
            }
        }
        if !modes.friction.is_empty() {
            let fs = self.ev.friction_state(&mut ws, t, y, &u, &modes);
            for (k, m) in modes.friction.iter().enumerate() {
                if friction_function(*m, &fs, k) < 0.0 {
                    hit = true;
                }
            }
        }
        hit
    }
}

/// Largest change of the motion (relative to its size) that flipping
/// switch `s` makes at (t, y, u): zero where the vector field is continuous
/// across the switch, as it is for every switch but friction's.
fn field_jump(
    ev: &Evaluator,
    ws: &mut Workspace,
    (t, y, u): (f64, &[f64], &[f64]),
    modes: &Modes,
    s: usize,
) -> f64 {
    let mut f0 = vec![0.0; y.len()];
    let mut f1 = vec![0.0; y.len()];
    ev.derivative(ws, t, y, u, modes, &mut f0);
    let mut flipped = modes.clone();
    flipped.switches[s] = !flipped.switches[s];
    ev.derivative(ws, t, y, u, &flipped, &mut f1);
    let size = f0.iter().fold(1.0, |a: f64, v| a.max(v.abs()));
    let jump = f0
        .iter()
        .zip(&f1)
        .fold(0.0, |a: f64, (p, q)| a.max((p - q).abs()));
    jump / size
}

/// A switch whose two sides give motions this close (relative) may be held
/// where the state rests on its surface.
const HOLD_JUMP: f64 = 1e-9;

fn friction_function(m: FrictionMode, fs: &crate::eval::FrictionState, k: usize) -> f64 {
    match m {
        FrictionMode::Positive => fs.velocity[k],
        FrictionMode::Negative => -fs.velocity[k],
        FrictionMode::Stuck => fs.limit[k] - fs.held[k].abs(),
    }
}

fn fill_inputs(
    ev: &Evaluator,
    ws: &mut Workspace,
    inputs: &Inputs,
    static_u: &Option<Vec<f64>>,
    modes: &[bool],
    t: f64,
    u: &mut Vec<f64>,
) {
    let n = ev.model.inputs.len();
    u.resize(n, 0.0);
    match inputs {
        Inputs::Model => match static_u {
            Some(s) => u.copy_from_slice(s),
            None => ev.input_signals(ws, t, modes, u),
        },
        Inputs::Held(v) => {
            for (i, ui) in u.iter_mut().enumerate() {
                *ui = v.get(i).copied().unwrap_or(0.0);
            }
        }
        Inputs::Partly(v) => {
            ev.input_signals(ws, t, modes, u);
            for (ui, vi) in u.iter_mut().zip(v) {
                if let Some(x) = vi {
                    *ui = *x;
                }
            }
        }
        Inputs::Table { times, rows, hold } => table_at(times, rows, *hold, t, u),
    }
}

fn table_at(times: &[f64], rows: &[Vec<f64>], hold: bool, t: f64, u: &mut [f64]) {
    if times.is_empty() {
        u.iter_mut().for_each(|x| *x = 0.0);
        return;
    }
    let k = times.partition_point(|&x| x <= t);
    let (i0, i1) = match k {
        0 => (0, 0),
        k if k >= times.len() => (times.len() - 1, times.len() - 1),
        k => (k - 1, k),
    };
    for (j, uj) in u.iter_mut().enumerate() {
        let a = rows[i0].get(j).copied().unwrap_or(0.0);
        let b = rows[i1].get(j).copied().unwrap_or(0.0);
        *uj = if hold || i0 == i1 {
            a
        } else {
            let s = (t - times[i0]) / (times[i1] - times[i0]);
            a + s * (b - a)
        };
    }
}

impl System<f64, DVector<f64>> for Sys<'_> {
    fn system(&self, t: f64, y: &DVector<f64>, dy: &mut DVector<f64>) {
        self.rec.evals.set(self.rec.evals.get() + 1);
        let mut u = self.u.borrow_mut();
        self.inputs_at(t, &mut u);
        let modes = self.modes.borrow();
        let ok = self.ev.derivative(
            &mut self.ws.borrow_mut(),
            t,
            y.as_slice(),
            &u,
            &modes,
            dy.as_mut_slice(),
        );
        if !ok {
            self.rec.bad.set(true);
        }
    }

    fn solout(&mut self, t: f64, y: &DVector<f64>, _dy: &DVector<f64>) -> bool {
        self.rec.t_prev.set(self.rec.t_last.get());
        let full = self.rec.count_step(t);
        self.rec.t_last.set(t);
        if self.rec.abort.get().is_some() {
            return true;
        }
        if self.check(t, y.as_slice()) {
            self.rec.stopped.set(true);
            return true;
        }
        full
    }
}

/// The evaluator a stepper runs: borrowed for one simulation, or shared
/// (an FMU instance keeps its stepper next to the model it shares).
#[derive(Clone)]
pub enum EvalRef<'e> {
    Borrowed(&'e Evaluator),
    Shared(Arc<Evaluator>),
}

impl Deref for EvalRef<'_> {
    type Target = Evaluator;
    fn deref(&self) -> &Evaluator {
        match self {
            EvalRef::Borrowed(e) => e,
            EvalRef::Shared(e) => e,
        }
    }
}

impl<'e> From<&'e Evaluator> for EvalRef<'e> {
    fn from(e: &'e Evaluator) -> EvalRef<'e> {
        EvalRef::Borrowed(e)
    }
}

impl From<Arc<Evaluator>> for EvalRef<'static> {
    fn from(e: Arc<Evaluator>) -> EvalRef<'static> {
        EvalRef::Shared(e)
    }
}

/// A resumable integration: the state of a simulation between calls, as an
/// FMU needs it, and the record of what happened, as `msk simulate` needs.
pub struct Stepper<'e> {
    ev: EvalRef<'e>,
    ws: RefCell<Workspace>,
    t: f64,
    x: Vec<f64>,
    modes: RefCell<Modes>,
    /// Switches held in their mode while the state rests on their surface
    /// and both sides give the same motion (see `hold_if_continuous`).
    held: RefCell<Vec<bool>>,
    inputs: Inputs,
    static_u: Option<Vec<f64>>,
    method: Method,
    h: f64,
    keep: bool,
    pub segments: Vec<Segment>,
    pub events: Vec<EventRecord>,
    pub stats: Stats,
    pub max_events: usize,
    /// Steps one call of `advance_to` (or `run_sampled`) may take.
    pub max_steps: u64,
    /// The current call's start time, steps before it and target.
    run: (f64, u64, f64),
    events_here: usize,
    last_event_t: f64,
    tiny_run: u32,
    stiffness: implicit::StiffnessCache,
}

/// How one solver run ended.
enum End {
    /// At the requested end.
    Reached,
    /// With a switch inconsistent after the step (t_prev, t_stop].
    Event(f64, f64),
    /// At t, to keep its dense record small.
    Chunk(f64),
}

/// Dopri5's stiffness test (Hairer's: h times the local Lipschitz estimate
/// above 3.25 fifteen times in a row) is run only every `n_stiff` accepted
/// steps; this value means never. The test flags any stretch where the step
/// is limited by stability rather than accuracy, which is the normal state
/// of a damped model at rest (the muscles' fast modes set the step while
/// nothing moves): the error control keeps such steps accurate, so they are
/// only slower, and the step budget (`MaxNumStepReached`) still ends a
/// simulation that is truly too stiff for an explicit method.
const NO_STIFFNESS_TEST: u32 = u32::MAX;

fn integration_error(e: IntegrationError) -> Error {
    match e {
        IntegrationError::MaxNumStepReached { x, n_step } => Error::msg(format!(
            "simulation: more than {n_step} steps before t = {x:.6} s; loosen the tolerance, or {LIKELY_CAUSE}"
        )),
        IntegrationError::StepSizeUnderflow { x } => Error::msg(format!(
            "simulation: step size underflow at t = {x:.6} s (the equations may be singular there)"
        )),
        IntegrationError::StiffnessDetected { x } => Error::msg(format!(
            "simulation: the problem became stiff at t = {x:.6} s; an explicit method needs tiny steps there"
        )),
    }
}

impl<'e> Stepper<'e> {
    /// Starts a simulation at t0 from the model's start state (or `x0`),
    /// with the given parameter values (or the model's).
    pub fn new(
        ev: impl Into<EvalRef<'e>>,
        params: Option<&[f64]>,
        t0: f64,
        x0: Option<Vec<f64>>,
        inputs: Inputs,
        method: Method,
    ) -> Result<Stepper<'e>> {
        let ev: EvalRef<'e> = ev.into();
        let ws = match params {
            Some(p) => ev.workspace_with(p),
            None => ev.workspace(),
        };
        let nsw = ev.n_switches();
        let modes = Modes {
            switches: vec![false; nsw],
            friction: vec![FrictionMode::Stuck; ev.model.frictions.len()],
        };
        let static_u = match inputs {
            Inputs::Model if signals_are_static(&ev) => {
                let mut ws2 = ws.clone();
                let mut u = vec![0.0; ev.model.inputs.len()];
                ev.input_signals(&mut ws2, t0, &modes.switches, &mut u);
                Some(u)
            }
            _ => None,
        };
        let mut st = Stepper {
            ev,
            ws: RefCell::new(ws),
            t: t0,
            x: Vec::new(),
            modes: RefCell::new(modes),
            held: RefCell::new(vec![false; nsw]),
            inputs,
            static_u,
            method,
            h: 0.0,
            keep: true,
            segments: Vec::new(),
            events: Vec::new(),
            stats: Stats::default(),
            max_events: 100_000,
            max_steps: 2_000_000,
            run: (t0, 0, t0),
            events_here: 0,
            last_event_t: f64::NEG_INFINITY,
            tiny_run: 0,
            stiffness: implicit::StiffnessCache::default(),
        };
        if let Some((rtol, atol)) = method.tolerances()
            && !(rtol > 0.0 && atol > 0.0 && rtol.is_finite() && atol.is_finite())
        {
            return Err(Error::msg(format!(
                "tolerances must be positive and finite (rtol {rtol}, atol {atol})"
            )));
        }
        if let Method::Rk4 { step } = method
            && !(step > 0.0 && step.is_finite())
        {
            return Err(Error::msg(format!(
                "the RK4 step must be positive, found {step}"
            )));
        }
        st.init_modes_from_signs();
        let x = match x0 {
            Some(x) => x,
            None => {
                let mut u = Vec::new();
                st.fill_u(t0, &mut u);
                let m = st.modes.borrow().switches.clone();
                st.ev.start_state(&mut st.ws.borrow_mut(), t0, &u, &m)
            }
        };
        if x.len() != st.ev.n_states() || x.iter().any(|v| !v.is_finite()) {
            return Err(Error::msg(
                "the start state is not finite (check the start values and parameters)",
            ));
        }
        st.x = x;
        st.init_modes();
        Ok(st)
    }

    /// Keep (true) or drop the dense record of the solution.
    pub fn keep_solution(&mut self, keep: bool) {
        self.keep = keep;
    }

    pub fn time(&self) -> f64 {
        self.t
    }
    pub fn state(&self) -> &[f64] {
        &self.x
    }
    pub fn modes(&self) -> Modes {
        self.modes.borrow().clone()
    }
    pub fn evaluator(&self) -> &Evaluator {
        &self.ev
    }
    pub fn params(&self) -> Vec<f64> {
        self.ev.params(&self.ws.borrow()).to_vec()
    }

    /// Restores a saved simulation state (FMU rollback).
    pub fn restore(&mut self, t: f64, x: Vec<f64>, modes: Modes, h: f64) {
        self.t = t;
        self.x = x;
        *self.modes.borrow_mut() = modes;
        self.held.borrow_mut().fill(false);
        self.h = h;
    }

    pub fn step_hint(&self) -> f64 {
        self.h
    }

    /// Replaces the inputs (an FMU master sets them between steps).
    pub fn set_inputs(&mut self, inputs: Inputs) {
        self.inputs = inputs;
        self.static_u = None;
    }

    /// New parameter values between steps; modes are re-derived.
    pub fn set_params(&mut self, params: &[f64]) {
        self.ev.set_params(&mut self.ws.borrow_mut(), params);
        // A stiffness may have changed: `Auto` decides again.
        self.stiffness = implicit::StiffnessCache::default();
        // Signals that do not vary in time may still read parameters.
        if let Some(u) = &mut self.static_u {
            let m = self.modes.borrow().switches.clone();
            self.ev
                .input_signals(&mut self.ws.borrow_mut(), self.t, &m, u);
        }
        self.init_modes();
    }

    /// Replaces the state (e.g. a master setting a start state).
    pub fn set_state(&mut self, x: Vec<f64>) {
        self.x = x;
        self.init_modes();
    }

    fn fill_u(&self, t: f64, u: &mut Vec<f64>) {
        let m = self.modes.borrow().switches.clone();
        fill_inputs(
            &self.ev,
            &mut self.ws.borrow_mut(),
            &self.inputs,
            &self.static_u,
            &m,
            t,
            u,
        );
    }

    /// Modes from the signs at the start, before the state is known, so that
    /// start expressions using inputs see the right branches of `step()`.
    fn init_modes_from_signs(&mut self) {
        let zeros = vec![0.0; self.ev.n_states()];
        self.x = zeros;
        self.init_switches();
    }

    fn init_switches(&mut self) {
        let nsw = self.ev.n_switches();
        let mut z = vec![0.0; nsw];
        let mut u = Vec::new();
        for _ in 0..3 {
            self.fill_u(self.t, &mut u);
            let m = self.modes.borrow().switches.clone();
            self.ev
                .zero_crossings(&mut self.ws.borrow_mut(), self.t, &self.x, &u, &m, &mut z);
            let mut modes = self.modes.borrow_mut();
            for (m, zs) in modes.switches.iter_mut().zip(&z) {
                *m = *zs > 0.0;
            }
        }
        // Switches exactly at zero: the side the motion goes to.
        let zero: Vec<usize> = (0..nsw).filter(|&s| z[s] == 0.0).collect();
        if !zero.is_empty() && self.x.len() == self.ev.n_states() {
            let mut dx = vec![0.0; self.x.len()];
            let modes = self.modes.borrow().clone();
            self.ev.derivative(
                &mut self.ws.borrow_mut(),
                self.t,
                &self.x,
                &u,
                &modes,
                &mut dx,
            );
            let eps = 1e-7;
            let xp: Vec<f64> = self.x.iter().zip(&dx).map(|(a, b)| a + eps * b).collect();
            let mut zp = vec![0.0; nsw];
            self.ev.zero_crossings(
                &mut self.ws.borrow_mut(),
                self.t + eps,
                &xp,
                &u,
                &modes.switches,
                &mut zp,
            );
            let mut m = self.modes.borrow_mut();
            for s in zero {
                m.switches[s] = zp[s] > 0.0;
            }
        }
    }

    fn init_modes(&mut self) {
        self.held.borrow_mut().fill(false);
        self.init_switches();
        // Friction: slipping if moving, else stuck unless the load breaks it free.
        let nf = self.ev.model.frictions.len();
        if nf == 0 {
            return;
        }
        let mut u = Vec::new();
        self.fill_u(self.t, &mut u);
        let mut modes = self.modes.borrow().clone();
        for k in 0..nf {
            modes.friction[k] = FrictionMode::Stuck;
        }
        let fs = self
            .ev
            .friction_state(&mut self.ws.borrow_mut(), self.t, &self.x, &u, &modes);
        for k in 0..nf {
            let v = fs.velocity[k];
            modes.friction[k] = if v > 0.0 {
                FrictionMode::Positive
            } else if v < 0.0 {
                FrictionMode::Negative
            } else if fs.held[k].abs() <= fs.limit[k] {
                FrictionMode::Stuck
            } else if fs.held[k] > 0.0 {
                FrictionMode::Negative
            } else {
                FrictionMode::Positive
            };
        }
        *self.modes.borrow_mut() = modes;
    }

    fn breakpoint_after(&self, t: f64) -> Option<f64> {
        match &self.inputs {
            Inputs::Table {
                times, hold: true, ..
            } => times
                .iter()
                .copied()
                .find(|&x| x > t + 1e-12 * t.abs().max(1.0)),
            _ => None,
        }
    }

    /// Integrates up to `t_target`, handling every event on the way.
    pub fn advance_to(&mut self, t_target: f64) -> Result<()> {
        self.begin_run(t_target)?;
        while !self.advance_once(t_target)? {}
        Ok(())
    }

    /// Simulates up to the last of `times` (increasing) and samples the
    /// named quantities at each, dropping the solution as soon as no later
    /// sample (or sensor delay) needs it: memory follows the output grid,
    /// not the number of steps.
    pub fn run_sampled(&mut self, times: &[f64], names: &[String]) -> Result<Vec<Vec<f64>>> {
        self.run_sampled_observing(times, names, &mut |_| {})
    }

    /// `run_sampled`, showing each piece of the solution to `observe`
    /// before it is dropped (or at the end).
    pub fn run_sampled_observing(
        &mut self,
        times: &[f64],
        names: &[String],
        observe: &mut dyn FnMut(&Segment),
    ) -> Result<Vec<Vec<f64>>> {
        let Some(&t_end) = times.last() else {
            return Ok(Vec::new());
        };
        let delay = self.max_delay();
        self.begin_run(t_end)?;
        let mut rows = Vec::with_capacity(times.len());
        let mut next = 0;
        loop {
            let done = self.advance_once(t_end)?;
            let upto = if done {
                times.len()
            } else {
                times.partition_point(|&t| t <= self.t)
            };
            if upto > next {
                rows.extend(self.solution().sample(&times[next..upto], names)?);
                next = upto;
            }
            if done {
                self.segments.iter().for_each(&mut *observe);
                return Ok(rows);
            }
            let keep_from = times.get(next).copied().unwrap_or(self.t) - delay;
            let old = self.segments.partition_point(|s| s.t_end < keep_from);
            let old = old.min(self.segments.len().saturating_sub(1));
            self.segments.drain(..old).for_each(|s| observe(&s));
        }
    }

    /// The longest sensor delay (seconds), evaluated with the parameters.
    fn max_delay(&self) -> f64 {
        let roots: Vec<_> = self
            .ev
            .model
            .quantities
            .iter()
            .filter_map(|q| q.delay)
            .collect();
        if roots.is_empty() {
            return 0.0;
        }
        let p = self.params();
        let leaves = crate::ir::expr::Leaves {
            params: &p,
            states: &self.x,
            inputs: &[],
            time: self.t,
            modes: &[],
        };
        self.ev
            .model
            .dag
            .eval_many(&roots, &leaves)
            .into_iter()
            .fold(0.0, f64::max)
    }

    fn begin_run(&mut self, t_target: f64) -> Result<()> {
        if !t_target.is_finite() {
            return Err(Error::msg("the end time is not finite"));
        }
        if let Method::Rk4 { step } = self.method {
            let needed = (t_target - self.t) / step;
            if needed > self.max_steps as f64 {
                return Err(Error::msg(format!(
                    "simulation: RK4 with a step of {step:.3e} s needs {needed:.3e} steps to reach t = {t_target:.6} s, more than the budget of {}; use a larger --step, or the adaptive dopri5",
                    self.max_steps
                )));
            }
        }
        self.run = (self.t, self.stats.steps, t_target);
        self.tiny_run = 0;
        self.events_here = 0;
        self.last_event_t = f64::NEG_INFINITY;
        Ok(())
    }

    fn budget(&self) -> Budget {
        let (t_begin, steps0, t_target) = self.run;
        Budget {
            t_begin,
            t_target,
            h_min: 1e-12 * (t_target - t_begin).abs().max(t_target.abs()).max(1e-3),
            steps_before: self.stats.steps - steps0,
            max_steps: self.max_steps,
            tiny_run: self.tiny_run,
        }
    }

    /// One solver run toward `t_target` and what ends it; true when there.
    fn advance_once(&mut self, t_target: f64) -> Result<bool> {
        let tiny = 1e-13 * t_target.abs().max(1.0);
        if self.t >= t_target - tiny {
            return Ok(true);
        }
        let seg_end = match self.breakpoint_after(self.t) {
            Some(b) if b < t_target => b,
            _ => t_target,
        };
        let (dense, end) = self.integrate(seg_end)?;
        let (t_prev, t_stop) = match end {
            End::Reached => {
                let mut y = Vec::new();
                dense.at(seg_end, &mut y);
                self.finish_segment(dense, seg_end, y)?;
                return Ok(self.t >= t_target - tiny);
            }
            End::Chunk(t) => {
                let mut y = Vec::new();
                dense.at(t, &mut y);
                self.finish_segment(dense, t, y)?;
                return Ok(self.t >= t_target - tiny);
            }
            End::Event(a, b) => (a, b),
        };
        // Locate the earliest event within (t_prev, t_stop].
        let (t_e, cand) = self.locate(&dense, t_prev, t_stop);
        let mut y = Vec::new();
        dense.at(t_e, &mut y);
        self.finish_segment(dense, t_e, y)?;
        if let Some(c) = cand {
            self.transition(c);
        }
        self.stats.events += 1;
        if self.events.len() > self.max_events {
            return Err(Error::msg(format!(
                "simulation: more than {} events before t = {:.6} s",
                self.max_events, self.t
            )));
        }
        if (t_e - self.last_event_t).abs() <= 1e-10 * t_e.abs().max(1.0) {
            self.events_here += 1;
            if self.events_here > 200 && self.hold_if_continuous(cand) {
                self.events_here = 0;
            } else if self.events_here > 200 {
                return Err(Error::msg(format!(
                    "simulation: the switches chatter at t = {t_e:.9} s (more than 200 events at one instant); a mode change and its return keep triggering each other"
                )));
            }
        } else {
            self.events_here = 0;
        }
        self.last_event_t = t_e;
        Ok(self.t >= t_target - tiny)
    }

    /// A switch that flips back and forth at one instant while the state
    /// rests on its surface (a velocity at zero, a length at its rest value)
    /// is held in its mode when both sides give the same motion there: the
    /// choice then changes nothing, and locating each flip of numerical
    /// noise would never end. It is monitored again as soon as its sign
    /// agrees with its mode, or the two sides differ (check). True when held.
    fn hold_if_continuous(&mut self, cand: Option<Cand>) -> bool {
        let Some(Cand::Switch(s)) = cand else {
            return false;
        };
        let mut u = Vec::new();
        self.fill_u(self.t, &mut u);
        let modes = self.modes.borrow().clone();
        let jump = field_jump(
            &self.ev,
            &mut self.ws.borrow_mut(),
            (self.t, &self.x, &u),
            &modes,
            s,
        );
        if jump > HOLD_JUMP {
            return false;
        }
        self.held.borrow_mut()[s] = true;
        true
    }

    fn finish_segment(&mut self, dense: Dense, t_end: f64, y: Vec<f64>) -> Result<()> {
        if y.iter().any(|v| !v.is_finite()) {
            return Err(Error::msg(format!(
                "simulation: the state became non-finite near t = {t_end:.6} s (singular mass matrix or unstable parameters)"
            )));
        }
        if self.keep {
            self.segments.push(Segment {
                t_start: self.t,
                t_end,
                dense,
                modes: self.modes.borrow().clone(),
            });
        }
        self.t = t_end;
        self.x = y;
        Ok(())
    }

    /// One integration run from the current state toward `t_end`; stops at
    /// the first step after which a switch is inconsistent, or when its
    /// dense record is full.
    fn integrate(&mut self, t_end: f64) -> Result<(Dense, End)> {
        match self.method {
            Method::Dopri5 { rtol, atol } => self.integrate_dopri(t_end, rtol, atol),
            Method::Rk4 { step } => self.integrate_rk4(t_end, step),
            Method::Bdf { rtol, atol } => self.integrate_bdf(t_end, rtol, atol),
            Method::Auto { rtol, atol } => {
                if self.stiff_here() {
                    self.integrate_bdf(t_end, rtol, atol)
                } else {
                    self.integrate_dopri(t_end, rtol, atol)
                }
            }
        }
    }

    fn integrate_dopri(&mut self, t_end: f64, rtol: f64, atol: f64) -> Result<(Dense, End)> {
        let span = t_end - self.t;
        let budget = self.budget();
        let rec = Record::new(self.t, budget);
        let sys = self.sys(&rec);
        let h0 = if self.h > 0.0 { self.h.min(span) } else { 0.0 };
        let mut com = ContinuousOutputModel::default();
        // The solver's own step limit (rejected steps included) is beyond
        // the budget of accepted steps, which `Record` applies.
        let max_steps = u32::try_from(4 * budget.max_steps + 1000).unwrap_or(u32::MAX);
        let mut solver = Dopri5::from_param(
            sys,
            self.t,
            t_end,
            span,
            DVector::from_vec(self.x.clone()),
            rtol,
            atol,
            0.9,
            0.04,
            0.2,
            10.0,
            span,
            h0,
            max_steps,
            NO_STIFFNESS_TEST,
            OutputType::Continuous,
        );
        let r = solver.integrate_with_continuous_output_model(&mut com);
        drop(solver);
        self.stats.rhs_evals += rec.evals.get();
        let st = r.map_err(integration_error)?;
        self.stats.steps += u64::from(st.accepted_steps);
        self.tiny_run = rec.tiny_run.get();
        if let Some(a) = rec.abort.get() {
            return Err(abort_error(a, &budget));
        }
        let (t_prev, t_stop, stopped) = (rec.t_prev.get(), rec.t_last.get(), rec.stopped.get());
        if rec.bad.get() {
            return Err(Error::msg(format!(
                "simulation: the mass matrix became singular near t = {t_stop:.6} s"
            )));
        }
        let last = t_stop - t_prev;
        if last > 0.0 && (!stopped || last < span) {
            self.h = last;
        }
        let end = if stopped {
            End::Event(t_prev, t_stop)
        } else if rec.chunked.get() && t_stop < t_end {
            End::Chunk(t_stop)
        } else {
            End::Reached
        };
        Ok((Dense::Dopri(com), end))
    }

    fn integrate_rk4(&mut self, t_end: f64, step: f64) -> Result<(Dense, End)> {
        let mut t = self.t;
        let mut y = self.x.clone();
        let n = y.len();
        let mut ts = vec![t];
        let mut ys = vec![y.clone()];
        let mut fs = vec![self.slope(t, &y)];
        let mut end = End::Reached;
        let budget = self.budget();
        let mut taken = 0u64;
        while t < t_end - 1e-13 * t_end.abs().max(1.0) {
            if taken >= CHUNK_STEPS {
                end = End::Chunk(t);
                break;
            }
            // Exactly one RK4 step: ode_solvers takes ceil((x_end - x) / h)
            // steps, so h must be the representable difference.
            let t_next = if t_end - t <= step { t_end } else { t + step };
            let h = t_next - t;
            let rec = Record::new(t, budget);
            let mut solver = Rk4::new(self.sys(&rec), t, DVector::from_vec(y.clone()), t_next, h);
            let r = solver.integrate();
            let yn = solver
                .y_out()
                .last()
                .map(|v| v.as_slice().to_vec())
                .unwrap_or_else(|| vec![f64::NAN; n]);
            drop(solver);
            r.map_err(integration_error)?;
            self.stats.rhs_evals += rec.evals.get();
            let t_prev = t;
            t = t_next;
            y = yn;
            ts.push(t);
            fs.push(self.slope(t, &y));
            ys.push(y.clone());
            self.stats.steps += 1;
            taken += 1;
            if y.iter().any(|v| !v.is_finite()) || rec.bad.get() {
                return Err(Error::msg(format!(
                    "simulation: the state became non-finite near t = {t:.6} s"
                )));
            }
            if rec.stopped.get() {
                end = End::Event(t_prev, t);
                break;
            }
        }
        Ok((
            Dense::Hermite {
                t: ts,
                y: ys,
                f: fs,
            },
            end,
        ))
    }

    fn sys<'s>(&'s self, rec: &'s Record) -> Sys<'s> {
        Sys {
            ev: &self.ev,
            ws: &self.ws,
            modes: &self.modes,
            held: &self.held,
            inputs: &self.inputs,
            static_u: &self.static_u,
            u: RefCell::new(Vec::new()),
            zbuf: RefCell::new(vec![0.0; self.ev.n_switches()]),
            rec,
            seg_start: rec.t_last.get(),
        }
    }

    fn slope(&self, t: f64, y: &[f64]) -> Vec<f64> {
        let mut u = Vec::new();
        self.fill_u(t, &mut u);
        let mut dx = vec![0.0; y.len()];
        let modes = self.modes.borrow().clone();
        self.ev
            .derivative(&mut self.ws.borrow_mut(), t, y, &u, &modes, &mut dx);
        dx
    }

    /// Event functions, positive while the current modes are consistent.
    fn event_value(&self, c: Cand, t: f64, y: &[f64]) -> f64 {
        let mut u = Vec::new();
        self.fill_u(t, &mut u);
        let modes = self.modes.borrow().clone();
        match c {
            Cand::Switch(s) => {
                let mut z = vec![0.0; self.ev.n_switches()];
                self.ev.zero_crossings(
                    &mut self.ws.borrow_mut(),
                    t,
                    y,
                    &u,
                    &modes.switches,
                    &mut z,
                );
                if modes.switches[s] { z[s] } else { -z[s] }
            }
            Cand::Friction(k) => {
                let fs = self
                    .ev
                    .friction_state(&mut self.ws.borrow_mut(), t, y, &u, &modes);
                friction_function(modes.friction[k], &fs, k)
            }
        }
    }

    /// Earliest crossing in (a, b]: time just after it, and which.
    fn locate(&self, dense: &Dense, a: f64, b: f64) -> (f64, Option<Cand>) {
        let mut ya = Vec::new();
        let mut yb = Vec::new();
        dense.at(a, &mut ya);
        dense.at(b, &mut yb);
        let mut cands: Vec<Cand> = Vec::new();
        let modes = self.modes.borrow().clone();
        let held = self.held.borrow().clone();
        for (s, sw) in self.ev.model.switches.iter().enumerate() {
            if sw.init_only || held[s] {
                continue;
            }
            if let Some((g, on)) = sw.guard
                && modes.switches[g] != on
            {
                continue;
            }
            if self.event_value(Cand::Switch(s), b, &yb) < 0.0
                || (self.event_value(Cand::Switch(s), b, &yb) == 0.0 && !modes.switches[s])
            {
                cands.push(Cand::Switch(s));
            }
        }
        for k in 0..modes.friction.len() {
            if self.event_value(Cand::Friction(k), b, &yb) < 0.0 {
                cands.push(Cand::Friction(k));
            }
        }
        let mut best: (f64, Option<Cand>) = (b, None);
        for c in cands {
            let fa = self.event_value(c, a, &ya);
            let t = if fa <= 0.0 {
                a
            } else {
                self.root(dense, c, a, fa, b, self.event_value(c, b, &yb))
            };
            if best.1.is_none() || t < best.0 {
                best = (t, Some(c));
            }
        }
        best
    }

    /// Illinois false position on the dense output; returns the right end
    /// of the final bracket (the first time with the new sign).
    fn root(
        &self,
        dense: &Dense,
        c: Cand,
        mut a: f64,
        mut fa: f64,
        mut b: f64,
        mut fb: f64,
    ) -> f64 {
        let mut y = Vec::new();
        let tol = 4.0 * f64::EPSILON * b.abs().max(1.0);
        let mut side = 0i8;
        for _ in 0..200 {
            if b - a <= tol {
                break;
            }
            let mut m = (a * fb - b * fa) / (fb - fa);
            if !(m > a && m < b) {
                m = 0.5 * (a + b);
            }
            dense.at(m, &mut y);
            let fm = self.event_value(c, m, &y);
            if fm > 0.0 {
                a = m;
                fa = fm;
                if side == 1 {
                    fb *= 0.5;
                }
                side = 1;
            } else {
                b = m;
                fb = fm;
                if side == -1 {
                    fa *= 0.5;
                }
                side = -1;
            }
        }
        b
    }

    /// Applies the mode change of an event at the current state.
    fn transition(&mut self, c: Cand) {
        let t = self.t;
        match c {
            Cand::Switch(s) => {
                let mut m = self.modes.borrow_mut();
                m.switches[s] = !m.switches[s];
                let name = &self.ev.model.switches[s].name;
                self.events.push(EventRecord {
                    t,
                    what: format!("{name} {}", if m.switches[s] { "on" } else { "off" }),
                });
                drop(m);
                // Switches guarded by this one start following their sign.
                let guarded: Vec<usize> = self
                    .ev
                    .model
                    .switches
                    .iter()
                    .enumerate()
                    .filter(|(_, sw)| sw.guard.is_some_and(|(g, _)| g == s))
                    .map(|(i, _)| i)
                    .collect();
                if !guarded.is_empty() {
                    let mut z = vec![0.0; self.ev.n_switches()];
                    let mut u = Vec::new();
                    self.fill_u(t, &mut u);
                    let ms = self.modes.borrow().switches.clone();
                    self.ev
                        .zero_crossings(&mut self.ws.borrow_mut(), t, &self.x, &u, &ms, &mut z);
                    let mut m = self.modes.borrow_mut();
                    for g in guarded {
                        m.switches[g] = z[g] > 0.0;
                    }
                }
            }
            Cand::Friction(k) => {
                let mut u = Vec::new();
                self.fill_u(t, &mut u);
                let mut modes = self.modes.borrow().clone();
                let joint = self.ev.model.frictions[k].joint.clone();
                let was = modes.friction[k];
                if was == FrictionMode::Stuck {
                    let fs =
                        self.ev
                            .friction_state(&mut self.ws.borrow_mut(), t, &self.x, &u, &modes);
                    modes.friction[k] = slip_direction(fs.held[k]);
                    self.events.push(EventRecord {
                        t,
                        what: format!("{joint} breaks free"),
                    });
                } else {
                    // The joint stops: remove the residual relative velocity,
                    // then stick if friction can hold it.
                    let fs0 =
                        self.ev
                            .friction_state(&mut self.ws.borrow_mut(), t, &self.x, &u, &modes);
                    let n = self.ev.dof();
                    let jac = &fs0.jacobian[k];
                    let jj: f64 = jac.iter().map(|v| v * v).sum();
                    if jj > 0.0 {
                        let v = fs0.velocity[k];
                        for (xi, ji) in self.x[n..2 * n].iter_mut().zip(jac) {
                            *xi -= ji * v / jj;
                        }
                    }
                    modes.friction[k] = FrictionMode::Stuck;
                    let fs =
                        self.ev
                            .friction_state(&mut self.ws.borrow_mut(), t, &self.x, &u, &modes);
                    if fs.held[k].abs() <= fs.limit[k] {
                        self.events.push(EventRecord {
                            t,
                            what: format!("{joint} sticks"),
                        });
                    } else {
                        modes.friction[k] = slip_direction(fs.held[k]);
                        self.events.push(EventRecord {
                            t,
                            what: format!("{joint} reverses"),
                        });
                    }
                }
                *self.modes.borrow_mut() = modes;
            }
        }
    }

    /// Everything recorded, as a solution that can be sampled anywhere.
    pub fn solution(&self) -> Solution<'_> {
        Solution {
            ev: &self.ev,
            segments: &self.segments,
            inputs: &self.inputs,
            static_u: &self.static_u,
            ws: &self.ws,
        }
    }
}

fn signals_are_static(ev: &Evaluator) -> bool {
    let deps = ev.model.dag.dependencies();
    ev.model
        .inputs
        .iter()
        .all(|u| deps[u.signal.index()].is_static())
}

/// A finished (or partial) simulation, sampled at any time.
pub struct Solution<'a> {
    ev: &'a Evaluator,
    segments: &'a [Segment],
    inputs: &'a Inputs,
    static_u: &'a Option<Vec<f64>>,
    ws: &'a RefCell<Workspace>,
}

impl Solution<'_> {
    pub fn t_range(&self) -> Option<(f64, f64)> {
        Some((self.segments.first()?.t_start, self.segments.last()?.t_end))
    }

    fn segment_at(&self, t: f64) -> Option<&Segment> {
        let k = self.segments.partition_point(|s| s.t_end < t);
        self.segments
            .get(k.min(self.segments.len().saturating_sub(1)))
    }

    /// State and modes at time t (clamped to the simulated span).
    pub fn state_at(&self, t: f64, out: &mut Vec<f64>) -> Option<Modes> {
        let s = self.segment_at(t)?;
        s.dense.at(t.clamp(s.t_start, s.t_end), out);
        Some(s.modes.clone())
    }

    /// All quantities at each time, with sensor delays applied.
    pub fn sample(&self, times: &[f64], names: &[String]) -> Result<Vec<Vec<f64>>> {
        let model = &self.ev.model;
        let idx: Vec<usize> = names
            .iter()
            .map(|n| {
                model
                    .quantities
                    .iter()
                    .position(|q| &q.name == n)
                    .ok_or_else(|| Error::msg(format!("unknown output `{n}`")))
            })
            .collect::<Result<_>>()?;
        let nq = model.quantities.len();
        let mut buf = vec![0.0; self.ev.n_quantity_roots()];
        let mut x = Vec::new();
        let mut u = Vec::new();
        let (t_lo, _) = self
            .t_range()
            .ok_or_else(|| Error::msg("nothing was simulated"))?;
        // Delays, per quantity, evaluated with the parameters.
        let mut delays = vec![0.0; nq];
        if model.quantities.iter().any(|q| q.delay.is_some()) {
            let Some(m) = self.state_at(t_lo, &mut x) else {
                return Err(Error::msg("nothing was simulated"));
            };
            fill_inputs(
                self.ev,
                &mut self.ws.borrow_mut(),
                self.inputs,
                self.static_u,
                &m.switches,
                t_lo,
                &mut u,
            );
            self.ev.quantities(
                &mut self.ws.borrow_mut(),
                t_lo,
                &x,
                &u,
                &m.switches,
                &mut buf,
            );
            let mut k = nq;
            for (i, q) in model.quantities.iter().enumerate() {
                if q.delay.is_some() {
                    delays[i] = buf[k];
                    k += 1;
                }
            }
        }
        let mut rows = Vec::with_capacity(times.len());
        for &t in times {
            let mut row = Vec::with_capacity(idx.len());
            let mut cache: Option<(f64, Vec<f64>)> = None;
            for &qi in &idx {
                let te = (t - delays[qi]).max(t_lo);
                let vals = match &cache {
                    Some((ct, v)) if *ct == te => v.clone(),
                    _ => {
                        let m = self
                            .state_at(te, &mut x)
                            .ok_or_else(|| Error::msg("nothing was simulated"))?;
                        fill_inputs(
                            self.ev,
                            &mut self.ws.borrow_mut(),
                            self.inputs,
                            self.static_u,
                            &m.switches,
                            te,
                            &mut u,
                        );
                        self.ev.quantities(
                            &mut self.ws.borrow_mut(),
                            te,
                            &x,
                            &u,
                            &m.switches,
                            &mut buf,
                        );
                        cache = Some((te, buf.clone()));
                        buf.clone()
                    }
                };
                row.push(vals[qi]);
            }
            rows.push(row);
        }
        Ok(rows)
    }
}

/// Output times t0, t0 + dt, ... up to t_end (inclusive within rounding).
pub fn grid(t0: f64, t_end: f64, dt: f64) -> Vec<f64> {
    let n = ((t_end - t0) / dt + 1e-9).floor() as usize;
    // Rounded to 15 significant digits so that 3 * 0.1 is written as 0.3.
    let tidy = |t: f64| format!("{t:.14e}").parse::<f64>().unwrap_or(t);
    let mut v: Vec<f64> = (0..=n).map(|k| tidy(t0 + k as f64 * dt)).collect();
    if let Some(last) = v.last()
        && t_end - last > 1e-9 * dt
    {
        v.push(t_end);
    }
    v
}

/// The way a joint slips when the torque needed to hold it exceeds the
/// friction limit: friction then opposes the motion the held torque resisted.
fn slip_direction(held: f64) -> FrictionMode {
    if held > 0.0 {
        FrictionMode::Negative
    } else {
        FrictionMode::Positive
    }
}
