//! The conventions docs/language.md and docs/physics.md state, each pinned
//! by a model small enough to work out by hand: `step(0) = 0`, the sense
//! of `gravity ... angle`, what a delayed sensor reads before its delay, a
//! slider child's orientation, where internal states start, and the exact
//! kinks of the sarcomere force-length curve; and a muscle that spans no
//! joint is warned about.

mod common;

use common::*;
use msk::compile::contractile::{SARCOMERE, sarcomere};
use msk::eval::Evaluator;

const G: f64 = 9.81;

fn pendulum(gravity: &str, extra: &str) -> String {
    format!(
        r#"
model p "bar on a pivot"
gravity {gravity}
segment ground fixed
segment bar {{ mass 0.2 kg  com 0.1 m  inertia 0.002 kg m^2 about joint }}
joint pivot hinge ground -> bar {{ coordinate theta start 0 rad }}
{extra}
"#
    )
}

/// theta'' at rest at theta.
fn acceleration(text: &str, theta: f64) -> f64 {
    let c = from_text(text, &[]);
    let ev = Evaluator::new(c.model.clone());
    let mut ws = ev.workspace();
    let x = [theta, 0.0];
    let modes = modes_at(&ev, &x, &[]);
    let mut dx = [0.0; 2];
    ev.derivative(&mut ws, 0.0, &x, &[], &modes, &mut dx);
    dx[1]
}

#[test]
fn step_of_zero_is_zero_and_step_of_t_is_one_once_time_runs() {
    let text = pendulum(
        "9.81 m/s^2 down",
        "input tau : N m torque on pivot\noutput theta, tau\nexperiment e { tau = 0.01 N m * step(0 s) }\nexperiment f { tau = 0.01 N m * step(t) }",
    );
    let times = [0.0, 0.1, 0.5];
    for (exp, want) in [("e", 0.0), ("f", 0.01)] {
        let opts = msk::compile::Options {
            experiment: Some(exp.into()),
            ..Default::default()
        };
        let c = msk::compile::compile(&msk::diag::Source::new("t.msk", text.as_str()), &opts)
            .unwrap_or_else(|e| panic!("{}", e.render()));
        let r = run(&c, dopri(1e-10), 0.5, &times, &["theta", "tau"]);
        for row in &r {
            assert_eq!(row[1], want, "experiment {exp}: {r:?}");
        }
        // step(0): nothing pushes the hanging bar; step(t): it turns.
        assert_eq!(r[2][0] == 0.0, want == 0.0, "experiment {exp}: {r:?}");
    }
}

#[test]
fn gravity_angle_turns_gravity_counterclockwise_towards_plus_x() {
    let (m, l, i) = (0.2, 0.1, 0.002);
    // Down: the hanging bar is at rest.
    assert_eq!(acceleration(&pendulum("9.81 m/s^2 down", ""), 0.0), 0.0);
    // Along +x (`angle 90 deg`): the bar, hanging straight down, is pulled
    // towards +x, i.e. counter-clockwise: theta'' = + m g l / I.
    let a = acceleration(&pendulum("9.81 m/s^2 angle 90 deg", ""), 0.0);
    assert!((a - m * G * l / i).abs() < 1e-9, "{a}");
    // angle 30 deg: the acceleration is G (sin 30, -cos 30), so the bar is
    // at rest when it points that way, theta = 30 deg.
    let b = acceleration(&pendulum("9.81 m/s^2 angle 30 deg", ""), 30f64.to_radians());
    assert!(b.abs() < 1e-12, "{b}");
}

#[test]
fn a_delayed_sensor_reads_the_start_value_until_its_delay() {
    let text = pendulum(
        "9.81 m/s^2 down",
        "sensor theta_m = theta offset 1 deg delay 0.2 s\noutput theta, theta_m",
    )
    .replace("start 0 rad", "start 0.5 rad");
    let c = from_text(&text, &[]);
    let times = [0.0, 0.05, 0.1, 0.2, 0.3];
    let r = run(&c, dopri(1e-11), 0.3, &times, &["theta", "theta_m"]);
    let start = 0.5 + 1f64.to_radians();
    for row in &r[..4] {
        assert!((row[1] - start).abs() < 1e-12, "{r:?}");
    }
    assert!(r[1][0] < 0.5 - 1e-3, "the bar swings meanwhile: {r:?}");
    // After the delay it reads theta(t - 0.2 s): at 0.3 s the 0.1 s value.
    assert!(
        (r[4][1] - (r[2][0] + 1f64.to_radians())).abs() < 1e-9,
        "{r:?}"
    );
}

#[test]
fn a_slider_child_keeps_the_parents_orientation() {
    // A rail tilted 30 deg from straight down; the slider's axis turned by
    // 90 deg moves the child across the rail, but the child's frame stays
    // parallel to the rail's: its com (0.1 m, 0) lies 0.1 m along the rail.
    let text = r#"
model s "block on a tilted rail"
gravity 9.81 m/s^2 down
segment rail fixed angle 30 deg
segment block { mass 1 kg  com 0.1 m  inertia 1e-3 kg m^2 about com }
joint slide slider rail -> block { coordinate s start 0.2 m  axis 90 deg }
output s, energy.potential
"#;
    let c = from_text(text, &[]);
    let r = run(&c, dopri(1e-10), 0.01, &[0.0], &["s", "energy.potential"]);
    let (sin, cos) = 30f64.to_radians().sin_cos();
    // Rail axis (sin 30, -cos 30); across it, counter-clockwise, (cos 30, sin 30).
    let y = 0.2 * sin + 0.1 * (-cos);
    assert!((r[0][1] - G * y).abs() < 1e-12, "{} vs {}", r[0][1], G * y);
    // Turned with the axis, the com would be 0.1 m across the rail.
    assert!((r[0][1] - G * (0.2 * sin + 0.1 * sin)).abs() > 0.1);
}

fn block(muscle: &str, start: &str) -> String {
    format!(
        r#"
model block "a block hanging from a muscle"
gravity 9.81 m/s^2 down
segment ceiling fixed
segment block {{ mass 2 kg  com 0 m }}
joint hang slider ceiling -> block {{ coordinate x start {start}  range 0.05 m .. 1 m }}
muscle muscle modified_hill {{
  path ceiling at 0 m -> block at 0 m
  rest 0.3 m
  spring 200 N/m
  damper 20 N s/m
  {muscle}
}}
output x, muscle.muscle_length
experiment e {{ u = 5 N }}
"#
    )
}

fn compile_e(text: &str) -> msk::compile::Compiled {
    let opts = msk::compile::Options {
        experiment: Some("e".into()),
        ..Default::default()
    };
    msk::compile::compile(&msk::diag::Source::new("t.msk", text), &opts)
        .unwrap_or_else(|e| panic!("{}", e.render()))
}

#[test]
fn an_activation_state_starts_at_its_input_at_time_zero() {
    let c = compile_e(&block("contractile input u activation 40 ms", "0.5 m"));
    let r = run(
        &c,
        dopri(1e-11),
        0.2,
        &[0.0, 0.1, 0.2],
        &["muscle.activation"],
    );
    for row in &r {
        assert!((row[0] - 5.0).abs() < 1e-12, "{r:?}");
    }
}

#[test]
fn a_compliant_tendon_starts_at_force_equilibrium() {
    let c = compile_e(&block(
        "tendon compliant slack 0.1 m stiffness 5000 N/m\n  contractile input u",
        "0.5 m",
    ));
    let r = run(&c, dopri(1e-11), 0.01, &[0.0], &["muscle.muscle_length"]);
    // k_t (l - x - l_ts) = F_ce + k (x - x0) with l = 0.5 m.
    let (kt, lts, u, k, x0, l) = (5000.0, 0.1, 5.0, 200.0, 0.3, 0.5);
    let x = (kt * (l - lts) - u + k * x0) / (kt + k);
    assert!((r[0][0] - x).abs() < 1e-12, "{} vs {x}", r[0][0]);
}

#[test]
fn the_sarcomere_kinks_are_gordons_lengths_over_2_125_um() {
    let lengths = [1.27, 1.67, 2.0, 2.25, 3.65];
    let forces = [0.0, 0.84, 1.0, 1.0, 0.0];
    for ((l, f), (u, fu)) in lengths.iter().zip(forces).zip(SARCOMERE) {
        assert_eq!(u, l / 2.125);
        assert_eq!(fu, f);
    }
    // The curve itself, in the normalised length (optimal 1, width 1):
    // linear between the kinks, as docs/physics.md prints it.
    let at = |u: f64| sarcomere(u, 1.0, 1.0);
    assert_eq!(at(1.27 / 2.125), 0.0);
    assert!((at(1.67 / 2.125) - 0.84).abs() < 1e-15);
    assert!((at(2.0 / 2.125) - 1.0).abs() < 1e-15);
    assert!((at(3.0 / 2.125) - (3.65 - 3.0) / (3.65 - 2.25)).abs() < 1e-15);
    let mid = 0.5 * (1.27 + 1.67) / 2.125;
    assert!((at(mid) - 0.42).abs() < 1e-12);
    // Rounded kinks (0.598 for 1.27/2.125) would miss by up to 2 %.
    assert!((at(0.6) - 0.84 * (0.6 - 1.27 / 2.125) / (0.4 / 2.125)).abs() < 1e-12);
}

#[test]
fn a_muscle_spanning_no_joint_is_warned_about() {
    let text = pendulum(
        "9.81 m/s^2 down",
        "muscle idle modified_hill {\n  path bar at 0.02 m -> bar at 0.08 m\n  rest 0.05 m\n  spring 10 N/m\n}",
    );
    let w = from_text(&text, &[]).render_warnings();
    assert!(w.contains("muscle `idle` spans no joint"), "{w}");
    assert!(w.contains("test.msk:8:3"), "{w}");
}
