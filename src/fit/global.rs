//! Global search: multi-start from earlier estimates, the thesis's seeds
//! and a space-filling design through the bounds, until the best
//! objective is reproduced by at least two independent starts.

use super::{Optimizer, Problem, SAME_OPTIMUM, Seeds, Start};
use crate::diag::{Error, Result};
use rayon::prelude::*;

/// The first primes: one Halton base per dimension (more dimensions reuse
/// them with a shift, which is still space-filling enough for starts).
const PRIMES: [u32; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];

/// The radical inverse of `k` in base `b` (the Halton sequence).
fn radical_inverse(mut k: u64, b: u32) -> f64 {
    let b = u64::from(b);
    let mut inv = 1.0 / b as f64;
    let mut out = 0.0;
    while k > 0 {
        out += (k % b) as f64 * inv;
        k /= b;
        inv /= b as f64;
    }
    out
}

/// How many starts reached the best objective (within `SAME_OPTIMUM`).
pub fn reproduced(starts: &[Start]) -> usize {
    let best = starts
        .iter()
        .map(|s| s.objective)
        .fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return 0;
    }
    starts
        .iter()
        .filter(|s| s.objective - best <= SAME_OPTIMUM * best.abs() + 1e-300)
        .count()
}

impl Problem {
    /// Points `from..from + count` of a Halton design through the bounds.
    /// Ranges that start at zero or above are spread as u^3 (their values
    /// span decades: a stiffness of 1 and of 500 N/m are both plausible);
    /// ranges through zero (offsets, tilts) linearly. Per-trial start
    /// states and unbounded parameters keep their guesses (the start states
    /// come from the data's first samples and their slope).
    pub fn design(&self, from: usize, count: usize) -> Vec<Vec<f64>> {
        let g = self.guesses();
        (from..from + count)
            .map(|k| {
                self.vars
                    .iter()
                    .enumerate()
                    .map(|(i, v)| {
                        let span = v.upper - v.lower;
                        if v.trial.is_some() || !span.is_finite() || self.is_start(i) {
                            return g[i];
                        }
                        let base = PRIMES[i % PRIMES.len()];
                        let u = radical_inverse((k + 1 + i / PRIMES.len()) as u64, base);
                        if v.lower >= 0.0 {
                            v.lower + span * u.powi(3)
                        } else {
                            v.lower + span * u
                        }
                    })
                    .collect()
            })
            .collect()
    }

    /// True when estimated quantity `i` is the start value of a state in
    /// every trial (its guess comes from the data).
    fn is_start(&self, i: usize) -> bool {
        let v = &self.vars[i];
        self.trials.iter().enumerate().all(|(k, t)| {
            let m = &t.ev.model;
            m.states
                .iter()
                .any(|s| m.dag.node(s.start) == crate::ir::expr::Node::Param(v.index[k] as u32))
        })
    }

    /// Multi-start in batches (each in parallel) until the best objective
    /// is found by two starts or `max_starts` ran.
    pub fn global_starts(
        &self,
        first: &[Vec<f64>],
        max_starts: usize,
        optimizer: Optimizer,
        max_iter: usize,
    ) -> Result<Vec<Start>> {
        let p = self.vars.len();
        if let Some(s) = first.iter().find(|s| s.len() != p) {
            return Err(Error::msg(format!(
                "a seed has {} values for {p} estimated parameters",
                s.len()
            )));
        }
        let mut batch = self.seeds(&Seeds::Global {
            first: first.to_vec(),
            max_starts,
        });
        // Design points in batches of one per core: starts run in parallel.
        let per_batch = rayon::current_num_threads().max(2);
        let mut next = 0;
        batch.extend(self.design(next, per_batch));
        next += per_batch;
        let mut starts: Vec<Start> = Vec::new();
        let mut tried = 0;
        loop {
            tried += batch.len();
            let found: Vec<Start> = batch
                .par_iter()
                .filter_map(|s| self.optimize_from(s, optimizer, max_iter))
                .collect();
            starts.extend(found);
            // Every start of the first batch failed (a trial that cannot
            // be simulated): more starts would fail the same way, slowly.
            if reproduced(&starts) >= 2 || tried >= max_starts.max(2) || starts.is_empty() {
                break;
            }
            batch = self.design(next, per_batch);
            next += per_batch;
        }
        Ok(starts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halton_points_fill_the_unit_interval() {
        let mut u: Vec<f64> = (1..33).map(|k| radical_inverse(k, 2)).collect();
        u.sort_by(f64::total_cmp);
        // Base 2: every 1/32 cell holds one point.
        for (i, v) in u.iter().enumerate() {
            assert!(*v >= i as f64 / 32.0 && *v < (i + 1) as f64 / 32.0, "{u:?}");
        }
    }

    #[test]
    fn reproduction_counts_starts_at_the_best_objective() {
        let s = |o: f64| Start {
            x0: vec![],
            x: vec![],
            objective: o,
            iterations: 1,
            converged: true,
            reason: String::new(),
        };
        assert_eq!(reproduced(&[s(1.0), s(1.0005), s(1.55)]), 2);
        assert_eq!(reproduced(&[s(1.0), s(1.55)]), 1);
        assert_eq!(reproduced(&[]), 0);
    }
}
