//! Effects the language declares, each against an independent solution:
//! Coulomb stick-slip, soft limits, wrapping, compliant tendons,
//! activation dynamics, sensors, quadratic drag.

mod common;

use common::*;
use msk::eval::Evaluator;
use msk::sim::{Inputs, Stepper};
use nalgebra::{Matrix3, Vector3};

const G: f64 = 9.81;

/// A block hanging from a purely elastic muscle on a vertical slider.
fn block(extra_joint: &str, muscle_extra: &str, start: &str) -> String {
    format!(
        r#"
model block "a block hanging from a muscle"
param g = 9.81 m/s^2
gravity g down
param m = 2 kg
param k = 200 N/m
param x0 = 0.3 m
segment ceiling fixed
segment block {{ mass m  com 0 m }}
joint hang slider ceiling -> block {{
  coordinate x start {start}
  range 0.05 m .. 1 m
  {extra_joint}
}}
muscle muscle modified_hill {{
  path ceiling at 0 m -> block at 0 m
  rest x0
  spring k
  {muscle_extra}
}}
"#
    )
}

#[test]
fn coulomb_friction_loses_2mu_over_k_per_half_cycle_then_sticks() {
    let (m, k, mu) = (2.0f64, 200.0f64, 2.0f64);
    let x_eq = 0.3 + m * G / k;
    let c = from_text(&block("friction 2 N", "", "x0 + m * g / k + 0.055 m"), &[]);
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, dopri(1e-11)).unwrap();
    st.advance_to(3.0).unwrap();
    let w = (k / m).sqrt();
    let half = std::f64::consts::PI / w;
    let sol = st.solution();
    let mut x = Vec::new();
    // Turning points: 0.055 -> -0.035 -> 0.015 -> 0.005 (stuck, |k d| < mu).
    for (i, want) in [0.055, -0.035, 0.015, 0.005].iter().enumerate() {
        sol.state_at(i as f64 * half, &mut x);
        assert!(
            (x[0] - x_eq - want).abs() < 1e-8,
            "turning point {i}: {} vs {want}",
            x[0] - x_eq
        );
    }
    // It stays stuck, velocity exactly zero, with one "sticks" event.
    for t in [1.5, 2.0, 3.0] {
        sol.state_at(t, &mut x);
        assert_eq!(x[1], 0.0, "velocity at {t}");
        assert!((x[0] - x_eq - 0.005).abs() < 1e-8);
    }
    let sticks: Vec<_> = st
        .events
        .iter()
        .filter(|e| e.what.contains("sticks"))
        .collect();
    assert_eq!(sticks.len(), 1, "{:?}", st.events);
    assert!((sticks[0].t - 3.0 * half).abs() < 1e-8);
    assert!(mu / k > 0.005);
}

#[test]
fn a_static_load_below_the_friction_limit_never_moves() {
    // Displaced by 0.005 m: spring force 1 N < mu = 2 N.
    let c = from_text(&block("friction 2 N", "", "x0 + m * g / k + 0.005 m"), &[]);
    let r = run(&c, dopri(1e-10), 1.0, &[0.0, 0.5, 1.0], &["x", "x_dot"]);
    assert_eq!(r[0][0], r[2][0]);
    assert_eq!(r[2][1], 0.0);
}

#[test]
fn undamped_soft_limit_conserves_energy_across_entries() {
    let text = block(
        "limit above 0.42 m stiffness 2000 N/m",
        "",
        "x0 + m * g / k + 0.06 m",
    );
    let c = from_text(&text, &[]);
    let times: Vec<f64> = (0..=500).map(|i| i as f64 * 0.01).collect();
    let r = run(
        &c,
        dopri(1e-11),
        5.0,
        &times,
        &["energy.total", "hang.limit_torque"],
    );
    let e0 = r[0][0];
    let drift = r.iter().map(|row| (row[0] - e0).abs()).fold(0.0, f64::max) / e0.abs();
    assert!(drift < 1e-9, "relative energy drift {drift}");
    let inside = r.iter().filter(|row| row[1] != 0.0).count();
    assert!(
        inside > 20,
        "the block enters the limit ({inside} samples inside)"
    );
}

#[test]
fn limit_damping_when_entering_only_removes_energy_on_the_way_in() {
    let text = block(
        "limit above 0.42 m stiffness 2000 N/m damping 5 N s/m when entering",
        "",
        "x0 + m * g / k + 0.06 m",
    );
    let c = from_text(&text, &[]);
    let times: Vec<f64> = (0..=2000).map(|i| i as f64 * 0.001).collect();
    let r = run(
        &c,
        dopri(1e-11),
        2.0,
        &times,
        &["energy.total", "x_dot", "x"],
    );
    for w in r.windows(2) {
        assert!(w[1][0] <= w[0][0] + 1e-9, "energy must not grow");
        let moving_out = w[0][1] < 0.0 && w[1][1] < 0.0;
        let outside = w[0][2] < 0.42 && w[1][2] < 0.42;
        if moving_out || outside {
            assert!(
                (w[1][0] - w[0][0]).abs() < 1e-8,
                "no loss while leaving or outside: {} -> {}",
                w[0][0],
                w[1][0]
            );
        }
    }
    assert!(
        r.last().unwrap()[0] < r[0][0] - 1e-3,
        "energy is lost on entry"
    );
}

#[test]
fn wrapped_moment_arm_is_the_radius_and_free_one_the_line_distance() {
    let text = r#"
model wrap "a muscle wrapping a circle on the joint"
gravity 9.81 m/s^2 down
segment ground fixed
segment arm { mass 1 kg  com 0.2 m  inertia 0.02 kg m^2 about com }
joint elbow hinge ground -> arm { coordinate theta  range 0 deg .. 179 deg }
muscle m modified_hill {
  path ground at 0.2 m -> wrap elbow radius 0.03 m ccw -> arm at 0.15 m
  rest 0.1 m
  spring 100 N/m
}
"#;
    let c = from_text(text, &[]);
    let ev = Evaluator::new(c.model.clone());
    let mut ws = ev.workspace();
    let idx = |n: &str| c.model.quantities.iter().position(|q| q.name == n).unwrap();
    let (ia, il) = (idx("m.moment_arm"), idx("m.length"));
    let sw = c
        .model
        .switches
        .iter()
        .position(|s| s.name == "m.wrapped")
        .unwrap();
    let mut out = vec![0.0; ev.n_quantity_roots()];
    let r = 0.03;
    let mut saw = [false, false];
    let mut prev_len: Option<f64> = None;
    for i in 1..1790 {
        let th = (i as f64 * 0.1f64).to_radians();
        let x = [th, 0.0];
        let modes = modes_at(&ev, &x, &[]);
        ev.quantities(&mut ws, 0.0, &x, &[], &modes.switches, &mut out);
        // Independent geometry: P = (0, -0.2), Q = 0.15 (sin, -cos).
        let (px, py) = (0.0, -0.2);
        let (qx, qy) = (0.15 * th.sin(), -0.15 * th.cos());
        let (dx, dy) = (qx - px, qy - py);
        let len = (dx * dx + dy * dy).sqrt();
        let line = (px * qy - py * qx).abs() / len;
        // The segment cuts the circle when the line is closer than R and the
        // foot of the perpendicular from the centre lies between P and Q.
        let foot = -(px * dx + py * dy) / (len * len);
        let cuts = line < r && foot > 0.0 && foot < 1.0;
        let wrapped = modes.switches[sw];
        assert_eq!(
            wrapped, cuts,
            "theta {th}: wrapped {wrapped}, line distance {line}, foot {foot}"
        );
        saw[usize::from(wrapped)] = true;
        let arm = out[ia];
        let want = if wrapped { r } else { line };
        assert!(
            (arm.abs() - want).abs() < 1e-9,
            "theta {th}: moment arm {arm} vs {want}"
        );
        assert!(arm < 0.0, "lengthens with theta");
        if !wrapped {
            assert!((out[il] - len).abs() < 1e-12);
        }
        if let Some(p) = prev_len {
            assert!(
                (out[il] - p).abs() < 0.15 * 0.1f64.to_radians() + 1e-9,
                "length is continuous"
            );
        }
        prev_len = Some(out[il]);
    }
    assert!(saw[0] && saw[1], "both regimes were sampled");
}

#[test]
fn compliant_tendon_block_follows_the_linear_solution() {
    let (m, k, b, kt, lts, x0, u) = (2.0f64, 200.0f64, 20.0f64, 5000.0f64, 0.1f64, 0.3f64, 5.0f64);
    let y_eq = lts + x0 + m * G / k + m * G / kt;
    let text = block(
        "",
        "damper 20 N s/m\n  tendon compliant slack 0.1 m stiffness 5000 N/m\n  contractile input u",
        "0.1 m + x0 + m * g / k + m * g / 5000 N/m",
    );
    let text = text.replace("model block", "model tendon")
        + "experiment step { u = 5 N * step(t - 0.1 s) }\n";
    let c = match msk::compile::compile(
        &msk::diag::Source::new("t.msk", text),
        &msk::compile::Options {
            experiment: Some("step".into()),
            ..Default::default()
        },
    ) {
        Ok(c) => c,
        Err(e) => panic!("{}", e.render()),
    };
    // States (y, y', x_m):  m y'' = m g - kt (y - x_m - lts);  b x_m' = kt (y - x_m - lts) - k (x_m - x0) - u.
    let a = Matrix3::new(
        0.0,
        1.0,
        0.0,
        -kt / m,
        0.0,
        kt / m,
        kt / b,
        0.0,
        -(kt + k) / b,
    );
    let bu = Vector3::new(0.0, 0.0, -1.0 / b);
    let xm_eq = x0 + m * G / k;
    let ainv = a.try_inverse().unwrap();
    let times: Vec<f64> = (0..=200).map(|i| i as f64 * 0.005).collect();
    let r = run(
        &c,
        dopri(1e-11),
        1.0,
        &times,
        &["x", "muscle.muscle_length", "muscle.force"],
    );
    for (i, &t) in times.iter().enumerate() {
        let eq = Vector3::new(y_eq, 0.0, xm_eq);
        let want = if t <= 0.1 {
            eq
        } else {
            eq + ainv * ((a * (t - 0.1)).exp() - Matrix3::identity()) * bu * u
        };
        assert!(
            (r[i][0] - want[0]).abs() < 1e-9,
            "t {t}: y {} vs {}",
            r[i][0],
            want[0]
        );
        assert!(
            (r[i][1] - want[2]).abs() < 1e-9,
            "t {t}: x_m {} vs {}",
            r[i][1],
            want[2]
        );
        assert!((r[i][2] - kt * (want[0] - want[2] - lts)).abs() < 1e-5);
    }
}

#[test]
fn activation_dynamics_is_a_first_order_lag() {
    let text = block(
        "",
        "damper 20 N s/m\n  contractile input u activation 50 ms",
        "x0 + m * g / k",
    ) + "experiment step { u = 5 N * step(t - 0.1 s) }\n";
    let c = match msk::compile::compile(
        &msk::diag::Source::new("t.msk", text),
        &msk::compile::Options {
            experiment: Some("step".into()),
            ..Default::default()
        },
    ) {
        Ok(c) => c,
        Err(e) => panic!("{}", e.render()),
    };
    let times: Vec<f64> = (0..=100).map(|i| i as f64 * 0.005).collect();
    let r = run(&c, dopri(1e-11), 0.5, &times, &["muscle.activation"]);
    for (i, &t) in times.iter().enumerate() {
        let want = if t <= 0.1 {
            0.0
        } else {
            5.0 * (1.0 - (-(t - 0.1) / 0.05).exp())
        };
        assert!(
            (r[i][0] - want).abs() < 1e-9,
            "t {t}: {} vs {want}",
            r[i][0]
        );
    }
}

#[test]
fn sensor_offset_and_delay() {
    let text = std::fs::read_to_string(model("pendulum.msk"))
        .unwrap()
        .replace(
            "output theta, theta_dot, energy.total",
            "sensor theta_m = theta offset 2 deg delay 20 ms\noutput theta, theta_m",
        );
    let c = from_text(&text, &[]);
    let times: Vec<f64> = (0..=100).map(|i| i as f64 * 0.01).collect();
    let shifted: Vec<f64> = times.iter().map(|t| (t - 0.02f64).max(0.0)).collect();
    let a = run(&c, dopri(1e-10), 1.0, &times, &["theta_m"]);
    let b = run(&c, dopri(1e-10), 1.0, &shifted, &["theta"]);
    for i in 0..times.len() {
        assert!(
            (a[i][0] - (b[i][0] + 2f64.to_radians())).abs() < 1e-12,
            "t {}",
            times[i]
        );
    }
}

#[test]
fn quadratic_drag_torque_is_minus_c_omega_abs_omega() {
    let text = std::fs::read_to_string(model("pendulum.msk"))
        .unwrap()
        .replace("  com l_com\n", "  com l_com\n  drag 1e-3 kg m^2\n");
    let c = from_text(&text, &[]);
    let ev = Evaluator::new(c.model.clone());
    let mut ws = ev.workspace();
    for &(th, w) in &[(0.3, 2.0), (-1.0, -3.5), (2.0, 0.0), (0.1, -0.2)] {
        let x = [th, w];
        let modes = modes_at(&ev, &x, &[]);
        let mut dx = [0.0; 2];
        ev.derivative(&mut ws, 0.0, &x, &[], &modes, &mut dx);
        let want = (-0.136 * G * 0.125 * f64::sin(th) - 1e-3 * w * f64::abs(w)) / 2.955e-3;
        assert!(
            (dx[1] - want).abs() < 1e-12 * (1.0 + want.abs()),
            "{} vs {want}",
            dx[1]
        );
    }
}

/// Rest position of the block: x where `force(x)` (up, besides the
/// muscle spring) balances gravity, by bisection.
fn rest_of(extra_up: impl Fn(f64) -> f64) -> f64 {
    let (m, k, x0) = (2.0, 200.0, 0.3);
    let net = |x: f64| m * G - k * (x - x0) - extra_up(x);
    let (mut a, mut b) = (0.05, 1.0);
    for _ in 0..200 {
        let c = 0.5 * (a + b);
        if net(c) > 0.0 { a = c } else { b = c }
    }
    0.5 * (a + b)
}

/// Started at `x_rest`, the block stays there (a static equilibrium).
fn stays(text: &str, x_rest: f64) {
    let text = text.replace("START", &format!("{x_rest} m"));
    let c = from_text(&text, &[]);
    let r = run(&c, dopri(1e-11), 1.0, &[0.0, 0.5, 1.0], &["x", "x_dot"]);
    for row in &r {
        assert!((row[0] - x_rest).abs() < 1e-9, "{row:?} vs {x_rest}");
        assert!(row[1].abs() < 1e-8, "{row:?}");
    }
}

#[test]
fn constant_torque_spring_and_tone_move_the_rest_position() {
    // `torque F` pushes along the coordinate (down here, with gravity).
    stays(&block("torque 4 N", "", "START"), rest_of(|_| -4.0));
    // `spring K rest A`: another linear spring about A.
    stays(
        &block("spring 100 N/m rest 0.35 m", "", "START"),
        rest_of(|x| 100.0 * (x - 0.35)),
    );
    // `tone F`: the muscle pulls F more.
    stays(&block("", "tone 5 N", "START"), rest_of(|_| 5.0));
}

#[test]
fn exponential_passive_torque_balances_and_conserves_energy() {
    // Past 0.35 m: K (exp(C d) - 1) / C against the motion.
    let (kp, cp, at) = (300.0, 20.0, 0.35);
    let passive = format!("passive above {at} m stiffness {kp} N/m curvature {cp} m^-1");
    let up = |x: f64| {
        if x > at {
            kp * ((cp * (x - at)).exp() - 1.0) / cp
        } else {
            0.0
        }
    };
    let x_rest = rest_of(up);
    assert!(x_rest > at, "the rest lies past the passive position");
    stays(&block(&passive, "", "START"), x_rest);
    // Released above the position it swings into the passive region and
    // back without losing energy (the torque has a potential).
    let c = from_text(&block(&passive, "", "0.3 m"), &[]);
    let times: Vec<f64> = (0..=40).map(|k| k as f64 * 0.05).collect();
    let r = run(
        &c,
        dopri(1e-11),
        2.0,
        &times,
        &["x", "energy.total", "hang.passive_torque"],
    );
    let e0 = r[0][1];
    assert!(r.iter().any(|row| row[0] > at && row[2] < 0.0), "{r:?}");
    for row in &r {
        assert!(
            (row[1] - e0).abs() < 1e-6 * e0.abs().max(1.0),
            "{row:?} vs {e0}"
        );
    }
}
