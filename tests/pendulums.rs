//! Pendulum and multi-segment chain physics (docs/physics.md sections 1 and 2).

mod common;
mod reference;

use common::*;
use msk::eval::Evaluator;
use msk::sim::{Inputs, Stepper};

/// Time of the first maximum of theta after t = 0 (one period for a release
/// at rest), from the dense solution: theta_dot crossing + to -.
fn first_period(c: &msk::compile::Compiled, rtol: f64) -> f64 {
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, dopri(rtol)).unwrap();
    st.advance_to(3.0).unwrap();
    let sol = st.solution();
    let mut x = Vec::new();
    let v = |t: f64, x: &mut Vec<f64>| {
        sol.state_at(t, x);
        x[1]
    };
    let h = 1e-3;
    let mut t = 0.05;
    let mut seen_min = false;
    let mut prev = v(t, &mut x);
    loop {
        let tn = t + h;
        let cur = v(tn, &mut x);
        if !seen_min && prev < 0.0 && cur >= 0.0 {
            seen_min = true;
        } else if seen_min && prev > 0.0 && cur <= 0.0 {
            let (mut a, mut b) = (t, tn);
            for _ in 0..80 {
                let m = 0.5 * (a + b);
                if v(m, &mut x) > 0.0 { a = m } else { b = m }
            }
            return 0.5 * (a + b);
        }
        prev = cur;
        t = tn;
        assert!(t < 3.0, "no period found");
    }
}

fn exact_period(theta0: f64) -> f64 {
    let (m, g, l, i): (f64, f64, f64, f64) = (0.136, 9.81, 0.125, 2.955e-3);
    4.0 * ellip_k((theta0 / 2.0).sin()) / (m * g * l / i).sqrt()
}

#[test]
fn pendulum_first_period_frequency_is_the_elliptic_value() {
    let c = load("pendulum.msk", None, None, &[]);
    let f = 1.0 / first_period(&c, 1e-10);
    // docs/physics.md quotes 1.1538 Hz; the elliptic value itself is 1.15372 Hz
    // (Table 4.1's I_pivot = 2.955e-3 kg m^2, g = 9.81 m/s^2).
    assert!((f - 1.1538).abs() < 1e-4, "frequency {f} Hz");
    let exact = 1.0 / exact_period(0.75);
    assert!((f - exact).abs() / exact < 1e-6, "{f} vs exact {exact}");
}

#[test]
fn pendulum_period_follows_the_exact_amplitude_dependence() {
    for &a in &[0.1, 0.5, 1.0, 1.5, 2.0, 2.5] {
        let set = format!("theta={a}rad");
        let c = load("pendulum.msk", None, None, &[&set]);
        let t = first_period(&c, 1e-10);
        let e = exact_period(a);
        assert!(
            (t - e).abs() / e < 1e-4,
            "amplitude {a}: period {t} vs exact {e}"
        );
    }
}

#[test]
fn undamped_pendulum_conserves_energy() {
    let c = load("pendulum.msk", None, None, &[]);
    let times: Vec<f64> = (0..=100).map(|k| k as f64 * 0.1).collect();
    let e = run(&c, dopri(1e-10), 10.0, &times, &["energy.total"]);
    let e0 = e[0][0];
    let drift = e
        .iter()
        .map(|r| ((r[0] - e0) / e0).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-8, "relative energy drift {drift}");
}

#[test]
fn double_pendulum_conserves_energy_over_10_s() {
    let c = load("double_pendulum.msk", None, None, &[]);
    let times: Vec<f64> = (0..=1000).map(|k| k as f64 * 0.01).collect();
    let e = run(
        &c,
        dopri(1e-10),
        10.0,
        &times,
        &["energy.total", "energy.kinetic"],
    );
    let e0 = e[0][0];
    let drift = e
        .iter()
        .map(|r| ((r[0] - e0) / e0).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-8, "relative energy drift {drift}");
    // It really moves: kinetic energy reaches a good fraction of |E|.
    let kmax = e.iter().map(|r| r[1]).fold(0.0, f64::max);
    assert!(kmax > 0.1 * e0.abs());
}

/// docs/physics.md section 2 written out by hand (tests/reference),
/// independent of the compiler.
fn double_pendulum_rhs(x: &[f64], dx: &mut [f64]) {
    let mut d = [0.0; 4];
    reference::DoublePendulum::default().rhs(&[x[0], x[1], x[2], x[3]], &mut d);
    dx.copy_from_slice(&d);
}

#[test]
fn double_pendulum_matches_an_independent_implementation() {
    let c = load("double_pendulum.msk", None, None, &[]);
    let h = 1e-5;
    let reference = rk4(
        double_pendulum_rhs,
        &[-0.53, std::f64::consts::PI, 0.0, 0.0],
        h,
        100_000,
    );
    let times: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
    let sim = run(&c, dopri(1e-12), 1.0, &times, &["theta_a", "theta_b"]);
    for (k, row) in sim.iter().enumerate() {
        let r = &reference[k * 1000];
        assert!(
            (row[0] - r[0]).abs() < 1e-6 && (row[1] - r[1]).abs() < 1e-6,
            "t = {}: {row:?} vs {r:?}",
            times[k]
        );
    }
    // The compiled mass matrix itself equals docs/physics.md's M(q) at a state.
    let ev = Evaluator::new(c.model.clone());
    let mut ws = ev.workspace();
    let x = [0.3, -1.1, 0.7, 2.0];
    let mut dx = [0.0; 4];
    let modes = modes_at(&ev, &x, &[]);
    ev.derivative(&mut ws, 0.0, &x, &[], &modes, &mut dx);
    let mut want = [0.0; 4];
    double_pendulum_rhs(&x, &mut want);
    for i in 0..4 {
        assert!(
            (dx[i] - want[i]).abs() < 1e-12 * (1.0 + want[i].abs()),
            "{dx:?} vs {want:?}"
        );
    }
}

const CHAIN3: &str = r#"
model chain3 "three bars in a chain"
gravity 9.81 m/s^2 down
param m = 0.139 kg
segment ground fixed
segment s1 { mass m  com 0.125 m  inertia bar(length = 0.27 m, width = 0.019 m) about com }
segment s2 { mass 0.2 kg  com (0.1 m, 0.01 m)  inertia rod(length = 0.2 m) about com  load 0.05 kg at 0.2 m }
segment s3 { mass 0.1 kg  com 0.08 m  inertia 9e-4 kg m^2 about joint }
joint j1 hinge ground -> s1 { coordinate q1 start 1.2 rad }
joint j2 hinge s1 -> s2 at 0.25 m { coordinate q2 start -0.4 rad }
joint j3 hinge s2 -> s3 at (0.2 m, 0.02 m) { coordinate q3 absolute start 2.0 rad velocity 1 rad/s }
"#;

#[test]
fn three_segment_chain_conserves_energy() {
    let c = from_text(CHAIN3, &[]);
    assert_eq!(c.model.dynamics.dof, 3);
    let times: Vec<f64> = (0..=500).map(|k| k as f64 * 0.01).collect();
    let e = run(&c, dopri(1e-10), 5.0, &times, &["energy.total"]);
    let e0 = e[0][0];
    let scale = e.iter().map(|r| r[0].abs()).fold(0.0, f64::max);
    let drift = e.iter().map(|r| (r[0] - e0).abs()).fold(0.0, f64::max) / scale;
    assert!(drift < 1e-8, "relative energy drift {drift}");
}

#[test]
fn results_do_not_depend_on_the_output_grid() {
    let c = load("elbow.msk", None, Some("exp1"), &[]);
    let fine: Vec<f64> = (0..=400).map(|k| k as f64 * 0.005).collect();
    let odd: Vec<f64> = (0..=162).map(|k| k as f64 * 0.0123).collect();
    let a = run(&c, dopri(1e-9), 2.0, &fine, &["theta"]);
    let b = run(&c, dopri(1e-9), 2.0, &odd, &["theta"]);
    // Compare where the grids meet (t = 0 and t = 1.23 * k / 0.005 ...).
    for (i, t) in odd.iter().enumerate() {
        let j = (t / 0.005).round() as usize;
        if ((j as f64) * 0.005 - t).abs() < 1e-12 {
            assert_eq!(a[j][0], b[i][0], "t = {t}");
        }
    }
}

/// A hinge chain of `n` bars, generated (the compiler must derive any length).
fn chain(n: usize) -> String {
    let mut s = String::from(
        "model chain \"generated chain\"\ngravity 9.81 m/s^2 down\nsegment ground fixed\n",
    );
    for i in 1..=n {
        s += &format!(
            "segment s{i} {{ mass 0.1 kg  com 0.1 m  inertia bar(length = 0.2 m, width = 0.02 m) about com }}\n"
        );
    }
    for i in 1..=n {
        let parent = if i == 1 {
            "ground".to_string()
        } else {
            format!("s{}", i - 1)
        };
        let at = if i == 1 { "" } else { " at 0.2 m" };
        s += &format!(
            "joint j{i} hinge {parent} -> s{i}{at} {{ coordinate q{i} start {:.2} rad }}\n",
            0.3 * i as f64
        );
    }
    s
}

#[test]
fn a_ten_segment_chain_conserves_energy() {
    let c = from_text(&chain(10), &[]);
    assert_eq!(c.model.dynamics.dof, 10);
    let times: Vec<f64> = (0..=100).map(|k| k as f64 * 0.01).collect();
    let e = run(
        &c,
        dopri(1e-10),
        1.0,
        &times,
        &["energy.total", "energy.kinetic"],
    );
    let scale = e.iter().map(|r| r[1]).fold(0.0, f64::max);
    assert!(scale > 0.1, "the chain moves");
    let drift = e.iter().map(|r| (r[0] - e[0][0]).abs()).fold(0.0, f64::max) / scale;
    assert!(drift < 1e-8, "energy drift {drift} of the kinetic scale");
}

#[test]
fn a_slider_on_a_swinging_arm_conserves_energy() {
    // A bead on a rod that swings: the Coriolis term of the slider matters.
    let text = r#"
model bead "a mass sliding along a swinging rod"
gravity 9.81 m/s^2 down
segment ground fixed
segment rod { mass 0.5 kg  com 0.2 m  inertia rod(length = 0.4 m) about com }
segment bead { mass 0.2 kg  com (0 m, 0.01 m)  inertia 1e-5 kg m^2 about com }
joint pivot hinge ground -> rod { coordinate phi start 1.0 rad  velocity 2 rad/s }
joint slide slider rod -> bead { coordinate s start 0.2 m  velocity -0.3 m/s  range 0.05 m .. 1 m  axis 0 deg }
"#;
    let c = from_text(text, &[]);
    let times: Vec<f64> = (0..=60).map(|k| k as f64 * 0.01).collect();
    let e = run(
        &c,
        dopri(1e-11),
        0.6,
        &times,
        &["energy.total", "energy.kinetic", "s"],
    );
    let scale = e.iter().map(|r| r[1]).fold(0.0, f64::max);
    let drift = e.iter().map(|r| (r[0] - e[0][0]).abs()).fold(0.0, f64::max) / scale;
    assert!(drift < 1e-8, "energy drift {drift}");
    assert!(
        e.iter().any(|r| (r[2] - 0.2).abs() > 0.05),
        "the bead slides"
    );
}
