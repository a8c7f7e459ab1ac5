//! Right-hand-side evaluations per second: the compiled tape of each model
//! against a hand-written Rust function of the same physics, in one run.
//! The ratio (compiled time / hand-written time) is what the README reports.
//! Before timing, both are checked to compute the same derivative.

#[path = "../tests/reference/mod.rs"]
mod reference;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use msk::compile::{Options, compile_path};
use msk::eval::Evaluator;
use std::hint::black_box;
use std::path::Path;

fn model(name: &str, experiment: Option<&str>) -> Evaluator {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name);
    let opts = Options {
        subject: None,
        experiment: experiment.map(String::from),
        sets: vec![],
    };
    let c = compile_path(&path, &opts).expect("bundled model compiles");
    Evaluator::new(c.model)
}

/// The compiled and the hand-written derivative agree (else the timing
/// compares two different models).
fn same(what: &str, x: &[f64], compiled: &[f64], hand: &[f64]) {
    for (a, b) in compiled.iter().zip(hand) {
        assert!(
            (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
            "{what} at {x:?}: compiled {compiled:?} vs hand-written {hand:?}"
        );
    }
}

/// States spread over the motion, so that branches are not predicted trivially.
fn elbow_states() -> Vec<[f64; 2]> {
    (0..64)
        .map(|i| [0.5 + 2.5 * (i as f64 / 63.0), (i as f64 * 0.7).sin() * 4.0])
        .collect()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("rhs");
    let ev = model("elbow.msk", Some("exp1"));
    let mut ws = ev.workspace();
    let states = elbow_states();
    let u = [0.0, 0.0];
    let modes: Vec<_> = states
        .iter()
        .map(|x| {
            let mut z = vec![0.0; ev.n_switches()];
            let mut m = vec![false; ev.n_switches()];
            for _ in 0..3 {
                ev.zero_crossings(&mut ws, 0.0, x, &u, &m, &mut z);
                m = z.iter().map(|v| *v > 0.0).collect();
            }
            msk::eval::Modes {
                switches: m,
                friction: vec![],
            }
        })
        .collect();
    let elbow = reference::Elbow::default();
    let mut ws_check = ev.workspace();
    for (x, m) in states.iter().zip(&modes) {
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        ev.derivative(&mut ws_check, 0.0, x, &u, m, &mut a);
        elbow.rhs(x, &u, &mut b);
        same("elbow", x, &a, &b);
    }
    g.bench_function(BenchmarkId::new("elbow", "compiled"), |b| {
        let mut dx = [0.0; 2];
        b.iter(|| {
            for (x, m) in states.iter().zip(&modes) {
                ev.derivative(&mut ws, 0.0, black_box(x), &u, m, &mut dx);
                black_box(&dx);
            }
        })
    });
    g.bench_function(BenchmarkId::new("elbow", "hand-written"), |b| {
        let r = black_box(elbow.clone());
        let mut dx = [0.0; 2];
        b.iter(|| {
            for x in &states {
                r.rhs(black_box(x), &u, &mut dx);
                black_box(&dx);
            }
        })
    });
    let ev2 = model("double_pendulum.msk", None);
    let mut ws2 = ev2.workspace();
    let states2: Vec<[f64; 4]> = (0..64)
        .map(|i| {
            [
                (i as f64 * 0.3).sin(),
                (i as f64 * 0.17).cos() * 3.0,
                (i as f64).sin(),
                (i as f64 * 0.5).cos() * 5.0,
            ]
        })
        .collect();
    let m2 = msk::eval::Modes {
        switches: vec![],
        friction: vec![],
    };
    let pendulum = reference::DoublePendulum::default();
    let mut ws_check = ev2.workspace();
    for x in &states2 {
        let (mut a, mut b) = ([0.0; 4], [0.0; 4]);
        ev2.derivative(&mut ws_check, 0.0, x, &[], &m2, &mut a);
        pendulum.rhs(x, &mut b);
        same("double pendulum", x, &a, &b);
    }
    g.bench_function(BenchmarkId::new("double_pendulum", "compiled"), |b| {
        let mut dx = [0.0; 4];
        b.iter(|| {
            for x in &states2 {
                ev2.derivative(&mut ws2, 0.0, black_box(x), &[], &m2, &mut dx);
                black_box(&dx);
            }
        })
    });
    g.bench_function(BenchmarkId::new("double_pendulum", "hand-written"), |b| {
        let r = black_box(reference::DoublePendulum::default());
        let mut dx = [0.0; 4];
        b.iter(|| {
            for x in &states2 {
                r.rhs(black_box(x), &mut dx);
                black_box(&dx);
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
