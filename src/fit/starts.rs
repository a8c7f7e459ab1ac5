//! Checks of fitted start states against the data: a start that a fit
//! pays for with a swing the first samples do not show is a sign of a
//! stand-in effect or a local optimum.

use super::{Problem, columns, stats};
use crate::ir::StateKind;
use crate::ir::expr::Node;

/// Samples at the start of a trial the check looks at.
const FIRST: usize = 7;
/// Warn beyond this many noise standard deviations.
const SDS: f64 = 3.0;

impl Problem {
    /// A warning for each trial whose estimated start state contradicts
    /// its first samples: the mean residual of the first samples (angle)
    /// or their slope (velocity) beyond 3 noise SDs of that mean or slope.
    pub fn start_warnings(&self, x: &[f64], residuals: &[f64]) -> Vec<String> {
        let mut out = Vec::new();
        let mut off = 0;
        for (k, t) in self.trials.iter().enumerate() {
            let m = &t.ev.model;
            let nt = t.times.len();
            let estimated = |pi: usize| {
                self.vars
                    .iter()
                    .position(|v| v.index[k] == pi && v.trial.is_none_or(|tk| tk == k))
            };
            for s in &m.states {
                let Node::Param(pi) = m.dag.node(s.start) else {
                    continue;
                };
                let Some(vi) = estimated(pi as usize) else {
                    continue;
                };
                let (coord, vel) = match s.kind {
                    StateKind::Position(i) => (i, false),
                    StateKind::Velocity(i) => (i, true),
                    _ => continue,
                };
                let name = &m.states[coord].name;
                let Some(ci) = t
                    .columns
                    .iter()
                    .position(|c| &c.data == name || &c.quantity == name)
                else {
                    continue;
                };
                let col = &t.columns[ci];
                let n = FIRST.min(nt);
                if n < 3 {
                    continue;
                }
                let sigma = columns::noise(col, t.quantum);
                let r: Vec<f64> = residuals[off + ci * nt..off + ci * nt + n]
                    .iter()
                    .map(|v| v / col.weight)
                    .collect();
                let ts = &t.times[..n];
                let (z, what) = if vel {
                    let mt = ts.iter().sum::<f64>() / n as f64;
                    let sxx: f64 = ts.iter().map(|v| (v - mt).powi(2)).sum();
                    let sd = sigma / sxx.sqrt().max(1e-300);
                    (stats::slope(ts, &r).abs() / sd, "slope")
                } else {
                    let mean = r.iter().sum::<f64>() / n as f64;
                    (mean.abs() / (sigma / (n as f64).sqrt()), "level")
                };
                if z > SDS && z.is_finite() {
                    let v = &self.vars[vi];
                    out.push(format!(
                        "trial {}: the fitted start {} = {} {} contradicts the first {n} samples: their {what} differs from the simulated by {z:.1} noise SDs",
                        t.label,
                        v.name,
                        crate::ir::print::fmt_sig(crate::units::from_si(x[vi], &v.unit)),
                        v.unit.text
                    ));
                }
            }
            off += t.n_residuals();
        }
        out
    }
}
