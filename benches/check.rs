//! `msk check` of a model with many `param` lines: the median compile time
//! for 2,000 to 16,000 independent parameters and the growth exponent
//! between sizes (1 is linear). Each parameter's value is one static
//! expression evaluated once, so the cost must follow the file, not its
//! square. `cargo bench --bench check`.

use msk::compile::{Options, compile};
use msk::diag::Source;
use std::hint::black_box;
use std::time::Instant;

/// The bundled pendulum with `n` parameters more, each a number of its
/// own (no chain of references).
fn model(n: usize) -> String {
    let mut s = include_str!("../models/pendulum.msk").to_string();
    for k in 0..n {
        s += &format!("param p{k} = {} kg\n", 1.0 + k as f64 * 1e-3);
    }
    s
}

fn median_seconds(reps: usize, text: &str) -> f64 {
    let source = Source::new("many_params.msk", text);
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            let c = compile(&source, &Options::default()).expect("the model compiles");
            black_box(c.model.params.len());
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn main() {
    let sizes = [2000, 4000, 8000, 16000];
    let times: Vec<f64> = sizes
        .iter()
        .map(|&n| median_seconds(5, &model(n)))
        .collect();
    for (n, t) in sizes.iter().zip(&times) {
        println!("check, {n} param lines: {:.1} ms (median of 5)", t * 1e3);
    }
    for k in 1..sizes.len() {
        let e = (times[k] / times[k - 1]).ln() / (sizes[k] as f64 / sizes[k - 1] as f64).ln();
        println!(
            "growth {} -> {} lines: exponent {e:.2}",
            sizes[k - 1],
            sizes[k]
        );
    }
}
