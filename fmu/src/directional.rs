//! fmi2GetDirectionalDerivative. While stepping: the exact Jacobian of the
//! outputs and derivatives with respect to the states and inputs at the
//! current point. In Initialization Mode: the derivative of the whole
//! initialization (start state, then outputs and derivatives) with respect
//! to the parameters, start values and inputs the InitialUnknowns list, by
//! central differences of the runtime's own initialization, which has no
//! closed form (start expressions iterated to a fixed point).

use crate::instance::{Fail, Instance, Phase};
use msk::fmi::vars::Kind;

/// Relative step of the central differences: the cube root of the machine
/// epsilon balances truncation against rounding.
const REL_STEP: f64 = 6e-6;

impl Instance {
    /// d(unknowns) = J d(knowns) at the current point.
    pub fn directional(
        &mut self,
        unknown: &[u32],
        known: &[u32],
        dv_known: &[f64],
    ) -> Result<Vec<f64>, Fail> {
        for &vr in unknown.iter().chain(known) {
            self.var(vr)?;
        }
        if self.phase == Phase::InitializationMode {
            self.initial_directional(unknown, known, dv_known)
        } else {
            self.running_directional(unknown, known, dv_known)
        }
    }

    fn running_directional(
        &mut self,
        unknown: &[u32],
        known: &[u32],
        dv_known: &[f64],
    ) -> Result<Vec<f64>, Fail> {
        let n_states = self.shared().ev.n_states();
        let mut cols = Vec::with_capacity(known.len());
        for &vr in known {
            let v = self.var(vr)?;
            cols.push(match (v.kind, v.state) {
                (Kind::Input(j), _) => n_states + j,
                (Kind::State(i), _) | (_, Some(i)) => i,
                _ => {
                    return Err(Fail::Refused(format!(
                        "`{}` (vr {vr}) cannot be a known of a directional derivative after initialization: use states or inputs",
                        v.name
                    )));
                }
            });
        }
        enum Row {
            Dx(usize),
            Dy(usize),
            State(usize),
        }
        let mut rows = Vec::with_capacity(unknown.len());
        for &vr in unknown {
            let v = self.var(vr)?;
            rows.push(match (v.kind, v.state) {
                (Kind::Derivative(i), _) => Row::Dx(i),
                (Kind::Quantity(_), Some(i)) | (Kind::State(i), _) => Row::State(i),
                (Kind::Quantity(q), None) => Row::Dy(q),
                _ => {
                    return Err(Fail::Refused(format!(
                        "`{}` (vr {vr}) is not an output, state or derivative",
                        v.name
                    )));
                }
            });
        }
        let (t, x, modes, u) = self.point()?;
        let shared = self.shared().clone();
        let jac = shared.jacobian();
        let params = self.params.clone();
        let jws = self.jws.get_or_insert_with(|| jac.workspace(&params));
        let jv = jac.eval(jws, t, &x, &u, &modes).ok_or_else(|| {
            Fail::Discard("the mass matrix is singular at the current state".into())
        })?;
        let out = rows
            .iter()
            .map(|r| {
                cols.iter()
                    .zip(dv_known)
                    .map(|(&col, dv)| {
                        let d = match r {
                            Row::Dx(i) => jv.dx[(*i, col)],
                            Row::Dy(q) => jv.dy[(*q, col)],
                            Row::State(i) => f64::from(u8::from(col == *i)),
                        };
                        d * dv
                    })
                    .sum()
            })
            .collect();
        Ok(out)
    }

    fn initial_directional(
        &mut self,
        unknown: &[u32],
        known: &[u32],
        dv_known: &[f64],
    ) -> Result<Vec<f64>, Fail> {
        let mut out = vec![0.0; unknown.len()];
        for (&vr, &dv) in known.iter().zip(dv_known) {
            if dv == 0.0 {
                continue;
            }
            let v = self.var(vr)?.clone();
            let base = match v.kind {
                Kind::Param(_) | Kind::Start(_) | Kind::Input(_) => self.get_real(vr)?,
                _ => {
                    return Err(Fail::Refused(format!(
                        "`{}` (vr {vr}) cannot be a known of a directional derivative in Initialization Mode: use parameters, start values or inputs",
                        v.name
                    )));
                }
            };
            let h = REL_STEP * base.abs().max(1.0);
            let (lo, hi) = (
                v.min.unwrap_or(f64::NEG_INFINITY),
                v.max.unwrap_or(f64::INFINITY),
            );
            let (a, b) = (
                if base - h >= lo { base - h } else { base },
                if base + h <= hi { base + h } else { base },
            );
            if a == b {
                return Err(Fail::Discard(format!(
                    "`{}` (vr {vr}) has no room between its bounds to differentiate",
                    v.name
                )));
            }
            let ya = self.initial_values(unknown, v.kind, a)?;
            let yb = self.initial_values(unknown, v.kind, b)?;
            for (o, (pa, pb)) in out.iter_mut().zip(ya.iter().zip(&yb)) {
                *o += (pb - pa) / (b - a) * dv;
            }
        }
        Ok(out)
    }

    /// The unknowns after initialization with one known replaced by `value`.
    fn initial_values(
        &mut self,
        unknown: &[u32],
        known: Kind,
        value: f64,
    ) -> Result<Vec<f64>, Fail> {
        let shared = self.shared().clone();
        let ev = &shared.ev;
        let mut params = self.params.clone();
        let mut inputs = self.inputs.clone();
        let mut starts = self.start_override.clone();
        match known {
            Kind::Param(k) => params[k] = value,
            Kind::Input(j) => inputs[j] = Some(value),
            Kind::Start(i) => starts[i] = Some(value),
            _ => {}
        }
        let st = shared
            .start_stepper(&params, &inputs, &starts, self.t_start, self.method())
            .map_err(Fail::Discard)?;
        let (t, x, modes) = (st.time(), st.state(), st.modes());
        let mut ws = ev.workspace_with(&params);
        let u = shared.input_values(&mut ws, &inputs, t, &modes.switches);
        let mut q = vec![0.0; ev.n_quantity_roots()];
        let mut dx = vec![0.0; ev.n_states()];
        ev.quantities(&mut ws, t, x, &u, &modes.switches, &mut q);
        ev.derivative(&mut ws, t, x, &u, &modes, &mut dx);
        unknown
            .iter()
            .map(|&vr| {
                Ok(match self.var(vr)?.kind {
                    Kind::Param(k) => params[k],
                    Kind::Start(i) => starts[i].or(shared.declared_start[i]).unwrap_or(x[i]),
                    Kind::Input(j) => u[j],
                    Kind::Quantity(k) => q[k],
                    Kind::State(i) => x[i],
                    Kind::Derivative(i) => dx[i],
                })
            })
            .collect()
    }
}
