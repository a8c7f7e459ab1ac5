//! Muscle paths must be continuous over the whole range: a jump in length
//! (a path snapping between an arc and a straight line) is an impulse in
//! force, and a jump in moment arm (a kink in the length) flips torques.
//!
//! Each coordinate is swept over its range from a few base points of the
//! others; an interval whose change disagrees with the moment arms at its
//! ends is bisected, and a change that does not shrink with the interval is
//! a discontinuity.

use super::Ctx;
use super::sanity::SampleTapes;
use crate::diag::Diagnostic;
use crate::ir::expr::NodeId;
use crate::units::Dim;

/// Halvings of a suspicious interval: a continuous change is then ~1e-15
/// of the interval's, far below the thresholds.
const BISECTIONS: usize = 50;

/// Where a sampled function jumps.
struct Jump {
    at: Vec<f64>,
    size: f64,
}

impl Ctx<'_> {
    pub(super) fn continuity(&mut self) {
        let n = self.mech.dof;
        if self.paths.is_empty() || n == 0 {
            return;
        }
        let paths = self.paths.clone();
        let roots: Vec<NodeId> = paths
            .iter()
            .flat_map(|p| std::iter::once(p.length).chain(p.arms.iter().copied()))
            .collect();
        let mut tapes = SampleTapes::new(self, &roots);
        let samples = self.samples();
        let stride = samples.len().div_ceil(6).max(1);
        let bases: Vec<Vec<f64>> = samples.into_iter().step_by(stride).collect();
        let points = if n == 1 { 361 } else { 121 };
        let mut reported = vec![false; paths.len()];
        for i in 0..n {
            for base in &bases {
                let sweep = self.sweep(&mut tapes, base, i, points);
                let mut root = 0;
                for (k, p) in paths.iter().enumerate() {
                    let stride = 1 + p.arms.len();
                    if !reported[k] {
                        reported[k] = self.report_jumps(&mut tapes, &sweep, i, root, k);
                    }
                    root += stride;
                }
            }
        }
    }

    /// Values of all roots along coordinate i, the others at `base`.
    fn sweep(
        &self,
        tapes: &mut SampleTapes,
        base: &[f64],
        i: usize,
        points: usize,
    ) -> Vec<(Vec<f64>, Vec<f64>)> {
        let (lo, hi) = self.ranges[i];
        (0..points)
            .map(|k| {
                let mut q = base.to_vec();
                q[i] = lo + (hi - lo) * k as f64 / (points - 1) as f64;
                let v = self.eval_at(tapes, &q);
                (q, v)
            })
            .collect()
    }

    /// Reports the first jump in length or moment arm of path k (whose
    /// length is root `root` and arm about coordinate i root `root + 1 + i`).
    fn report_jumps(
        &mut self,
        tapes: &mut SampleTapes,
        sweep: &[(Vec<f64>, Vec<f64>)],
        i: usize,
        root: usize,
        k: usize,
    ) -> bool {
        let arm = root + 1 + i;
        let scale = sweep
            .iter()
            .map(|(_, v)| v[arm].abs())
            .fold(0.0, f64::max)
            .max(1e-6);
        for w in sweep.windows(2) {
            let ((qa, va), (qb, vb)) = (&w[0], &w[1]);
            let h = qb[i] - qa[i];
            let predicted = -(va[arm] + vb[arm]) / 2.0 * h;
            let change = vb[root] - va[root];
            let length_odd = !((change - predicted).abs() <= 0.05 * scale * h.abs() + 1e-12);
            if length_odd && let Some(j) = self.bisect(tapes, qa, qb, i, root, 1e-9) {
                self.report_length_jump(k, i, j);
                return true;
            }
            let arm_odd = !((vb[arm] - va[arm]).abs() <= 0.05 * scale);
            if arm_odd && let Some(j) = self.bisect(tapes, qa, qb, i, arm, 1e-6 * scale) {
                self.report_arm_jump(k, i, j);
                return true;
            }
        }
        false
    }

    /// Halves [qa, qb] along coordinate i, keeping the half where root r
    /// changes most; a change above `tol` at the end is a jump.
    fn bisect(
        &self,
        tapes: &mut SampleTapes,
        qa: &[f64],
        qb: &[f64],
        i: usize,
        r: usize,
        tol: f64,
    ) -> Option<Jump> {
        let (mut a, mut b) = (qa.to_vec(), qb.to_vec());
        let mut va = self.eval_at(tapes, &a)[r];
        let mut vb = self.eval_at(tapes, &b)[r];
        for _ in 0..BISECTIONS {
            let mut m = a.clone();
            m[i] = 0.5 * (a[i] + b[i]);
            if m[i] == a[i] || m[i] == b[i] {
                break;
            }
            let vm = self.eval_at(tapes, &m)[r];
            if (vm - va).abs() >= (vb - vm).abs() {
                (b, vb) = (m, vm);
            } else {
                (a, va) = (m, vm);
            }
        }
        let size = vb - va;
        if size.abs() > tol || (va.is_finite() != vb.is_finite()) {
            Some(Jump { at: a, size })
        } else {
            None
        }
    }

    fn report_length_jump(&mut self, k: usize, i: usize, j: Jump) {
        let p = self.paths[k].clone();
        let at = self.show_coords(&j.at);
        let coord = self.coords[i].name.clone();
        self.push(
            Diagnostic::error(format!(
                "the length of `{}` jumps by {:.3} mm as `{coord}` moves (at {at})",
                p.muscle,
                j.size * 1e3
            ))
            .at(p.span)
            .help("the path snaps between wrapping a circle and a straight line: check the wrap direction (cw/ccw), split the wrap with a via point, or narrow the joint's `range`"),
        );
    }

    fn report_arm_jump(&mut self, k: usize, i: usize, j: Jump) {
        let p = self.paths[k].clone();
        let at = self.show_coords(&j.at);
        let coord = self.coords[i].name.clone();
        let shown = if self.coord_dim(i) == Dim::ANGLE {
            format!("{:.3} mm", j.size * 1e3)
        } else {
            format!("{:.4}", j.size)
        };
        self.push(
            Diagnostic::warning(format!(
                "the moment arm of `{}` about `{coord}` jumps by {shown} (at {at})",
                p.muscle
            ))
            .at(p.span)
            .help("the path has a kink there (a via point crossing another, or a segment of zero length): its torque changes abruptly"),
        );
    }
}
