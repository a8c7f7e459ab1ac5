//! Levenberg-Marquardt on a residual vector, with box bounds.
//!
//! Written here because no maintained crate does *bounded* LM: the
//! `levenberg-marquardt` crate (a MINPACK port) and argmin's Gauss-Newton
//! are unconstrained, and a sine or logistic reparametrisation would flatten
//! the cost at the bounds, where passive parameters of the elbow often sit
//! (k_lim near 0). This is the projected variant: parameters at a bound
//! whose gradient points out of the box are held, the damped normal
//! equations (Marquardt's diagonal scaling, Nielsen's damping update) are
//! solved for the others, and the step is clipped to the box; the gain
//! ratio uses the clipped step.

use nalgebra::{DMatrix, DVector};

#[derive(Clone, Debug)]
pub struct LmOptions {
    pub max_iter: usize,
    /// Stop when an accepted step lowers the cost by less than this
    /// fraction.
    pub ftol: f64,
    /// Stop when the scaled step is below this.
    pub xtol: f64,
}

impl Default for LmOptions {
    fn default() -> LmOptions {
        LmOptions {
            max_iter: 100,
            ftol: 1e-10,
            xtol: 1e-9,
        }
    }
}

#[derive(Clone, Debug)]
pub struct LmResult {
    pub x: Vec<f64>,
    /// 0.5 |r|^2 at x.
    pub cost: f64,
    pub iterations: usize,
    pub residual_evals: usize,
    pub jacobian_evals: usize,
    pub converged: bool,
    pub reason: String,
}

fn cost_of(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

/// Residuals at a point (None where they cannot be evaluated).
pub type ResidualFn<'a> = dyn Fn(&[f64]) -> Option<Vec<f64>> + Sync + 'a;
/// Jacobian at a point, given the residuals there.
pub type JacobianFn<'a> = dyn Fn(&[f64], &[f64]) -> Option<DMatrix<f64>> + Sync + 'a;

/// Minimises 0.5 |f(x)|^2 over lower <= x <= upper from x0. `f` returns
/// None where it cannot be evaluated (a failed simulation): such points
/// are rejected like a step that raises the cost. `jac(x, r)` returns the
/// Jacobian of f at x (r = f(x)). `scale` is each variable's typical size.
pub fn minimize(
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    scale: &[f64],
    f: &ResidualFn,
    jac: &JacobianFn,
    opts: &LmOptions,
) -> Option<LmResult> {
    let p = x0.len();
    let clamp = |x: &mut [f64]| {
        for i in 0..p {
            x[i] = x[i].clamp(lower[i], upper[i]);
        }
    };
    let mut x = x0.to_vec();
    clamp(&mut x);
    let mut r = f(&x)?;
    let mut cost = cost_of(&r);
    let mut res = LmResult {
        x: x.clone(),
        cost,
        iterations: 0,
        residual_evals: 1,
        jacobian_evals: 0,
        converged: false,
        reason: String::new(),
    };
    if p == 0 {
        res.converged = true;
        res.reason = "nothing to estimate".into();
        return Some(res);
    }
    let mut lambda = -1.0;
    let mut nu = 2.0;
    let mut need_jac = true;
    let mut j = DMatrix::zeros(r.len(), p);
    let mut small_steps = 0;
    for it in 0..opts.max_iter {
        res.iterations = it + 1;
        if need_jac {
            match jac(&x, &r) {
                Some(m) => j = m,
                None => {
                    res.reason = "the Jacobian could not be evaluated".into();
                    break;
                }
            }
            res.jacobian_evals += 1;
            need_jac = false;
        }
        let rv = DVector::from_column_slice(&r);
        let g = j.tr_mul(&rv);
        let a = j.tr_mul(&j);
        let free = free_variables(&x, &g, (lower, upper), scale);
        let pg: f64 = free
            .iter()
            .map(|&i| (g[i] * scale[i]).abs())
            .fold(0.0, f64::max);
        if free.is_empty() || pg <= 1e-14 * (cost + 1e-300).sqrt().max(1e-300) {
            res.converged = true;
            res.reason = "projected gradient is zero".into();
            break;
        }
        if lambda < 0.0 {
            // Dimensionless: the damping is lambda times the diagonal.
            lambda = 1e-3;
        }
        let mut accepted = false;
        for _ in 0..30 {
            let Some(step) = damped_step(&a, &g, &free, lambda, scale) else {
                lambda *= nu;
                nu *= 2.0;
                continue;
            };
            let mut xn = x.clone();
            for (ai, &i) in free.iter().enumerate() {
                xn[i] += step[ai];
            }
            clamp(&mut xn);
            let dx = DVector::from_iterator(p, (0..p).map(|i| xn[i] - x[i]));
            let snorm = (0..p)
                .map(|i| (dx[i] / scale[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            let pred = -(g.dot(&dx) + 0.5 * dx.dot(&(&a * &dx)));
            let rn = f(&xn);
            res.residual_evals += 1;
            let cn = rn.as_ref().map(|v| cost_of(v)).unwrap_or(f64::INFINITY);
            let rho = if pred > 0.0 { (cost - cn) / pred } else { -1.0 };
            if cn.is_finite() && cn < cost && rho > 0.0 {
                let rel = (cost - cn) / cost.max(1e-300);
                x = xn;
                r = rn.unwrap_or_default();
                cost = cn;
                lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                need_jac = true;
                accepted = true;
                if rel < opts.ftol || snorm < opts.xtol {
                    small_steps += 1;
                } else {
                    small_steps = 0;
                }
                break;
            }
            if snorm < opts.xtol * 1e-3 {
                break;
            }
            lambda *= nu;
            nu *= 2.0;
        }
        if !accepted {
            res.converged = true;
            res.reason = "no step lowers the cost (local minimum)".into();
            break;
        }
        if small_steps >= 2 {
            res.converged = true;
            res.reason = "the cost no longer changes".into();
            break;
        }
    }
    if res.reason.is_empty() {
        res.reason = format!("stopped after {} iterations", opts.max_iter);
    }
    res.x = x;
    res.cost = cost;
    Some(res)
}

/// The variables a step may move: all but those held at a bound with the
/// descent direction (-g) pointing out of the box.
fn free_variables(
    x: &[f64],
    g: &DVector<f64>,
    (lower, upper): (&[f64], &[f64]),
    scale: &[f64],
) -> Vec<usize> {
    let at_lo = |i: usize| x[i] <= lower[i] + 1e-12 * scale[i];
    let at_hi = |i: usize| x[i] >= upper[i] - 1e-12 * scale[i];
    (0..x.len())
        .filter(|&i| !((at_lo(i) && g[i] > 0.0) || (at_hi(i) && g[i] < 0.0)))
        .collect()
}

/// The Levenberg-Marquardt step of the free variables: (A + lambda D) s =
/// -g, with D A's diagonal (floored by the variables' scale, so that it is
/// dimensionless); None when the system is singular.
fn damped_step(
    a: &DMatrix<f64>,
    g: &DVector<f64>,
    free: &[usize],
    lambda: f64,
    scale: &[f64],
) -> Option<DVector<f64>> {
    let nf = free.len();
    let mut m = DMatrix::zeros(nf, nf);
    let mut b = DVector::zeros(nf);
    for (ai, &i) in free.iter().enumerate() {
        for (bi, &k) in free.iter().enumerate() {
            m[(ai, bi)] = a[(i, k)];
        }
        let d = a[(i, i)].max(1e-12 / (scale[i] * scale[i]));
        m[(ai, ai)] += lambda * d;
        b[ai] = -g[i];
    }
    match m.clone().cholesky() {
        Some(ch) => Some(ch.solve(&b)),
        None => m.lu().solve(&b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rosenbrock_residuals_with_bound() {
        // r = (10 (y - x^2), 1 - x): minimum at (1, 1); with x <= 0.5 the
        // constrained minimum is at x = 0.5, y = 0.25.
        let f = |x: &[f64]| Some(vec![10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]]);
        let jac = |x: &[f64], _r: &[f64]| {
            Some(DMatrix::from_row_slice(
                2,
                2,
                &[-20.0 * x[0], 10.0, -1.0, 0.0],
            ))
        };
        let o = LmOptions::default();
        let r = minimize(
            &[-1.2, 1.0],
            &[-5.0, -5.0],
            &[5.0, 5.0],
            &[1.0, 1.0],
            &f,
            &jac,
            &o,
        )
        .unwrap();
        assert!(
            (r.x[0] - 1.0).abs() < 1e-6 && (r.x[1] - 1.0).abs() < 1e-6,
            "{r:?}"
        );
        let r = minimize(
            &[-1.2, 1.0],
            &[-5.0, -5.0],
            &[0.5, 5.0],
            &[1.0, 1.0],
            &f,
            &jac,
            &o,
        )
        .unwrap();
        assert!(
            (r.x[0] - 0.5).abs() < 1e-9 && (r.x[1] - 0.25).abs() < 1e-6,
            "{r:?}"
        );
    }
}
