//! The 2 s elbow swing (P2, exp1) with the biceps' tendon compliant at
//! 2e5 N/m: BDF with the exact Jacobian (what `auto` picks) against Dopri5
//! on the same model, in one run. Dopri5's step is held by stability near
//! 3.3 b/k (a few microseconds): hundreds of thousands of steps, or the
//! step budget's error, printed when it fails.

use criterion::{Criterion, criterion_group, criterion_main};
use msk::compile::{Options, compile};
use msk::diag::Source;
use msk::eval::Evaluator;
use msk::sim::{Inputs, Method, Stepper};
use std::hint::black_box;
use std::path::Path;

fn compliant_elbow() -> Evaluator {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/elbow.msk");
    let text = std::fs::read_to_string(path).expect("elbow.msk").replace(
        "  tendon rigid x1t\n",
        "  tendon compliant slack x1t stiffness 2e5 N/m\n",
    );
    let opts = Options {
        experiment: Some("exp1".into()),
        ..Options::default()
    };
    Evaluator::new(
        compile(&Source::new("stiff.msk", &text), &opts)
            .expect("compiles")
            .model,
    )
}

fn swing(ev: &Evaluator, method: Method) -> msk::diag::Result<Stepper<'_>> {
    let mut st = Stepper::new(ev, None, 0.0, None, Inputs::Model, method)?;
    st.keep_solution(false);
    st.advance_to(black_box(2.0))?;
    Ok(st)
}

fn bench(c: &mut Criterion) {
    let ev = compliant_elbow();
    let (rtol, atol) = (1e-8, 1e-10);
    let mut g = c.benchmark_group("stiff");
    g.sample_size(10);
    let st = swing(&ev, Method::Bdf { rtol, atol }).expect("bdf");
    println!(
        "bdf: {} steps, {} right-hand sides",
        st.stats.steps, st.stats.rhs_evals
    );
    g.bench_function("compliant_tendon_2s_bdf", |b| {
        b.iter(|| {
            black_box(
                swing(&ev, Method::Auto { rtol, atol })
                    .expect("auto")
                    .state()[0],
            )
        })
    });
    match swing(&ev, Method::Dopri5 { rtol, atol }) {
        Ok(st) => {
            println!(
                "dopri5: {} steps, {} right-hand sides",
                st.stats.steps, st.stats.rhs_evals
            );
            g.bench_function("compliant_tendon_2s_dopri5", |b| {
                b.iter(|| {
                    black_box(swing(&ev, Method::Dopri5 { rtol, atol }).map(|s| s.state()[0]))
                })
            });
        }
        Err(e) => println!("dopri5 fails on the stiff swing: {}", e.render()),
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
