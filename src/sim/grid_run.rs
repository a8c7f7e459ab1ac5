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
    run_on_grid_with(model, method, t_end, dt, names, Inputs::Model)
}

/// [`run_on_grid`] with the inputs given (a measured table) instead of the
/// model's expressions.
pub fn run_on_grid_with(
    model: &Model,
    method: Method,
    t_end: f64,
    dt: f64,
    names: &[String],
    inputs: Inputs,
) -> Result<GridRun> {
    let ev = Evaluator::new(model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, inputs, method)?;
    let times = super::grid(0.0, t_end, dt);
    // Geometry was checked over the declared ranges only: scan the dense
    // solution (not just the output grid) for an excursion, piece by piece
    // as the simulator drops them (memory follows the output grid), at
    // 1 ms or finer, at most a million points in all.
    let ranged: Vec<(usize, (f64, f64))> = model
        .ranges
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.map(|r| (i, r)))
        .collect();
    let scan_dt = dt.min(1e-3).max(t_end / 1e6);
    let mut excursions: Vec<Excursion> = vec![Excursion::default(); ranged.len()];
    let mut x = Vec::new();
    let mut observe = |seg: &super::dense::Segment| {
        let k0 = (seg.t_start / scan_dt).ceil() as u64;
        let k1 = (seg.t_end / scan_dt).floor() as u64;
        for k in k0..=k1 {
            let t = k as f64 * scan_dt;
            seg.dense.at(t, &mut x);
            for (e, &(i, (lo, hi))) in excursions.iter_mut().zip(&ranged) {
                e.see(t, x[i], lo, hi);
            }
        }
    };
    let rows = st.run_sampled_observing(&times, names, &mut observe)?;
    let mut warnings = Vec::new();
    for (e, &(i, (lo, hi))) in excursions.iter().zip(&ranged) {
        let angle = model.states[i].unit.dim == Dim::ANGLE;
        let show = |v: f64| {
            if angle {
                format!("{:.1} deg", v.to_degrees())
            } else {
                format!("{v:.4} m")
            }
        };
        if let Some(t) = e.first {
            warnings.push(format!(
                "`{}` left its declared range [{}, {}] at t = {t:.3} s (it spans {} to {}); the geometry was only checked inside the range",
                model.states[i].name,
                show(lo),
                show(hi),
                show(e.min),
                show(e.max)
            ));
        }
    }
    Ok(GridRun {
        times,
        rows,
        warnings,
        stats: st.stats,
    })
}

/// Where a coordinate went relative to its declared range.
#[derive(Clone, Debug)]
struct Excursion {
    first: Option<f64>,
    min: f64,
    max: f64,
}

impl Default for Excursion {
    fn default() -> Excursion {
        Excursion {
            first: None,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

impl Excursion {
    fn see(&mut self, t: f64, q: f64, lo: f64, hi: f64) {
        self.min = self.min.min(q);
        self.max = self.max.max(q);
        if self.first.is_none_or(|f| t < f) && (q < lo - 1e-9 || q > hi + 1e-9) {
            self.first = Some(t);
        }
    }
}
