//! Planar chains of 2 to 40 segments: compile, cost per right-hand side,
//! and 10 s simulations, for both forms of the equations of motion; and
//! muscles on one hinge and one per joint of a chain. Prints medians and
//! the growth exponents in one run; `--json FILE` also writes the numbers
//! for tests/python/bench/chain_mujoco.py, which times MuJoCo on the same
//! chains. `cargo bench --bench chain [-- --quick]`.

use msk::compile::{Form, Options, compile_with};
use msk::diag::Source;
use msk::eval::{Evaluator, FrictionMode, Modes};
use msk::sim::{Inputs, Method, Stepper};
use std::hint::black_box;
use std::time::Instant;

/// A damped hinge chain of `n` bars hanging from the ground, released bent.
pub fn chain(n: usize, muscles: bool) -> String {
    let mut s = String::from(
        "model chain \"planar chain\"\ngravity 9.81 m/s^2 down\nsegment ground fixed\n",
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
        let start = if i == 1 { 0.5 } else { 0.1 };
        s += &format!(
            "joint j{i} hinge {parent} -> s{i}{at} {{ coordinate q{i} start {start} rad  damping 0.005 N m s/rad }}\n"
        );
    }
    if muscles {
        for i in 1..=n {
            let parent = if i == 1 {
                "ground".to_string()
            } else {
                format!("s{}", i - 1)
            };
            let origin = if i == 1 { -0.1 } else { 0.1 };
            s += &format!(
                "muscle m{i} modified_hill {{ path {parent} at ({origin} m, 0.03 m) -> s{i} at (0.06 m, 0.02 m)  tendon rigid 0.01 m  rest 0.08 m  spring 100 N/m  damper 0.5 N s/m  contractile input u{i} }}\n"
            );
        }
    }
    s + "experiment e { duration 10 s }\n"
}

/// One hinge with `k` distinct muscles.
pub fn hinge(k: usize) -> String {
    let mut s = String::from(
        "model hinge \"muscles on a hinge\"\ngravity 9.81 m/s^2 down\nsegment ground fixed\nsegment arm { mass 1 kg  com 0.15 m  inertia rod(length = 0.3 m) about com }\njoint h hinge ground -> arm { coordinate th start 0.5 rad  range -120 deg .. 120 deg  damping 0.1 N m s/rad }\n",
    );
    for i in 0..k {
        let side = if i % 2 == 0 { 1.0 } else { -1.0 };
        s += &format!(
            "muscle m{i} modified_hill {{ path ground at (-0.{} m, {} m) -> arm at ({:.3} m, {} m)  tendon rigid 0.005 m  rest {:.3} m  spring {} N/m  damper 0.{} N s/m  contractile input u{i} }}\n",
            2 + i % 7,
            0.03 * side,
            0.05 + 0.004 * i as f64,
            0.01 * side,
            0.03 + 0.002 * i as f64,
            50 + 5 * i,
            i + 1
        );
    }
    s + "experiment e { duration 2 s }\n"
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Median wall time of `f` over `reps` runs (s).
fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    median(
        (0..reps)
            .map(|_| {
                let t = Instant::now();
                black_box(f());
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

fn compile(text: &str, form: Form) -> msk::ir::Model {
    compile_with(&Source::new("chain.msk", text), &Options::default(), form)
        .unwrap_or_else(|e| panic!("{}", e.render()))
        .model
}

/// Cost of one right-hand side (s), median over batches.
fn rhs_cost(ev: &Evaluator) -> f64 {
    let ns = ev.n_states();
    let mut ws = ev.workspace();
    let x: Vec<f64> = (0..ns).map(|i| 0.1 + 0.01 * i as f64).collect();
    let u = vec![0.0; ev.model.inputs.len()];
    let modes = Modes {
        switches: vec![true; ev.n_switches()],
        friction: vec![FrictionMode::Positive; ev.model.frictions.len()],
    };
    let mut dx = vec![0.0; ns];
    let batch = 20_000 / ns.max(1) + 100;
    time(9, || {
        for _ in 0..batch {
            ev.derivative(&mut ws, 0.0, black_box(&x), &u, &modes, &mut dx);
        }
        dx[ns - 1]
    }) / batch as f64
}

/// 10 s at rtol: wall time, final state, RHS evaluations.
fn simulate(ev: &Evaluator, rtol: f64, reps: usize) -> (f64, Vec<f64>, u64) {
    let run = || {
        let method = Method::Dopri5 {
            rtol,
            atol: rtol * 1e-2,
        };
        let mut st = Stepper::new(ev, None, 0.0, None, Inputs::Model, method).expect("start");
        st.keep_solution(false);
        st.advance_to(10.0).expect("simulate");
        (st.state().to_vec(), st.stats.rhs_evals)
    };
    let (x, evals) = run();
    (time(reps, run), x, evals)
}

fn max_err(a: &[f64], b: &[f64], n: usize) -> f64 {
    a[..n]
        .iter()
        .zip(&b[..n])
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let json = args
        .iter()
        .position(|a| a == "--json")
        .and_then(|i| args.get(i + 1).cloned());
    let sizes: &[usize] = if quick {
        &[2, 5, 10, 20]
    } else {
        &[2, 5, 10, 20, 40]
    };
    let rtols = [1e-5, 1e-6, 1e-7, 1e-8];
    println!(
        "planar chain, 10 s | compile symbolic | compile recursive | RHS symbolic | RHS recursive | simulate recursive at rtol 1e-5 .. 1e-8 (max |q - q_ref| at 10 s)"
    );
    let mut rows = Vec::new();
    let mut rhs_rec = Vec::new();
    for &n in sizes {
        let text = chain(n, false);
        let reps = if n >= 20 { 3 } else { 7 };
        let t_rec = time(reps, || compile(&text, Form::Recursive).dag.len());
        let ev = Evaluator::new(compile(&text, Form::Recursive));
        // The expanded Lagrangian is too slow to build beyond about 12 segments.
        let sym = (n <= 10).then(|| {
            let t = time(if n >= 10 { 1 } else { reps }, || {
                compile(&text, Form::Symbolic).dag.len()
            });
            (t, rhs_cost(&Evaluator::new(compile(&text, Form::Symbolic))))
        });
        let r_rec = rhs_cost(&ev);
        rhs_rec.push((n, r_rec));
        let (_, reference, _) = simulate(&ev, 1e-12, 1);
        let sims: Vec<(f64, f64, f64, u64)> = rtols
            .iter()
            .map(|&rtol| {
                let (t, x, evals) = simulate(&ev, rtol, reps);
                (rtol, t, max_err(&x, &reference, n), evals)
            })
            .collect();
        let show = |o: Option<f64>, k: f64, u: &str| {
            o.map(|v| format!("{:.3} {u}", v * k)).unwrap_or("-".into())
        };
        let sims_s: Vec<String> = sims
            .iter()
            .map(|(_, t, e, _)| format!("{:.2} ms ({e:.1e})", t * 1e3))
            .collect();
        println!(
            "N = {n:2} | {} | {:.3} ms | {} | {:.3} us | {}",
            show(sym.map(|s| s.0), 1e3, "ms"),
            t_rec * 1e3,
            show(sym.map(|s| s.1), 1e6, "us"),
            r_rec * 1e6,
            sims_s.join(" | ")
        );
        rows.push(format!(
            "{{\"n\": {n}, \"compile_recursive_s\": {t_rec:e}, \"rhs_recursive_s\": {r_rec:e}, \"reference\": {:?}, \"sims\": [{}]}}",
            &reference[..n],
            sims.iter()
                .map(|(r, t, e, ev)| format!("{{\"rtol\": {r:e}, \"time_s\": {t:e}, \"error\": {e:e}, \"rhs_evals\": {ev}}}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let cost = |n: usize| rhs_rec.iter().find(|r| r.0 == n).map(|r| r.1);
    if let (Some(a), Some(b)) = (cost(10), cost(40).or(cost(20))) {
        let hi = if cost(40).is_some() { 40.0 } else { 20.0 };
        println!(
            "RHS growth exponent from N = 10 to {hi}: {:.2}",
            (b / a).ln() / (hi / 10.0f64).ln()
        );
    }
    println!("\ncompile (in-process, Auto form), muscles");
    for k in [4, 8, 12, 24] {
        let text = hinge(k);
        let t = time(5, || compile(&text, Form::Auto).dag.len());
        let r = rhs_cost(&Evaluator::new(compile(&text, Form::Auto)));
        println!(
            "hinge with {k:2} muscles: compile {:.2} ms, RHS {:.3} us",
            t * 1e3,
            r * 1e6
        );
    }
    for n in [5, 10, 20] {
        let text = chain(n, true);
        let t = time(3, || compile(&text, Form::Auto).dag.len());
        let r = rhs_cost(&Evaluator::new(compile(&text, Form::Auto)));
        println!(
            "{n:2}-link chain, a muscle per joint: compile {:.2} ms, RHS {:.3} us",
            t * 1e3,
            r * 1e6
        );
    }
    if let Some(path) = json {
        let text = format!("[{}]\n", rows.join(",\n"));
        std::fs::write(&path, text).unwrap_or_else(|e| panic!("{path}: {e}"));
    }
}
