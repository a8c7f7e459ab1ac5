//! Continuous representations of an integrated segment, for output on any
//! grid and for locating events inside a step.

use nalgebra::DVector;
use ode_solvers::continuous_output_model::ContinuousOutputModel;

/// A solution piece between two events, with the modes that held on it.
#[derive(Clone, Debug)]
pub struct Segment {
    pub t_start: f64,
    pub t_end: f64,
    pub dense: Dense,
    pub modes: crate::eval::Modes,
}

#[derive(Clone, Debug)]
pub enum Dense {
    /// Dopri5's own 4th-order continuous extension.
    Dopri(ContinuousOutputModel<f64, DVector<f64>>),
    /// Fixed-step RK4: cubic Hermite between steps from states and slopes.
    Hermite {
        t: Vec<f64>,
        y: Vec<Vec<f64>>,
        f: Vec<Vec<f64>>,
    },
    /// An implicit solver's own interpolant, step by step (see `Steps`).
    Steps(Steps),
    /// A single point (zero-length segment).
    Point(Vec<f64>),
}

/// Points of an interpolating polynomial on each step.
pub const NODES: usize = 6;

/// A solver's continuous extension kept as its values at `NODES` equally
/// spaced points of each step: BDF's interpolant is a polynomial of degree
/// at most its order (at most 5), so these values give it back exactly,
/// without keeping the solver alive.
#[derive(Clone, Debug, Default)]
pub struct Steps {
    /// Step boundaries, increasing: step k spans t[k]..t[k + 1].
    pub t: Vec<f64>,
    /// Per step, `NODES` states (the first at t[k], the last at t[k + 1]).
    pub y: Vec<[Vec<f64>; NODES]>,
}

impl Steps {
    /// The node times of a step from a to b.
    pub fn nodes(a: f64, b: f64) -> [f64; NODES] {
        let mut n = [a; NODES];
        for (i, ni) in n.iter_mut().enumerate().skip(1) {
            *ni = a + (b - a) * i as f64 / (NODES - 1) as f64;
        }
        n[NODES - 1] = b;
        n
    }

    /// Adds the step ending at `t` (starting at the last end, or `t0`).
    pub fn push(&mut self, t0: f64, t: f64, values: [Vec<f64>; NODES]) {
        if self.t.is_empty() {
            self.t.push(t0);
        }
        self.t.push(t);
        self.y.push(values);
    }

    fn at(&self, t: f64, out: &mut Vec<f64>) {
        let Some(last) = self.y.len().checked_sub(1) else {
            return;
        };
        let k = self
            .t
            .partition_point(|&x| x <= t)
            .saturating_sub(1)
            .min(last);
        let (a, b) = (self.t[k], self.t[k + 1]);
        let ys = &self.y[k];
        // Lagrange form on the equally spaced nodes, in the step's own
        // coordinate s in [0, NODES - 1].
        let s = if b > a {
            ((t - a) / (b - a)).clamp(0.0, 1.0) * (NODES - 1) as f64
        } else {
            0.0
        };
        out.clear();
        out.resize(ys[0].len(), 0.0);
        for (i, yi) in ys.iter().enumerate() {
            let mut w = 1.0;
            for j in 0..NODES {
                if j != i {
                    w *= (s - j as f64) / (i as f64 - j as f64);
                }
            }
            for (o, v) in out.iter_mut().zip(yi) {
                *o += w * v;
            }
        }
    }
}

impl Dense {
    /// State at time t (clamped into the piece).
    pub fn at(&self, t: f64, out: &mut Vec<f64>) {
        match self {
            Dense::Dopri(m) => {
                let (lo, hi) = m.bounds();
                let tt = t.clamp(lo, hi);
                if let Some(v) = m.evaluate(tt) {
                    out.clear();
                    out.extend(v.iter());
                }
            }
            Dense::Hermite { t: ts, y, f } => {
                let k = match ts.partition_point(|&x| x <= t) {
                    0 => 0,
                    p if p >= ts.len() => ts.len().saturating_sub(2),
                    p => p - 1,
                };
                if ts.len() < 2 {
                    out.clone_from(&y[0]);
                    return;
                }
                let (t0, t1) = (ts[k], ts[k + 1]);
                let h = t1 - t0;
                let s = ((t - t0) / h).clamp(0.0, 1.0);
                let h00 = 2.0 * s * s * s - 3.0 * s * s + 1.0;
                let h10 = s * s * s - 2.0 * s * s + s;
                let h01 = -2.0 * s * s * s + 3.0 * s * s;
                let h11 = s * s * s - s * s;
                out.clear();
                for i in 0..y[k].len() {
                    out.push(
                        h00 * y[k][i]
                            + h10 * h * f[k][i]
                            + h01 * y[k + 1][i]
                            + h11 * h * f[k + 1][i],
                    );
                }
            }
            Dense::Steps(s) => s.at(t, out),
            Dense::Point(p) => out.clone_from(p),
        }
    }
}
