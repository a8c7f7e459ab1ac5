//! Helpers shared by the integration tests.
#![allow(dead_code)]

use msk::compile::{Compiled, Options, compile, compile_path};
use msk::diag::Source;
use msk::eval::{Evaluator, FrictionMode, Modes};
use msk::sim::{Inputs, Method, Stepper};
use std::path::Path;

pub fn model(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name)
}

/// `NAME=VALUE` test arguments, parsed as the command line parses them.
pub fn parse_sets(sets: &[&str]) -> Vec<msk::syntax::Assignment> {
    sets.iter()
        .map(|s| msk::syntax::parse_assignment(s).expect("a NAME=VALUE test argument"))
        .collect()
}

pub fn load(
    name: &str,
    subject: Option<&str>,
    experiment: Option<&str>,
    sets: &[&str],
) -> Compiled {
    let opts = Options {
        subject: subject.map(String::from),
        experiment: experiment.map(String::from),
        sets: parse_sets(sets),
    };
    match compile_path(&model(name), &opts) {
        Ok(c) => c,
        Err(e) => panic!("{}", e.render()),
    }
}

pub fn from_text(text: &str, sets: &[&str]) -> Compiled {
    let opts = Options {
        sets: parse_sets(sets),
        ..Options::default()
    };
    match compile(&Source::new("test.msk", text), &opts) {
        Ok(c) => c,
        Err(e) => panic!("{}", e.render()),
    }
}

pub fn dopri(rtol: f64) -> Method {
    Method::Dopri5 {
        rtol,
        atol: rtol * 1e-2,
    }
}

/// Simulates to t_end and returns the evaluator-owned stepper's samples of
/// the given quantities at the given times.
pub fn run(
    c: &Compiled,
    method: Method,
    t_end: f64,
    times: &[f64],
    names: &[&str],
) -> Vec<Vec<f64>> {
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, method).expect("start");
    st.advance_to(t_end).expect("simulate");
    let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
    st.solution().sample(times, &names).expect("sample")
}

/// Modes consistent with a state (what the simulator would hold there).
pub fn modes_at(ev: &Evaluator, x: &[f64], u: &[f64]) -> Modes {
    let mut ws = ev.workspace();
    let n = ev.n_switches();
    let mut modes = vec![false; n];
    let mut z = vec![0.0; n];
    for _ in 0..3 {
        ev.zero_crossings(&mut ws, 0.0, x, u, &modes, &mut z);
        modes = z.iter().map(|v| *v > 0.0).collect();
    }
    Modes {
        switches: modes,
        friction: vec![FrictionMode::Positive; ev.model.frictions.len()],
    }
}

/// Complete elliptic integral of the first kind K(k) by the AGM.
pub fn ellip_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0f64, (1.0 - k * k).sqrt());
    for _ in 0..60 {
        let an = 0.5 * (a + b);
        b = (a * b).sqrt();
        a = an;
    }
    std::f64::consts::PI / (2.0 * a)
}

/// Classical RK4 on a plain function, for independent reference solutions.
pub fn rk4<F: Fn(&[f64], &mut [f64])>(f: F, x0: &[f64], h: f64, steps: usize) -> Vec<Vec<f64>> {
    let n = x0.len();
    let mut x = x0.to_vec();
    let mut out = vec![x.clone()];
    let (mut k1, mut k2, mut k3, mut k4, mut tmp) = (
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
        vec![0.0; n],
    );
    for _ in 0..steps {
        f(&x, &mut k1);
        for i in 0..n {
            tmp[i] = x[i] + 0.5 * h * k1[i];
        }
        f(&tmp, &mut k2);
        for i in 0..n {
            tmp[i] = x[i] + 0.5 * h * k2[i];
        }
        f(&tmp, &mut k3);
        for i in 0..n {
            tmp[i] = x[i] + h * k3[i];
        }
        f(&tmp, &mut k4);
        for i in 0..n {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        out.push(x.clone());
    }
    out
}

/// The tests' one pseudo-random generator: xorshift64, uniform deviates
/// and Gaussian ones by Box-Muller. Hand-written so that a test's samples
/// stay the same whatever a crate's next version does.
pub struct Noise(u64);

impl Noise {
    /// A generator whose state is spread from `seed`.
    pub fn new(seed: u64) -> Noise {
        Noise(seed.wrapping_mul(0x9E3779B97F4A7C15) | 1)
    }
    /// A generator whose state is `seed` itself (non-zero).
    pub fn from_state(seed: u64) -> Noise {
        Noise(seed)
    }
    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    /// Uniform in (lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal.
    pub fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

/// A progress receiver that keeps what it was told, as a display would.
#[derive(Clone, Default)]
pub struct Recorded(std::sync::Arc<std::sync::Mutex<(u64, String, bool)>>);

impl Recorded {
    pub fn progress(&self) -> msk::progress::Progress {
        use msk::progress::Update;
        let state = self.0.clone();
        msk::progress::Progress::new(move |u| {
            let mut s = state.lock().unwrap();
            match u {
                Update::Message(m) => s.1 = m.to_string(),
                Update::Position(n) => s.0 = n,
                Update::Inc(n) => s.0 += n,
                Update::Finished => s.2 = true,
            }
        })
    }
    pub fn position(&self) -> u64 {
        self.0.lock().unwrap().0
    }
    pub fn message(&self) -> String {
        self.0.lock().unwrap().1.clone()
    }
    pub fn is_finished(&self) -> bool {
        self.0.lock().unwrap().2
    }
}
