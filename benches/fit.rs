//! Fitting benchmarks: the thesis's seven-parameter elbow fit on
//! six trials (exp2, exp3 x 0/1/2 kg), from data simulated with subject P2's
//! values, starting from the declared guesses.
use criterion::{Criterion, criterion_group, criterion_main};
use msk::compile::{Options, compile_path};
use msk::data::Table;
use msk::diag::Source;
use msk::fit::{FitOptions, Problem, TrialSpec};
use msk::session::Session;
use msk::sim::{Inputs, Method, Stepper, grid};
use std::path::Path;
use std::time::Duration;

const TRIALS: [&str; 6] = [
    "exp2", "exp2_1kg", "exp2_2kg", "exp3", "exp3_1kg", "exp3_2kg",
];

fn elbow_source() -> std::sync::Arc<Source> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/elbow.msk");
    let text = std::fs::read_to_string(&path).expect("models/elbow.msk");
    Source::new("models/elbow.msk", text)
}

/// Noise-free trials simulated from the subject's values at 200 Hz.
fn elbow_trials() -> Vec<TrialSpec> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/elbow.msk");
    TRIALS
        .iter()
        .map(|e| {
            let opts = Options {
                experiment: Some(e.to_string()),
                ..Options::default()
            };
            let c = compile_path(&path, &opts).expect("compiles");
            let ev = msk::eval::Evaluator::new(c.model);
            let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, Method::default())
                .expect("starts");
            st.advance_to(2.0).expect("simulates");
            let times = grid(0.0, 2.0, 0.005);
            let rows = st
                .solution()
                .sample(&times, &["theta".to_string()])
                .expect("samples");
            TrialSpec {
                label: e.to_string(),
                table: Table {
                    source: e.to_string(),
                    times,
                    names: vec!["theta".into()],
                    columns: vec![rows.iter().map(|r| r[0]).collect()],
                    ..Table::default()
                },
                units: vec![],
                experiment: Some(e.to_string()),
                sets: vec![],
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let src = elbow_source();
    let specs = elbow_trials();
    let opts = FitOptions::default();
    let mut g = c.benchmark_group("fit");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("elbow_7_params_6_trials_lm", |b| {
        b.iter(|| {
            // A fresh session each time: the compile is part of the cost.
            let session = Session::new(src.clone()).expect("parses");
            let pb = Problem::new(&session, &specs, &opts).expect("problem");
            pb.fit(&opts).expect("fit")
        })
    });
    // One diagnose of a 2 s trial: the bundled exp3 record with dry
    // friction the model lacks (models/data), and a 2 s pendulum swing.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (table, units) = msk::data::load(
        &root.join("models/data/elbow_P2_exp3_dry_friction.csv"),
        &msk::data::LoadOptions::default(),
    )
    .expect("example data");
    let spec = TrialSpec {
        label: "exp3".into(),
        table,
        units,
        experiment: Some("exp3".into()),
        sets: vec![],
    };
    let dopts = msk::diagnose::DiagnoseOptions::default();
    g.bench_function("diagnose_elbow_exp3_2s", |b| {
        b.iter(|| {
            let session = Session::new(src.clone()).expect("parses");
            msk::diagnose::diagnose(&session, std::slice::from_ref(&spec), &dopts)
                .expect("diagnose")
        })
    });
    let ptext = std::fs::read_to_string(root.join("models/pendulum.msk")).expect("pendulum");
    let truth = ptext.replace("  damping c\n", "  damping c\n  friction 1e-3 N m\n");
    let c = msk::compile::compile(
        &Source::new("truth.msk", truth),
        &Options {
            experiment: Some("release".into()),
            ..Options::default()
        },
    )
    .expect("compiles");
    let ev = msk::eval::Evaluator::new(c.model);
    let mut st =
        Stepper::new(&ev, None, 0.0, None, Inputs::Model, Method::default()).expect("starts");
    st.advance_to(2.0).expect("simulates");
    let times = grid(0.0, 2.0, 0.005);
    let rows = st
        .solution()
        .sample(&times, &["theta".to_string()])
        .expect("samples");
    let pspec = TrialSpec {
        label: "release".into(),
        table: Table {
            source: "pendulum".into(),
            times,
            names: vec!["theta".into()],
            columns: vec![
                rows.iter()
                    .enumerate()
                    .map(|(k, r)| r[0] + 1e-3 * ((k * 7919 % 1000) as f64 / 500.0 - 1.0))
                    .collect(),
            ],
            ..Table::default()
        },
        units: vec![],
        experiment: Some("release".into()),
        sets: vec![],
    };
    let psrc = Source::new("models/pendulum.msk", ptext);
    g.bench_function("diagnose_pendulum_2s", |b| {
        b.iter(|| {
            let session = Session::new(psrc.clone()).expect("parses");
            msk::diagnose::diagnose(&session, std::slice::from_ref(&pspec), &dopts)
                .expect("diagnose")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
