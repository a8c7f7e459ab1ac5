//! Stiff integration: diffsol's variable-order BDF with the exact Jacobian
//! of the right-hand side (`Evaluator::state_jacobian`, symbolic
//! derivatives of the IR compiled to tapes), and the choice between it and
//! Dopri5 when the method is `Auto`.
//!
//! Events are handled as on the explicit path: after each accepted step
//! every switch is checked (`Sys::check`), and a crossing is located by
//! Illinois on the solver's own interpolant (kept in `Dense::Steps`), then
//! the integration restarts in the new mode.

use super::dense::{Dense, NODES, Steps};
use super::{End, Record, Stepper, Sys, abort_error};
use crate::diag::{Error, Result};
use crate::eval::jacobian::{JacWorkspace, Jacobian};
use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod, OdeSolverStopReason, Vector};
use nalgebra::DMatrix;
use std::cell::RefCell;

type Mat = NalgebraMat<f64>;
type Lu = NalgebraLU<f64>;

/// Spectral radius of d(x')/dx (1/s) above which `Auto` integrates with
/// BDF: Dopri5's stability limit (|h lambda| about 3.3) would hold its step
/// under a third of a millisecond, thousands of steps per second where the
/// motion itself needs tens (the elbow takes about 20 per second at rtol
/// 1e-9). Rigid-tendon muscles, joint dampers and limits stay far below.
pub const STIFF_RATE: f64 = 1e4;

/// Which switch modes `Auto` found stiff, decided once per mode.
#[derive(Clone, Debug, Default)]
pub struct StiffnessCache {
    decided: Vec<(crate::eval::Modes, bool)>,
}

impl Stepper<'_> {
    /// True when `Auto` should integrate the current mode with BDF.
    pub(super) fn stiff_here(&mut self) -> bool {
        let modes = self.modes.borrow().clone();
        if let Some((_, s)) = self.stiffness.decided.iter().find(|(m, _)| *m == modes) {
            return *s;
        }
        let stiff = self.spectral_radius() > STIFF_RATE;
        self.stiffness.decided.push((modes, stiff));
        stiff
    }

    /// The largest |eigenvalue| of d(x')/dx at the current point, from
    /// forward differences: an estimate needs no exact derivatives, and a
    /// model that is not stiff then never pays for differentiating its DAG.
    fn spectral_radius(&self) -> f64 {
        let n = self.x.len();
        if n == 0 {
            return 0.0;
        }
        let f0 = self.slope(self.t, &self.x);
        let mut jac = DMatrix::zeros(n, n);
        let mut x = self.x.clone();
        for i in 0..n {
            let h = f64::EPSILON.sqrt() * self.x[i].abs().max(1.0);
            x[i] = self.x[i] + h;
            let f = self.slope(self.t, &x);
            x[i] = self.x[i];
            for r in 0..n {
                jac[(r, i)] = (f[r] - f0[r]) / h;
            }
        }
        if jac.iter().any(|v| !v.is_finite()) {
            return 0.0;
        }
        let bound = jac.row_iter().map(|r| r.abs().sum()).fold(0.0, f64::max);
        nalgebra::Schur::try_new(jac, f64::EPSILON, 500)
            .map(|s| {
                s.complex_eigenvalues()
                    .iter()
                    .map(|e| e.norm())
                    .fold(0.0, f64::max)
            })
            .unwrap_or(bound)
    }

    /// One BDF run from the current state toward `t_end`; ends as
    /// `integrate_dopri` does (reached, event after a step, or chunk).
    pub(super) fn integrate_bdf(
        &mut self,
        t_end: f64,
        rtol: f64,
        atol: f64,
    ) -> Result<(Dense, End)> {
        let budget = self.budget();
        let rec = Record::new(self.t, budget);
        let jac = self.ev.state_jacobian();
        let jws = RefCell::new(jac.workspace(&self.params()));
        let run = {
            let sys = self.sys(&rec);
            let newton = NewtonMatrix {
                sys: &sys,
                jac: &jac,
                ws: &jws,
                at: RefCell::new(None),
            };
            self.bdf_run(&sys, &newton, t_end, rtol, atol)
        };
        self.stats.rhs_evals += rec.evals.get();
        let run = run?;
        self.stats.steps += run.accepted;
        self.tiny_run = rec.tiny_run.get();
        if let Some(a) = rec.abort.get() {
            return Err(abort_error(a, &budget));
        }
        if run.h_last > 0.0 {
            self.h = run.h_last;
        }
        Ok((Dense::Steps(run.steps), run.end))
    }

    fn bdf_run(
        &self,
        sys: &Sys<'_>,
        newton: &NewtonMatrix<'_>,
        t_end: f64,
        rtol: f64,
        atol: f64,
    ) -> Result<BdfRun> {
        let n = self.x.len();
        let t0 = self.t;
        let span = t_end - t0;
        let h0 = if self.h > 0.0 {
            self.h.min(span)
        } else {
            1e-6 * span.max(1e-3)
        };
        let fail = |e: diffsol::DiffsolError, t: f64| {
            Error::msg(format!("simulation (bdf): {e} at t = {t:.6} s"))
        };
        let mut problem = OdeBuilder::<Mat>::new()
            .t0(t0)
            .h0(h0)
            .rtol(rtol)
            .atol([atol])
            .rhs_implicit(
                |x, _p, t, dx| sys.rhs(t, x, dx),
                |x, _p, t, v, jv| newton.apply(t, x, v, jv),
            )
            .init(|_p, _t, y| y.copy_from_slice(&self.x), n)
            .build()
            .map_err(|e| fail(e, t0))?;
        // The step budget of `Record` applies, not diffsol's default.
        problem.ode_options.max_number_timesteps = usize::MAX;
        let mut solver = problem.bdf::<Lu>().map_err(|e| fail(e, t0))?;
        solver.set_stop_time(t_end).map_err(|e| fail(e, t0))?;
        let mut steps = Steps::default();
        let mut y_prev = self.x.clone();
        let mut t_prev = t0;
        let mut accepted = 0;
        loop {
            let reason = solver.step().map_err(|e| fail(e, t_prev))?;
            let t = solver.state().t;
            let y = solver.state().y.clone_as_vec();
            if y.iter()
                .chain(solver.state().dy.clone_as_vec().iter())
                .any(|v| !v.is_finite())
            {
                return Err(Error::msg(format!(
                    "simulation: the state became non-finite near t = {t:.6} s (singular mass matrix or unstable parameters)"
                )));
            }
            let nodes = Steps::nodes(t_prev, t);
            let mut values: [Vec<f64>; NODES] = Default::default();
            values[0].clone_from(&y_prev);
            for k in 1..nodes.len() - 1 {
                values[k] = solver
                    .interpolate(nodes[k])
                    .map_err(|e| fail(e, nodes[k]))?
                    .clone_as_vec();
            }
            values[nodes.len() - 1].clone_from(&y);
            steps.push(t0, t, values);
            accepted += 1;
            rec_step(sys.rec, t);
            let full = sys.rec.count_step(t);
            let end = if sys.rec.abort.get().is_some() {
                Some(End::Reached)
            } else if sys.check(t, &y) {
                Some(End::Event(t_prev, t))
            } else if matches!(reason, OdeSolverStopReason::TstopReached) {
                Some(End::Reached)
            } else if full {
                Some(End::Chunk(t))
            } else {
                None
            };
            if let Some(end) = end {
                return Ok(BdfRun {
                    steps,
                    end,
                    accepted,
                    h_last: t - t_prev,
                });
            }
            t_prev = t;
            y_prev = y;
        }
    }
}

/// Marks a step ending at t in the record, as `solout` does.
fn rec_step(rec: &Record, t: f64) {
    rec.t_prev.set(rec.t_last.get());
    rec.t_last.set(t);
}

/// What one BDF run produced.
struct BdfRun {
    steps: Steps,
    end: End,
    accepted: u64,
    h_last: f64,
}

/// The Newton matrix's source: d(x')/dx from the exact Jacobian tapes,
/// evaluated once per point (diffsol asks for it column by column, as
/// products with unit vectors).
struct NewtonMatrix<'a> {
    sys: &'a Sys<'a>,
    jac: &'a Jacobian,
    ws: &'a RefCell<JacWorkspace>,
    at: RefCell<Option<JacobianAt>>,
}

/// d(x')/dx at (t, x).
type JacobianAt = (f64, Vec<f64>, DMatrix<f64>);

impl NewtonMatrix<'_> {
    fn apply(&self, t: f64, x: &[f64], v: &[f64], out: &mut [f64]) {
        let mut at = self.at.borrow_mut();
        let fresh = matches!(&*at, Some((ta, xa, _)) if *ta == t && xa.as_slice() == x);
        if !fresh {
            let mut u = self.sys.u.borrow_mut();
            self.sys.inputs_at(t, &mut u);
            let modes = self.sys.modes.borrow();
            let n = x.len();
            let m = self
                .jac
                .eval(&mut self.ws.borrow_mut(), t, x, &u, &modes)
                .map(|j| j.dx)
                .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN));
            *at = Some((t, x.to_vec(), m));
        }
        if let Some((_, _, m)) = &*at {
            for (r, o) in out.iter_mut().enumerate() {
                *o = m.row(r).iter().zip(v).map(|(a, b)| a * b).sum();
            }
        }
    }
}

impl Sys<'_> {
    /// x' = f(t, x) for the implicit solver (trial points of Newton's
    /// iteration included: a non-finite value there makes diffsol retry
    /// with a smaller step, so it is not an error by itself).
    fn rhs(&self, t: f64, x: &[f64], dx: &mut [f64]) {
        self.rec.evals.set(self.rec.evals.get() + 1);
        let mut u = self.u.borrow_mut();
        self.inputs_at(t, &mut u);
        let modes = self.modes.borrow();
        self.ev
            .derivative(&mut self.ws.borrow_mut(), t, x, &u, &modes, dx);
    }
}

/// The adaptive integrators a command can be told to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Integrator {
    /// Dopri5, or BDF in the modes where the model is stiff.
    #[default]
    Auto,
    Dopri5,
    Bdf,
}

impl Integrator {
    /// By its command-line name (`auto`, `dopri5`, `bdf`).
    pub fn parse(name: &str) -> Option<Integrator> {
        match name {
            "auto" => Some(Integrator::Auto),
            "dopri5" => Some(Integrator::Dopri5),
            "bdf" => Some(Integrator::Bdf),
            _ => None,
        }
    }

    pub fn method(self, rtol: f64, atol: f64) -> super::Method {
        use super::Method;
        match self {
            Integrator::Auto => Method::Auto { rtol, atol },
            Integrator::Dopri5 => Method::Dopri5 { rtol, atol },
            Integrator::Bdf => Method::Bdf { rtol, atol },
        }
    }
}
