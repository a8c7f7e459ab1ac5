//! The identifiability report of the thesis protocol (elbow, exp2 + exp3
//! stacked, subject P2): from the model file to the verdicts, as `msk
//! ident models/elbow.msk --experiment exp2 --experiment exp3` computes
//! them; then the same analysis in sympy (tests/python/ident_sympy.py,
//! derived from docs/physics.md by hand, with the interpreter in $MSK_PYTHON or
//! the repository's .venv) timed in the same run, and the ratio printed.
//! Then the three-link chain of tests/data/ident/chain3.msk with 6, 9 and 12
//! unknowns, each beside sympy's time for the same case (descriptor form,
//! `ident_sympy.py --chain K`).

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

fn python() -> std::path::PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::env::var_os("MSK_PYTHON")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join(".venv/bin/python"))
}

/// sympy's chains with 9 and 12 unknowns run for many minutes (9: not
/// finished after 11 CPU-minutes): each gets this long, then is stopped.
const SYMPY_LIMIT: std::time::Duration = std::time::Duration::from_secs(300);

/// Runs `cmd` to its end, or stops it after `limit`: its output when it
/// finished in time and succeeded.
fn within(mut cmd: Command, limit: std::time::Duration) -> Option<std::process::Output> {
    let mut child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .ok()?;
    let t0 = Instant::now();
    loop {
        match child.try_wait().ok()? {
            Some(_) => break,
            None if t0.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
            None => std::thread::sleep(std::time::Duration::from_millis(200)),
        }
    }
    let out = child.wait_with_output().ok()?;
    out.status.success().then_some(out)
}

/// The unknowns beyond the model's six, for 6, 9 and 12.
fn chain_estimate(k: usize) -> Vec<String> {
    let extra = ["m1", "m2", "m3", "a1", "a2", "a3"];
    extra[..k - 6].iter().map(|s| s.to_string()).collect()
}

fn chain(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("tests/data/ident/chain3.msk");
    let mut g = c.benchmark_group("ident chain3");
    g.sample_size(10);
    for k in [6, 9, 12] {
        let opts = Options {
            estimate: chain_estimate(k),
            ..Options::default()
        };
        g.bench_function(format!("{k} unknowns"), |b| {
            b.iter(|| black_box(analyse_path(black_box(&path), &opts).expect("analysis")))
        });
    }
    g.finish();
    // The same cases in sympy, once each, in this run.
    for k in [6, 9, 12] {
        let opts = Options {
            estimate: chain_estimate(k),
            ..Options::default()
        };
        let t0 = Instant::now();
        black_box(analyse_path(&path, &opts).expect("analysis"));
        let ours = t0.elapsed().as_secs_f64();
        let mut cmd = Command::new(python());
        cmd.arg(root.join("tests/python/ident_sympy.py"))
            .arg("--chain")
            .arg(k.to_string());
        let theirs = within(cmd, SYMPY_LIMIT).and_then(|o| {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).ok()?;
            v["seconds"][format!("chain3_{k}")].as_f64()
        });
        match theirs {
            Some(t) => println!(
                "ident chain3 {k} unknowns: msk {:.3} s, sympy {:.1} s: sympy / msk = {:.0}",
                ours,
                t,
                t / ours
            ),
            None => println!(
                "ident chain3 {k} unknowns: msk {:.3} s; sympy gave no time within {} s ({} needs sympy)",
                ours,
                SYMPY_LIMIT.as_secs(),
                python().display()
            ),
        }
    }
}

criterion_group!(benches, bench, against_sympy, chain);
criterion_main!(benches);
