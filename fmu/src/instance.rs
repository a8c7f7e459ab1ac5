//! One FMU instance: the FMI 2.0 Co-Simulation state machine over a
//! `msk::sim::Stepper`, in safe Rust. The C ABI in `abi.rs` only converts
//! pointers, catches panics and turns a [`Fail`] into a status.

use crate::shared::Shared;
use msk::eval::jacobian::JacWorkspace;
use msk::eval::{FrictionMode, Modes, Workspace};
use msk::fmi::vars::{self, Causality, Kind, Variability};
use msk::sim::{Method, Stepper};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    Instantiated,
    InitializationMode,
    StepComplete,
    /// A step returned fmi2Discard: values at the last successful time can
    /// be read, the state restored, the instance terminated or reset.
    StepFailed,
    Terminated,
    Error,
}

/// Why a call did not succeed, which decides its status and what the
/// instance may do next.
#[derive(Debug, Clone, PartialEq)]
pub enum Fail {
    /// Refused before anything changed (a wrong value reference, a call in
    /// the wrong state): fmi2Error, the instance stays as it was.
    Refused(String),
    /// A value outside its declared range or domain, refused before
    /// anything changed: fmi2Discard, the instance stays as it was.
    Discard(String),
    /// The step could not reach its end: fmi2Discard, the instance holds
    /// the state at the last successful time (fmi2LastSuccessfulTime).
    StepFailed(String),
    /// The instance may be inconsistent: fmi2Error, and only reset, free
    /// and FMU state restore are allowed.
    Broken(String),
}

impl Fail {
    pub fn message(&self) -> &str {
        match self {
            Fail::Refused(m) | Fail::Discard(m) | Fail::StepFailed(m) | Fail::Broken(m) => m,
        }
    }
}

impl From<String> for Fail {
    fn from(m: String) -> Fail {
        Fail::Refused(m)
    }
}

impl From<&str> for Fail {
    fn from(m: &str) -> Fail {
        Fail::Refused(m.to_string())
    }
}

/// A saved instance (fmi2GetFMUstate), serialisable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub guid: String,
    pub phase: Phase,
    pub params: Vec<f64>,
    /// Inputs the host has set (None: the experiment's signal plays).
    pub inputs: Vec<Option<f64>>,
    pub start_override: Vec<Option<f64>>,
    pub t_start: f64,
    pub stop: Option<f64>,
    pub tolerance: Option<f64>,
    /// Simulation state when a stepper exists.
    pub sim: Option<SimState>,
}

/// t, x, switch modes, friction modes (0 +, 1 -, 2 stuck), step hint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimState {
    pub t: f64,
    pub x: Vec<f64>,
    pub switches: Vec<bool>,
    pub friction: Vec<u8>,
    pub h: f64,
}

pub struct Instance {
    stepper: Option<Stepper<'static>>,
    shared: Arc<Shared>,
    pub phase: Phase,
    pub(crate) params: Vec<f64>,
    /// The host's input values; None plays the experiment's signal.
    pub(crate) inputs: Vec<Option<f64>>,
    pub(crate) start_override: Vec<Option<f64>>,
    pub(crate) t_start: f64,
    stop: Option<f64>,
    tolerance: Option<f64>,
    pub(crate) ws: Workspace,
    qbuf: Vec<f64>,
    dxbuf: Vec<f64>,
    ubuf: Vec<f64>,
    cache_valid: bool,
    pub(crate) jws: Option<JacWorkspace>,
    events_log: Vec<String>,
}

impl Instance {
    pub fn new(shared: Arc<Shared>) -> Instance {
        let params = shared.ev.model.param_values();
        let ws = shared.ev.workspace_with(&params);
        let nq = shared.ev.n_quantity_roots();
        let ns = shared.ev.n_states();
        let nu = shared.ev.model.inputs.len();
        Instance {
            stepper: None,
            params,
            inputs: vec![None; nu],
            start_override: vec![None; ns],
            t_start: 0.0,
            stop: None,
            tolerance: None,
            ws,
            qbuf: vec![0.0; nq],
            dxbuf: vec![0.0; ns],
            ubuf: vec![0.0; nu],
            cache_valid: false,
            jws: None,
            events_log: Vec::new(),
            shared,
            phase: Phase::Instantiated,
        }
    }

    pub fn shared(&self) -> &Arc<Shared> {
        &self.shared
    }

    pub fn reset(&mut self) {
        *self = Instance::new(self.shared.clone());
    }

    /// Dopri5, or BDF in the modes where the model is stiff (as `msk
    /// simulate` chooses by default), at the master's tolerance if given.
    pub(crate) fn method(&self) -> Method {
        let s = &self.shared.res.settings;
        match self.tolerance {
            Some(r) => Method::Auto {
                rtol: r,
                atol: r * 1e-2,
            },
            None => Method::Auto {
                rtol: s.rtol,
                atol: s.atol,
            },
        }
    }

    pub fn setup(
        &mut self,
        tolerance: Option<f64>,
        t0: f64,
        stop: Option<f64>,
    ) -> Result<(), Fail> {
        if !t0.is_finite() {
            return Err(Fail::Discard(format!("startTime {t0} is not finite")));
        }
        if let Some(r) = tolerance
            && !(r > 0.0 && r < 1.0)
        {
            return Err(Fail::Discard(format!("tolerance {r} must lie in (0, 1)")));
        }
        if let Some(s) = stop
            && !(s.is_finite() && s >= t0)
        {
            return Err(Fail::Discard(format!(
                "stopTime {s} must be finite and not before startTime {t0}"
            )));
        }
        self.tolerance = tolerance;
        self.t_start = t0;
        self.stop = stop;
        Ok(())
    }

    fn ensure_stepper(&mut self) -> Result<&mut Stepper<'static>, Fail> {
        if self.stepper.is_none() {
            let st = self
                .shared
                .start_stepper(
                    &self.params,
                    &self.inputs,
                    &self.start_override,
                    self.t_start,
                    self.method(),
                )
                .map_err(Fail::Discard)?;
            self.stepper = Some(st);
            self.cache_valid = false;
        }
        let st = self.stepper.as_mut().ok_or("no simulation state")?;
        st.keep_solution(false);
        Ok(st)
    }

    pub fn exit_init(&mut self) -> Result<(), Fail> {
        self.ensure_stepper().map(|_| ())
    }

    pub fn time(&self) -> f64 {
        self.stepper
            .as_ref()
            .map(|s| s.time())
            .unwrap_or(self.t_start)
    }

    /// Time, state, modes and input values at the current point.
    pub(crate) fn point(&mut self) -> Result<(f64, Vec<f64>, Modes, Vec<f64>), Fail> {
        let st = self.ensure_stepper()?;
        let (t, x, modes) = (st.time(), st.state().to_vec(), st.modes());
        let shared = self.shared.clone();
        let u = shared.input_values(&mut self.ws, &self.inputs, t, &modes.switches);
        Ok((t, x, modes, u))
    }

    fn refresh(&mut self) -> Result<(), Fail> {
        if self.cache_valid {
            return Ok(());
        }
        let (t, x, modes, u) = self.point()?;
        let ev = &self.shared.ev;
        ev.quantities(&mut self.ws, t, &x, &u, &modes.switches, &mut self.qbuf);
        ev.derivative(&mut self.ws, t, &x, &u, &modes, &mut self.dxbuf);
        self.ubuf = u;
        self.cache_valid = true;
        Ok(())
    }

    pub(crate) fn var(&self, vr: u32) -> Result<&vars::Var, Fail> {
        self.shared
            .vars
            .vars
            .get(vr as usize)
            .ok_or_else(|| Fail::Refused(format!("unknown value reference {vr}")))
    }

    pub fn get_real(&mut self, vr: u32) -> Result<f64, Fail> {
        let kind = self.var(vr)?.kind;
        Ok(match kind {
            Kind::Param(k) => self.params[k],
            Kind::Input(j) => match self.inputs[j] {
                Some(v) => v,
                None => {
                    self.refresh()?;
                    self.ubuf[j]
                }
            },
            Kind::Start(i) => match self.start_override[i] {
                Some(v) => v,
                None => self.shared.declared_start[i].unwrap_or(f64::NAN),
            },
            Kind::Quantity(q) => {
                self.refresh()?;
                self.qbuf[q]
            }
            Kind::State(i) => self.ensure_stepper()?.state()[i],
            Kind::Derivative(i) => {
                self.refresh()?;
                self.dxbuf[i]
            }
        })
    }

    /// Whether `value` may be written to `vr` now; changes nothing.
    pub fn check_set(&self, vr: u32, value: f64) -> Result<(), Fail> {
        let var = self.var(vr)?;
        let name = &var.name;
        if !value.is_finite() {
            return Err(Fail::Discard(format!(
                "`{name}` (vr {vr}) set to {value}: values must be finite"
            )));
        }
        if let Some(lo) = var.min
            && value < lo
        {
            return Err(Fail::Discard(format!(
                "`{name}` (vr {vr}) set to {value}, below its minimum {lo}"
            )));
        }
        if let Some(hi) = var.max
            && value > hi
        {
            return Err(Fail::Discard(format!(
                "`{name}` (vr {vr}) set to {value}, above its maximum {hi}"
            )));
        }
        let running = self.phase == Phase::StepComplete;
        match var.causality {
            Causality::Output | Causality::Local => {
                let hint = match var.state.map(|i| self.shared.vars.start_var[i]) {
                    Some(Some(k)) if !running => format!(
                        "; its start value is the parameter `{}`",
                        self.shared.vars.vars[k].name
                    ),
                    _ => String::new(),
                };
                Err(Fail::Refused(format!(
                    "`{name}` (vr {vr}) is {} and cannot be set{hint}",
                    var.causality.as_str()
                )))
            }
            Causality::Parameter if running && var.variability != Variability::Tunable => {
                Err(Fail::Refused(format!(
                    "`{name}` (vr {vr}) is a fixed parameter: set it before fmi2ExitInitializationMode"
                )))
            }
            _ => Ok(()),
        }
    }

    /// Sets one real (checked with `check_set` first).
    pub fn set_real(&mut self, vr: u32, value: f64) -> Result<(), Fail> {
        self.check_set(vr, value)?;
        let running = self.phase == Phase::StepComplete;
        match self.var(vr)?.kind {
            Kind::Param(k) => {
                self.params[k] = value;
                self.shared.ev.set_params(&mut self.ws, &self.params);
                if let Some(j) = &mut self.jws {
                    self.shared.jacobian().set_params(j, &self.params);
                }
                match &mut self.stepper {
                    Some(st) if running => st.set_params(&self.params),
                    _ => self.stepper = None,
                }
            }
            Kind::Input(j) => {
                self.inputs[j] = Some(value);
                match &mut self.stepper {
                    Some(st) if running => st.set_inputs(Shared::inputs(&self.inputs)),
                    _ => self.stepper = None,
                }
            }
            Kind::Start(i) => {
                self.start_override[i] = Some(value);
                self.stepper = None;
            }
            _ => return Err(Fail::Refused(format!("vr {vr} cannot be set"))),
        }
        self.cache_valid = false;
        Ok(())
    }

    pub fn do_step(&mut self, tc: f64, h: f64) -> Result<(), Fail> {
        if !(h > 0.0 && h.is_finite()) {
            return Err(Fail::Refused(format!(
                "communicationStepSize {h} must be positive and finite"
            )));
        }
        if !tc.is_finite() {
            return Err(Fail::Refused(format!(
                "currentCommunicationPoint {tc} is not finite"
            )));
        }
        let t = self.time();
        // Masters accumulate the time in floating point: accept a point
        // that differs from ours in the last bits.
        let tol = 1e-9 * t.abs().max(1.0);
        if (tc - t).abs() > tol {
            return Err(Fail::Refused(format!(
                "currentCommunicationPoint {tc} is not the current time {t} (steps must follow each other)"
            )));
        }
        let target = tc + h;
        if let Some(stop) = self.stop
            && target > stop + 1e-9 * stop.abs().max(1.0)
        {
            return Err(Fail::Refused(format!(
                "the step to {target} goes past stopTime {stop}"
            )));
        }
        let st = self.ensure_stepper()?;
        let n_events = st.events.len();
        let r = st.advance_to(target);
        let reached = st.time();
        self.events_log = st
            .events
            .drain(n_events..)
            .map(|e| format!("t = {:.9} s: {}", e.t, e.what))
            .collect();
        self.cache_valid = false;
        r.map_err(|e| {
            Fail::StepFailed(format!(
                "{}; the instance stays at t = {reached} s (fmi2LastSuccessfulTime)",
                e.render().trim()
            ))
        })
    }

    pub fn take_events(&mut self) -> Vec<String> {
        std::mem::take(&mut self.events_log)
    }

    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            guid: self.shared.res.guid.clone(),
            phase: self.phase,
            params: self.params.clone(),
            inputs: self.inputs.clone(),
            start_override: self.start_override.clone(),
            t_start: self.t_start,
            stop: self.stop,
            tolerance: self.tolerance,
            sim: self.stepper.as_ref().map(|st| {
                let m = st.modes();
                SimState {
                    t: st.time(),
                    x: st.state().to_vec(),
                    switches: m.switches,
                    friction: m
                        .friction
                        .iter()
                        .map(|f| match f {
                            FrictionMode::Positive => 0,
                            FrictionMode::Negative => 1,
                            FrictionMode::Stuck => 2,
                        })
                        .collect(),
                    h: st.step_hint(),
                }
            }),
        }
    }

    fn fits(&self, s: &Snapshot) -> bool {
        let m = &self.shared.ev.model;
        let ns = m.states.len();
        let sizes = s.params.len() == m.params.len()
            && s.inputs.len() == m.inputs.len()
            && s.start_override.len() == ns;
        let sim = s.sim.as_ref().is_none_or(|sim| {
            sim.x.len() == ns
                && sim.switches.len() == m.switches.len()
                && sim.friction.len() == m.frictions.len()
                && sim.friction.iter().all(|f| *f <= 2)
                && sim.t.is_finite()
                && sim.x.iter().all(|v| v.is_finite())
        });
        sizes && sim
    }

    pub fn restore(&mut self, s: &Snapshot) -> Result<(), Fail> {
        if s.guid != self.shared.res.guid {
            return Err("the FMU state belongs to another model (GUID differs)".into());
        }
        if !self.fits(s) {
            return Err("the FMU state does not fit this model".into());
        }
        self.stepper = None;
        self.phase = s.phase;
        self.params.clone_from(&s.params);
        self.inputs.clone_from(&s.inputs);
        self.start_override.clone_from(&s.start_override);
        self.t_start = s.t_start;
        self.stop = s.stop;
        self.tolerance = s.tolerance;
        self.shared.ev.set_params(&mut self.ws, &self.params);
        self.jws = None;
        self.cache_valid = false;
        if let Some(sim) = &s.sim {
            let modes = Modes {
                switches: sim.switches.clone(),
                friction: sim
                    .friction
                    .iter()
                    .map(|f| match f {
                        0 => FrictionMode::Positive,
                        1 => FrictionMode::Negative,
                        _ => FrictionMode::Stuck,
                    })
                    .collect(),
            };
            let st = self
                .ensure_stepper()
                .map_err(|e| Fail::Broken(e.message().into()))?;
            st.restore(sim.t, sim.x.clone(), modes, sim.h);
        }
        Ok(())
    }
}
