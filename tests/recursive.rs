//! The articulated-body recursion against the expanded Lagrangian: the same
//! derivatives and trajectories, and energy conserved on a long chain.

mod common;

use common::*;
use msk::compile::{Compiled, Form, Options, compile_with};
use msk::diag::Source;
use msk::eval::Evaluator;

fn build(text: &str, form: Form) -> Compiled {
    match compile_with(&Source::new("test.msk", text), &Options::default(), form) {
        Ok(c) => c,
        Err(e) => panic!("{}", e.render()),
    }
}

fn bundled(name: &str) -> String {
    std::fs::read_to_string(model(name)).expect("bundled model")
}

/// A hinge chain of `n` bars; every third joint absolute, the second one
/// off the axis, a load on the last, so that each branch of the recursion
/// is used.
fn chain(n: usize) -> String {
    let mut s = String::from(
        "model chain \"generated chain\"\ngravity 9.81 m/s^2 down\nsegment ground fixed angle 10 deg\n",
    );
    for i in 1..=n {
        let load = if i == n {
            "  load 0.05 kg at 0.2 m"
        } else {
            ""
        };
        s += &format!(
            "segment s{i} {{ mass 0.1 kg  com (0.1 m, 0.01 m)  inertia bar(length = 0.2 m, width = 0.02 m) about com{load} }}\n"
        );
    }
    for i in 1..=n {
        let parent = if i == 1 {
            "ground".to_string()
        } else {
            format!("s{}", i - 1)
        };
        let at = match i {
            1 => "",
            2 => " at (0.2 m, 0.02 m)",
            _ => " at 0.2 m",
        };
        let abs = if i % 3 == 0 { " absolute" } else { "" };
        s += &format!(
            "joint j{i} hinge {parent} -> s{i}{at} {{ coordinate q{i}{abs} start {:.2} rad  damping 0.002 N m s/rad }}\n",
            0.2 + 0.3 * (i % 5) as f64
        );
    }
    s
}

/// A bead sliding on a swinging rod (slider Coriolis) with a tilted axis
/// and a second arm on the bead.
const BEAD: &str = r#"
model bead "a mass sliding along a swinging rod"
gravity 9.81 m/s^2 down
segment ground fixed
segment rod { mass 0.5 kg  com 0.2 m  inertia rod(length = 0.4 m) about com }
segment bead { mass 0.2 kg  com (0 m, 0.01 m)  inertia 1e-5 kg m^2 about com }
segment arm { mass 0.1 kg  com 0.05 m  inertia 1e-4 kg m^2 about com }
joint pivot hinge ground -> rod { coordinate phi start 1.0 rad  velocity 2 rad/s }
joint slide slider rod -> bead { coordinate s start 0.2 m  velocity -0.3 m/s  range 0.05 m .. 1 m  axis 5 deg  offset 10 deg }
joint elbow hinge bead -> arm at (0.01 m, 0.02 m) { coordinate psi start -0.5 rad }
"#;

/// Derivatives of both forms at scattered states.
fn same_derivatives(text: &str) {
    let sym = Evaluator::new(build(text, Form::Symbolic).model);
    let rec = Evaluator::new(build(text, Form::Recursive).model);
    let ns = sym.n_states();
    assert_eq!(ns, rec.n_states());
    let (mut ws, mut wr) = (sym.workspace(), rec.workspace());
    let mut seed: u64 = 0x2545f4914f6cdd1d;
    for _ in 0..20 {
        let x: Vec<f64> = (0..ns)
            .map(|_| {
                seed ^= seed << 13;
                seed ^= seed >> 7;
                seed ^= seed << 17;
                0.3 + 2.0 * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            })
            .collect();
        let u = vec![0.5; sym.model.inputs.len()];
        let modes = modes_at(&sym, &x, &u);
        let (mut a, mut b) = (vec![0.0; ns], vec![0.0; ns]);
        assert!(sym.derivative(&mut ws, 0.0, &x, &u, &modes, &mut a));
        assert!(rec.derivative(&mut wr, 0.0, &x, &u, &modes, &mut b));
        for i in 0..ns {
            assert!(
                (a[i] - b[i]).abs() <= 1e-9 * (1.0 + a[i].abs()),
                "state {i} at {x:?}: symbolic {} recursive {}",
                a[i],
                b[i]
            );
        }
    }
}

/// Trajectories of both forms at a tight tolerance, every output compared.
fn same_trajectories(text: &str, t_end: f64) {
    let sym = build(text, Form::Symbolic);
    let rec = build(text, Form::Recursive);
    let names: Vec<String> = sym
        .model
        .quantities
        .iter()
        .filter(|q| q.name.starts_with("energy.") || q.name.starts_with("gravity."))
        .map(|q| q.name.clone())
        .chain(sym.model.states.iter().map(|s| s.name.clone()))
        .collect();
    let names: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let times: Vec<f64> = (0..=50).map(|k| k as f64 * t_end / 50.0).collect();
    let a = run(&sym, dopri(1e-11), t_end, &times, &names);
    let b = run(&rec, dopri(1e-11), t_end, &times, &names);
    for (k, (ra, rb)) in a.iter().zip(&b).enumerate() {
        for (j, (va, vb)) in ra.iter().zip(rb).enumerate() {
            assert!(
                (va - vb).abs() <= 1e-7 * (1.0 + va.abs()),
                "{} at t = {}: symbolic {va} recursive {vb}",
                names[j],
                times[k]
            );
        }
    }
}

#[test]
fn derivatives_equal_the_symbolic_form() {
    for n in [1, 2, 3, 5] {
        same_derivatives(&chain(n));
    }
    same_derivatives(BEAD);
    same_derivatives(&bundled("double_pendulum.msk"));
    same_derivatives(&bundled("elbow.msk"));
}

#[test]
fn trajectories_equal_the_symbolic_form() {
    for n in [2, 3, 5] {
        same_trajectories(&chain(n), 2.0);
    }
    same_trajectories(BEAD, 1.0);
    same_trajectories(&bundled("double_pendulum.msk"), 3.0);
}

#[test]
fn a_twenty_segment_chain_conserves_energy() {
    let text = chain(20).replace("  damping 0.002 N m s/rad", "");
    let c = build(&text, Form::Auto);
    assert!(c.model.dynamics.dof == 20);
    let times: Vec<f64> = (0..=100).map(|k| k as f64 * 0.02).collect();
    let e = run(
        &c,
        dopri(1e-10),
        2.0,
        &times,
        &["energy.total", "energy.kinetic"],
    );
    let scale = e.iter().map(|r| r[1]).fold(0.0, f64::max);
    assert!(scale > 0.1, "the chain moves");
    let drift = e.iter().map(|r| (r[0] - e[0][0]).abs()).fold(0.0, f64::max) / scale;
    assert!(drift < 1e-7, "energy drift {drift} of the kinetic scale");
}

#[test]
fn large_trees_compile_to_the_recursion_and_small_ones_stay_symbolic() {
    let big = build(&chain(msk::compile::RECURSIVE_FROM), Form::Auto);
    let m = &big.model;
    assert!(
        m.dynamics
            .mass_matrix
            .iter()
            .all(|x| m.dag.as_const(*x).is_some())
    );
    let small = build(&chain(2), Form::Auto);
    let m = &small.model;
    assert!(
        m.dynamics
            .mass_matrix
            .iter()
            .any(|x| m.dag.as_const(*x).is_none())
    );
}

#[test]
fn the_recursion_refuses_a_mass_matrix_that_is_not_positive_definite() {
    // The second coordinate moves nothing: a point mass on its own axis.
    let text = r#"
model bad "a coordinate that moves no inertia"
gravity 9.81 m/s^2 down
segment ground fixed
segment a { mass 1 kg  com 0.2 m  inertia 0.01 kg m^2 about com }
segment b { mass 0.1 kg  com 0 m  inertia 0 kg m^2 about com }
joint j1 hinge ground -> a { coordinate q1 }
joint j2 hinge a -> b at 0.2 m { coordinate q2 }
"#;
    for form in [Form::Symbolic, Form::Recursive] {
        let err = compile_with(&Source::new("bad.msk", text), &Options::default(), form)
            .expect_err("refused");
        assert!(
            err.render().contains("not positive definite"),
            "{form:?}: {}",
            err.render()
        );
    }
}
