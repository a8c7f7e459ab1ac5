//! Muscles in isolation (docs/physics.md section 5): step responses of the
//! modified and classical Hill models against their analytic solutions.

mod common;

use common::*;
use msk::eval::Evaluator;
use nalgebra::{Matrix3, Vector3};

const G: f64 = 9.81;
const STEP_AT: f64 = 0.1;
const U: f64 = 5.0;

#[test]
fn modified_hill_step_response_is_the_damped_oscillator() {
    let c = load("hill_modified.msk", None, Some("step"), &[]);
    let (m, k, b, x0) = (2.0f64, 200.0f64, 20.0f64, 0.3f64);
    let x_eq = x0 + m * G / k;
    let w = (k / m).sqrt();
    let zeta = b / (2.0 * (k * m).sqrt());
    let wd = w * (1.0 - zeta * zeta).sqrt();
    let analytic = |t: f64| {
        if t <= STEP_AT {
            return x_eq;
        }
        let s = t - STEP_AT;
        let xi = -U / k
            * (1.0
                - (-zeta * w * s).exp()
                    * ((wd * s).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * s).sin()));
        x_eq + xi
    };
    let times: Vec<f64> = (0..=400).map(|i| i as f64 * 0.005).collect();
    let r = run(&c, dopri(1e-11), 2.0, &times, &["x", "muscle.force"]);
    for (i, t) in times.iter().enumerate() {
        assert!(
            (r[i][0] - analytic(*t)).abs() < 1e-9,
            "t = {t}: {} vs {}",
            r[i][0],
            analytic(*t)
        );
        assert!(r[i][1] > 0.0, "the muscle stays in tension");
    }
    // The step is located exactly: the response starts at 0.1 s, not at an output sample.
    let near = run(&c, dopri(1e-11), 0.2, &[0.1 + 1e-4], &["x"]);
    assert!((near[0][0] - analytic(0.1 + 1e-4)).abs() < 1e-12);
}

/// The classical Hill muscle holding the mass, derived here from the element
/// laws: states (x, x', x_c), x_c the length of the damper/CE branch.
///   m x'' = m g - F,  F = k_s (x - x_c - l_s0) + k_p (x - x0)
///   b x_c' = k_s (x - x_c - l_s0) - u
fn classical_linear(m: f64, kp: f64, ks: f64, b: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let a = Matrix3::new(
        0.0,
        1.0,
        0.0,
        -(ks + kp) / m,
        0.0,
        ks / m,
        ks / b,
        0.0,
        -ks / b,
    );
    let bu = Vector3::new(0.0, 0.0, -1.0 / b);
    (a, bu)
}

#[test]
fn classical_hill_step_response_is_the_third_order_solution() {
    let c = load("hill_classical.msk", None, Some("step"), &[]);
    let (m, kp, ks, b, x0, ls0) = (2.0, 200.0, 2000.0, 20.0, 0.3, 0.05);
    let x_eq = x0 + m * G / kp;
    let xc_eq = x_eq - ls0;
    let (a, bu) = classical_linear(m, kp, ks, b);
    let ainv = a.try_inverse().expect("invertible");
    let analytic = |t: f64| -> Vector3<f64> {
        let eq = Vector3::new(x_eq, 0.0, xc_eq);
        if t <= STEP_AT {
            return eq;
        }
        let s = t - STEP_AT;
        let e = (a * s).exp();
        eq + ainv * (e - Matrix3::identity()) * bu * U
    };
    let times: Vec<f64> = (0..=400).map(|i| i as f64 * 0.005).collect();
    let r = run(
        &c,
        dopri(1e-11),
        2.0,
        &times,
        &["x", "x_dot", "muscle.force"],
    );
    for (i, t) in times.iter().enumerate() {
        let want = analytic(*t);
        assert!(
            (r[i][0] - want[0]).abs() < 1e-9,
            "t = {t}: x {} vs {}",
            r[i][0],
            want[0]
        );
        assert!(
            (r[i][1] - want[1]).abs() < 1e-8,
            "t = {t}: x' {} vs {}",
            r[i][1],
            want[1]
        );
        // F = k_s (x - x_c - l_s0) + k_p (x - x0)
        let f = ks * (want[0] - want[2] - ls0) + kp * (want[0] - x0);
        assert!(
            (r[i][2] - f).abs() < 1e-6,
            "t = {t}: force {} vs {f}",
            r[i][2]
        );
    }
    // The compiled Jacobian at rest is this A.
    let ev = Evaluator::new(c.model.clone());
    let mut ws = ev.workspace();
    let x = [x_eq, 0.0, xc_eq];
    let modes = modes_at(&ev, &x, &[0.0]);
    for j in 0..3 {
        let h = 1e-7;
        let mut xp = x;
        let mut xm = x;
        xp[j] += h;
        xm[j] -= h;
        let (mut fp, mut fm) = ([0.0; 3], [0.0; 3]);
        ev.derivative(&mut ws, 0.0, &xp, &[0.0], &modes, &mut fp);
        ev.derivative(&mut ws, 0.0, &xm, &[0.0], &modes, &mut fm);
        for i in 0..3 {
            let d = (fp[i] - fm[i]) / (2.0 * h);
            assert!(
                (d - a[(i, j)]).abs() < 1e-5 * (1.0 + a[(i, j)].abs()),
                "A[{i},{j}] = {d} vs {}",
                a[(i, j)]
            );
        }
    }
}

#[test]
fn classical_hill_is_stable_and_the_thesis_sign_of_b_is_not() {
    let (a, _) = classical_linear(2.0, 200.0, 2000.0, 20.0);
    for e in a.complex_eigenvalues().iter() {
        assert!(
            e.re < 0.0,
            "eigenvalue {e} of a passive muscle must be stable"
        );
    }
    // docs/physics.md: thesis Eqn 4.54 equals this model with b -> -b, which has
    // an eigenvalue at +88.9 for these values.
    let (wrong, _) = classical_linear(2.0, 200.0, 2000.0, -20.0);
    let max_re = wrong
        .complex_eigenvalues()
        .iter()
        .map(|e| e.re)
        .fold(f64::NEG_INFINITY, f64::max);
    assert!((max_re - 88.9).abs() < 0.05, "largest real part {max_re}");
}

#[test]
fn a_muscle_pulled_past_its_rest_length_goes_slack_and_pushes_nothing() {
    // Lift the block above the muscle's rest length: the path is shorter
    // than rest, so the spring would push; a muscle only pulls.
    let c = load("hill_modified.msk", None, None, &["x=0.2m"]);
    let r = run(&c, dopri(1e-10), 0.05, &[0.0, 0.01], &["muscle.force", "x"]);
    assert_eq!(r[0][0], 0.0);
    // Free fall while slack: x = 0.2 + g t^2 / 2.
    assert!((r[1][1] - (0.2 + 0.5 * G * 0.01f64.powi(2))).abs() < 1e-10);
}
