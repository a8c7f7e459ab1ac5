//! Small nonlinear least squares for `msk mvc` (force-length curves) and
//! `msk fes` (the one-parameter force scale): the project's one
//! Levenberg-Marquardt (`fit::lm`) with a forward-difference Jacobian, and
//! the covariance of the estimate from the Jacobian at the optimum.

use crate::diag::{Error, Result};
use crate::fit::lm::{self, LmOptions};
use nalgebra::DMatrix;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The result of a fit, in the parameters the residual function takes.
#[derive(Clone, Debug)]
pub struct Fit {
    pub x: Vec<f64>,
    /// Sum of squared residuals at the optimum.
    pub sse: f64,
    /// Number of residuals.
    pub n: usize,
    /// Covariance of x: s^2 (J^T J)^-1 with s^2 = sse / (n - p) when
    /// `scale_by_residual`, else (J^T J)^-1 (residuals already divided by
    /// their standard deviations). None when J^T J is singular.
    pub cov: Option<Vec<Vec<f64>>>,
    /// Evaluations of the residual function.
    pub evaluations: usize,
}

impl Fit {
    /// Standard deviation of parameter i (NaN when unknown).
    pub fn sd(&self, i: usize) -> f64 {
        self.cov
            .as_ref()
            .map(|c| c[i][i].max(0.0).sqrt())
            .unwrap_or(f64::NAN)
    }
}

/// The residuals at x, counted, and refused unless all are finite.
fn residuals(
    f: &(dyn Fn(&[f64]) -> Option<Vec<f64>> + Sync),
    x: &[f64],
    evaluations: &AtomicUsize,
) -> Option<Vec<f64>> {
    evaluations.fetch_add(1, Ordering::Relaxed);
    f(x).filter(|r| r.iter().all(|v| v.is_finite()))
}

/// Forward differences: the residuals are simulations without derivatives.
fn jacobian(f: &dyn Fn(&[f64]) -> Option<Vec<f64>>, x: &[f64], r0: &[f64]) -> Option<DMatrix<f64>> {
    let mut j = DMatrix::zeros(r0.len(), x.len());
    let mut x = x.to_vec();
    for k in 0..x.len() {
        let h = 1e-6 * (1.0 + x[k].abs());
        x[k] += h;
        let r = f(&x)?;
        x[k] -= h;
        if r.len() != r0.len() {
            return None;
        }
        for (i, (a, b)) in r.iter().zip(r0).enumerate() {
            j[(i, k)] = (a - b) / h;
        }
    }
    Some(j)
}

/// Minimises the sum of squares of `f(x)` from `x0` with the project's
/// Levenberg-Marquardt (`fit::lm`, unbounded here). `f` returns None where
/// it cannot be evaluated (the step is then refused).
pub fn minimize(
    f: &(dyn Fn(&[f64]) -> Option<Vec<f64>> + Sync),
    x0: &[f64],
    scale_by_residual: bool,
) -> Result<Fit> {
    let evaluations = AtomicUsize::new(0);
    let eval = |x: &[f64]| residuals(f, x, &evaluations);
    if eval(x0).is_none() {
        return Err(Error::msg(
            "least squares: the residuals cannot be evaluated at the start guess",
        ));
    }
    let m = x0.len();
    let lower = vec![f64::NEG_INFINITY; m];
    let upper = vec![f64::INFINITY; m];
    let scale: Vec<f64> = x0.iter().map(|v| v.abs().max(1.0)).collect();
    let opts = LmOptions {
        max_iter: 200,
        ..LmOptions::default()
    };
    let jac = |x: &[f64], r: &[f64]| jacobian(&eval, x, r);
    let lm = lm::minimize(x0, &lower, &upper, &scale, &eval, &jac, &opts)
        .ok_or_else(|| Error::msg("least squares: no finite residuals at the optimum"))?;
    let r = eval(&lm.x)
        .ok_or_else(|| Error::msg("least squares: no finite residuals at the optimum"))?;
    let sse: f64 = r.iter().map(|v| v * v).sum();
    let n = r.len();
    let cov = jacobian(&eval, &lm.x, &r).and_then(|j| {
        let inv = (j.transpose() * &j).try_inverse()?;
        let s2 = match (scale_by_residual, n > m) {
            (false, _) => 1.0,
            (true, true) => sse / (n - m) as f64,
            (true, false) => f64::NAN,
        };
        Some(
            (0..m)
                .map(|a| (0..m).map(|b| inv[(a, b)] * s2).collect())
                .collect(),
        )
    });
    Ok(Fit {
        x: lm.x,
        sse,
        n,
        cov,
        evaluations: evaluations.load(Ordering::Relaxed),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_line_and_its_uncertainty() {
        // y = 2 x + 1 with residuals +-0.1 alternating: exact slope and
        // intercept are known in closed form.
        let xs: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let ys: Vec<f64> = xs
            .iter()
            .enumerate()
            .map(|(i, x)| 2.0 * x + 1.0 + if i % 2 == 0 { 0.1 } else { -0.1 })
            .collect();
        let f = |p: &[f64]| -> Option<Vec<f64>> {
            Some(
                xs.iter()
                    .zip(&ys)
                    .map(|(x, y)| p[0] * x + p[1] - y)
                    .collect(),
            )
        };
        let fit = minimize(&f, &[0.0, 0.0], true).unwrap();
        // Ordinary least squares in closed form.
        let n = xs.len() as f64;
        let mx = xs.iter().sum::<f64>() / n;
        let my = ys.iter().sum::<f64>() / n;
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
        let slope = sxy / sxx;
        assert!((fit.x[0] - slope).abs() < 1e-6, "{:?}", fit.x);
        assert!((fit.x[1] - (my - slope * mx)).abs() < 1e-6);
        let s2 = fit.sse / (n - 2.0);
        assert!((fit.sd(0) - (s2 / sxx).sqrt()).abs() < 1e-6 * (s2 / sxx).sqrt().max(1.0));
    }
}
