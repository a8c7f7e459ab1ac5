//! The identifiability report of the thesis protocol (elbow, exp2 + exp3
//! stacked, subject P2): from the model file to the verdicts, as `msk
//! ident models/elbow.msk --experiment exp2 --experiment exp3` computes
//! them; then the same analysis in sympy (tests/python/ident_sympy.py,
//! derived from docs/physics.md by hand, with the interpreter in $MSK_PYTHON or
//! the repository's .venv) timed in the same run, and the ratio printed.

use criterion::{Criterion, criterion_group, criterion_main};
use msk::ident::{Options, analyse_path};
use std::hint::black_box;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/elbow.msk");
    let opts = Options {
        experiments: vec!["exp2".into(), "exp3".into()],
        ..Options::default()
    };
    let mut g = c.benchmark_group("ident");
    g.sample_size(20);
    g.bench_function("elbow exp2+exp3 report", |b| {
        b.iter(|| {
            let r = analyse_path(black_box(&path), &opts).expect("analysis");
            black_box(r.text());
        })
    });
    g.bench_function("hill_classical (x, force)", |b| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/hill_classical.msk");
        let opts = Options {
            experiments: vec!["step".into()],
            outputs: vec!["x".into(), "muscle.force".into()],
            ..Options::default()
        };
        b.iter(|| {
            let r = analyse_path(black_box(&path), &opts).expect("analysis");
            black_box(r.text());
        })
    });
    g.finish();
}

/// Mean wall time of ours against the sympy script's, printed as a ratio.
fn against_sympy(_c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("models/elbow.msk");
    let opts = Options {
        experiments: vec!["exp2".into(), "exp3".into()],
        ..Options::default()
    };
    let n = 50;
    let t0 = Instant::now();
    for _ in 0..n {
        black_box(analyse_path(&path, &opts).expect("analysis").text());
    }
    let ours = t0.elapsed().as_secs_f64() / n as f64;
    let python = std::env::var_os("MSK_PYTHON")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join(".venv/bin/python"));
    let out = Command::new(&python)
        .arg(root.join("tests/python/ident_sympy.py"))
        .arg("--time")
        .output();
    let theirs = out.ok().filter(|o| o.status.success()).and_then(|o| {
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).ok()?;
        v["seconds"]["elbow_exp2_exp3"].as_f64()
    });
    match theirs {
        Some(t) => println!(
            "ident elbow exp2+exp3: msk {:.2} ms (mean of {n}), sympy {:.0} ms: sympy / msk = {:.0}",
            ours * 1e3,
            t * 1e3,
            t / ours
        ),
        None => println!(
            "ident elbow exp2+exp3: msk {:.2} ms (mean of {n}); sympy not run ({} has no sympy)",
            ours * 1e3,
            python.display()
        ),
    }
}

criterion_group!(benches, bench, against_sympy);
criterion_main!(benches);
