//! A simulation from the start state sampled on an output grid, with the
//! check that the coordinates stayed inside the ranges the geometry was
//! checked over (what `msk simulate` prints, and what the FMU tests compare
//! an FMU's run with).

use super::{Inputs, Method, Stats, Stepper};
use crate::diag::Result;
use crate::eval::Evaluator;
use crate::ir::Model;
use crate::units::Dim;

/// A finished simulation sampled on a grid.
pub struct GridRun {
    pub times: Vec<f64>,
    /// One row per time, one column per requested name.
    pub rows: Vec<Vec<f64>>,
    /// Coordinates that left their declared range.
    pub warnings: Vec<String>,
    pub stats: Stats,
}

/// Simulates `model` from its start state over [0, t_end] and samples
/// `names` every `dt`.
pub fn run_on_grid(
    model: &Model,
    method: Method,
    t_end: f64,
    dt: f64,
    names: &[String],
) -> Result<GridRun> {
    let ev = Evaluator::new(model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, method)?;
    st.advance_to(t_end)?;
    let times = super::grid(0.0, t_end, dt);
    let sol = st.solution();
    let rows = sol.sample(&times, names)?;
    let warnings = range_excursions(model, &sol, t_end, dt);
    Ok(GridRun {
        times,
        rows,
        warnings,
        stats: st.stats,
    })
}

/// Geometry was checked over the declared ranges only: scans the dense
/// solution (not just the output grid) for an excursion.
fn range_excursions(model: &Model, sol: &super::Solution, t_end: f64, dt: f64) -> Vec<String> {
    let mut warnings = Vec::new();
    let mut x = Vec::new();
    let scan = super::grid(0.0, t_end, dt.min(1e-3));
    for (i, &(lo, hi)) in model
        .ranges
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().map(|r| (i, r)))
    {
        let angle = model.states[i].unit.dim == Dim::ANGLE;
        let show = |v: f64| {
            if angle {
                format!("{:.1} deg", v.to_degrees())
            } else {
                format!("{v:.4} m")
            }
        };
        let mut first: Option<f64> = None;
        let (mut qmin, mut qmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for &t in &scan {
            sol.state_at(t, &mut x);
            let q = x[i];
            qmin = qmin.min(q);
            qmax = qmax.max(q);
            if first.is_none() && (q < lo - 1e-9 || q > hi + 1e-9) {
                first = Some(t);
            }
        }
        if let Some(t) = first {
            warnings.push(format!(
                "`{}` left its declared range [{}, {}] at t = {t:.3} s (it spans {} to {}); the geometry was only checked inside the range",
                model.states[i].name,
                show(lo),
                show(hi),
                show(qmin),
                show(qmax)
            ));
        }
    }
    warnings
}
