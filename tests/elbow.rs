//! The elbow of docs/physics.md section 3: the compiled IR against a direct,
//! hand-written evaluation of the reference equations (tests/reference).

mod common;
mod reference;

use common::*;
use msk::eval::Evaluator;
use std::f64::consts::PI;

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-10 * (1.0 + b.abs()),
        "{what}: compiled {a} vs reference {b}"
    );
}

#[test]
fn compiled_torques_and_moment_arms_equal_the_reference_equations() {
    let mut rng = Noise::new(20261213);
    for (name, subject) in reference::subjects() {
        for &(exp, alpha, m_load) in &[
            ("exp1", 0.0, 0.0),
            ("exp2_1kg", PI / 2.0, 1.0),
            ("exp3_2kg", PI / 4.0, 2.0),
        ] {
            let s = reference::Elbow {
                alpha,
                m_load,
                ..subject.clone()
            };
            let c = load("elbow.msk", Some(name), Some(exp), &[]);
            let ev = Evaluator::new(c.model.clone());
            let mut ws = ev.workspace();
            let q = |n: &str| {
                c.model
                    .quantities
                    .iter()
                    .position(|q| q.name == n)
                    .unwrap_or_else(|| panic!("no {n}"))
            };
            let idx = [
                "gravity.torque",
                "biceps.moment_arm",
                "triceps.moment_arm",
                "biceps.torque",
                "triceps.torque",
                "biceps.force",
                "triceps.force",
                "elbow.damping_torque",
                "elbow.limit_torque",
            ]
            .map(q);
            let mut out = vec![0.0; ev.n_quantity_roots()];
            for _ in 0..50 {
                let th = rng.range(0.05, PI - 0.05);
                let thd = rng.range(-6.0, 6.0);
                let u = [rng.range(0.0, 40.0), rng.range(0.0, 40.0)];
                let x = [th, thd];
                let modes = modes_at(&ev, &x, &u);
                ev.quantities(&mut ws, 0.0, &x, &u, &modes.switches, &mut out);
                let r = s.torques(th, thd, u[0], u[1]);
                let what = |w: &str| format!("{name} {exp} theta {th:.3} {w}");
                close(out[idx[0]], r.g, &what("gravity torque"));
                close(out[idx[1]], -r.r1, &what("biceps moment arm (-dl/dtheta)"));
                close(out[idx[2]], s.d21, &what("triceps moment arm"));
                close(out[idx[3]], r.tau1, &what("biceps torque"));
                close(out[idx[4]], r.tau2, &what("triceps torque"));
                close(out[idx[5]], r.f1, &what("biceps force"));
                close(out[idx[6]], r.f2, &what("triceps force"));
                close(out[idx[7]], r.damp, &what("damping"));
                close(out[idx[8]], r.lim, &what("limits"));
                let mut dx = [0.0; 2];
                ev.derivative(&mut ws, 0.0, &x, &u, &modes, &mut dx);
                close(dx[0], thd, &what("theta'"));
                close(dx[1], r.acc, &what("theta''"));
                // The benchmark's fast form of the same equation.
                let mut fast = [0.0; 2];
                s.rhs(&x, &u, &mut fast);
                close(dx[1], fast[1], &what("theta'' (rhs)"));
            }
        }
    }
}

const NO_MUSCLES: &[&str] = &["k_lim=0N m/rad", "b_lim=0N m s/rad"];

/// The elbow file with its muscle blocks taken out.
fn elbow_without_muscles() -> String {
    let text = std::fs::read_to_string(model("elbow.msk")).unwrap();
    let mut out = String::new();
    let mut skip = false;
    for line in text.lines() {
        // The muscles, and the FES experiments that drive them.
        if line.starts_with("muscle ") || line.starts_with("experiment fes_") {
            skip = true;
        }
        if !skip && !line.starts_with("output ") {
            out.push_str(line);
            out.push('\n');
        }
        if skip && line.starts_with('}') {
            skip = false;
        }
    }
    out
}

#[test]
fn hanging_rest_angle_without_muscles_is_pi_minus_alpha() {
    let text = elbow_without_muscles();
    for &alpha in &[0.0f64, 30.0, 60.0] {
        let set = format!("alpha={alpha}deg");
        let mut sets = NO_MUSCLES.to_vec();
        sets.push(&set);
        let c = from_text(&text, &sets);
        assert!(
            c.model
                .quantities
                .iter()
                .all(|q| !q.name.starts_with("biceps"))
        );
        let th = run(&c, dopri(1e-10), 40.0, &[40.0], &["theta", "theta_dot"]);
        let want = PI - alpha.to_radians();
        assert!(
            (th[0][0] - want).abs() < 1e-6,
            "alpha {alpha}: rest at {} rad, want {want}",
            th[0][0]
        );
    }
}

#[test]
fn elbow_equations_are_the_same_for_every_experiment_shape() {
    // exp2 starts exactly on the extension limit; the simulation starts in
    // the right branch and moves on without an error.
    let c = load("elbow.msk", Some("P2"), Some("exp2"), &[]);
    let r = run(&c, dopri(1e-8), 2.0, &[0.0, 1.0, 2.0], &["theta"]);
    assert!((r[0][0] - 150f64.to_radians()).abs() < 1e-12);
    assert!(r[2][0] < r[0][0], "exp2 flexes under gravity");
}
