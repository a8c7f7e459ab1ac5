//! Mutation fuzzing of the data readers on real files: the bundled trials,
//! the MVC readings, a pendule_pi log and a rotary-pendulum record, with
//! bytes replaced, tokens inserted (quotes, separators, extreme numbers, a
//! non-breaking space), ranges deleted and duplicated. Every case must come
//! back as a table or an error, never a panic, within a time bound; a
//! table that comes back must be whole (one value per time, times finite
//! and increasing).
//!
//! `MSK_FUZZ_CASES` (default 10000) and `MSK_FUZZ_SECONDS` (default 20)
//! bound the run as in tests/fuzz.rs; `MSK_FUZZ_SEED` picks the seed.

use msk::data::{self, LoadOptions};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};
use std::path::Path;
use std::time::{Duration, Instant};

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(default)
}

/// The longest any one case may take: parsing a few kB is microseconds,
/// so this only catches a hang or a blow-up (generous for a loaded machine).
const CASE_BOUND: Duration = Duration::from_secs(2);

/// Real files, each cut to its first `lines` lines to keep cases fast.
fn inputs() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    [
        ("models/data/elbow_P2_exp2.csv", 120),
        ("models/data/elbow_P2_exp3_dry_friction.csv", 120),
        ("tests/data/mvc/p2_flexion.csv", 100),
        ("tests/data/mvc/p7_flexion.csv", 100),
        (
            "tests/data/real/pendule_pi_free_swing/logged_angles.csv",
            150,
        ),
        (
            "tests/data/real/rotary_pendulum_free_swing/pendulum_free_swing_data_01.txt",
            150,
        ),
    ]
    .iter()
    .map(|(rel, lines)| {
        let text = std::fs::read_to_string(root.join(rel)).unwrap();
        let cut: Vec<&str> = text.lines().take(*lines).collect();
        (rel.to_string(), cut.join("\n") + "\n")
    })
    .collect()
}

const TOKENS: &[&str] = &[
    ",",
    "\"",
    "\n",
    "\r\n",
    "#",
    " ",
    "\u{a0}",
    "\t",
    ";",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-0",
    "1e999",
    "9999999999999999999999",
    "[ms]",
    "[deg]",
    "[rad]",
    "[N]",
    "[",
    "]",
    "time",
    "theta",
    "note",
    "force_sd [N]",
    "e",
    "-",
    ".",
    "packet",
    "\u{0}",
];

#[derive(Clone, Debug)]
enum Edit {
    Byte(prop::sample::Index, u8),
    Insert(prop::sample::Index, &'static str),
    Delete(prop::sample::Index, usize),
    Duplicate(prop::sample::Index, usize, prop::sample::Index),
}

fn edit() -> impl Strategy<Value = Edit> {
    let idx = any::<prop::sample::Index>;
    prop_oneof![
        (idx(), any::<u8>()).prop_map(|(i, b)| Edit::Byte(i, b)),
        (idx(), prop::sample::select(TOKENS)).prop_map(|(i, t)| Edit::Insert(i, t)),
        (idx(), 1usize..60).prop_map(|(i, n)| Edit::Delete(i, n)),
        (idx(), 1usize..200, idx()).prop_map(|(i, n, j)| Edit::Duplicate(i, n, j)),
    ]
}

fn mutate(text: &str, edits: &[Edit]) -> String {
    let mut b = text.as_bytes().to_vec();
    for e in edits {
        let len = b.len().max(1);
        match e {
            Edit::Byte(i, v) if !b.is_empty() => {
                let k = i.index(len);
                b[k] = *v;
            }
            Edit::Byte(..) => {}
            Edit::Insert(i, t) => {
                let k = i.index(len + 1).min(b.len());
                b.splice(k..k, t.bytes());
            }
            Edit::Delete(i, n) => {
                let k = i.index(len).min(b.len());
                let end = (k + n).min(b.len());
                b.drain(k..end);
            }
            Edit::Duplicate(i, n, j) => {
                let k = i.index(len).min(b.len());
                let end = (k + n).min(b.len());
                let piece = b[k..end].to_vec();
                let at = j.index(b.len() + 1);
                b.splice(at..at, piece);
            }
        }
    }
    // A file that is not UTF-8 is refused when read; the readers see text.
    String::from_utf8_lossy(&b).into_owned()
}

/// A table that came back is whole.
fn check_table(name: &str, t: &data::Table) {
    assert!(!t.times.is_empty(), "{name}: an empty table");
    assert!(
        t.times.iter().all(|v| v.is_finite()),
        "{name}: a non-finite time"
    );
    assert!(
        t.times.windows(2).all(|w| w[1] > w[0]),
        "{name}: times not increasing"
    );
    for (n, c) in t.names.iter().zip(&t.columns) {
        assert_eq!(c.len(), t.times.len(), "{name}: column `{n}`");
    }
}

#[test]
fn mutated_data_files_never_panic() {
    let files = inputs();
    let cfg = Config {
        cases: env_u64("MSK_FUZZ_CASES", 10000) as u32,
        rng_seed: RngSeed::Fixed(env_u64("MSK_FUZZ_SEED", 0x6461_7461)),
        failure_persistence: None,
        max_shrink_time: 30_000,
        ..Config::default()
    };
    let limit = Duration::from_secs(env_u64("MSK_FUZZ_SECONDS", 20));
    let start = Instant::now();
    let tally = std::cell::Cell::new([0usize; 3]);
    let strategy = (
        0..files.len(),
        prop::collection::vec(edit(), 1..6),
        0usize..4,
    );
    let result = TestRunner::new(cfg).run(&strategy, |(f, edits, packet)| {
        if start.elapsed() > limit {
            return Ok(());
        }
        let (name, text) = &files[f];
        let text = mutate(text, &edits);
        let t0 = Instant::now();
        let opts = LoadOptions {
            angle_name: None,
            packet: Some(packet),
            sync: false,
        };
        let loaded = data::load_text(name, &text, &opts);
        let mvc = msk::mvc::data::parse_csv(&text);
        let took = t0.elapsed();
        prop_assert!(took < CASE_BOUND, "{name}: {took:?} for one case");
        let mut n = tally.get();
        match &loaded {
            Ok((t, _)) => {
                check_table(name, t);
                n[0] += 1;
            }
            Err(e) => {
                prop_assert!(!e.to_string().is_empty());
                n[1] += 1;
            }
        }
        if mvc.is_ok() {
            n[2] += 1;
        }
        tally.set(n);
        Ok(())
    });
    let n = tally.get();
    eprintln!(
        "data mutations: {} cases in {:.1} s: {} read as a table, {} refused; {} read as MVC readings",
        n[0] + n[1],
        start.elapsed().as_secs_f64(),
        n[0],
        n[1],
        n[2]
    );
    if let Err(e) = result {
        panic!("{e}");
    }
    // Mutations must leave some files readable, or only the refusals are tested.
    assert!(n[0] + n[1] < 50 || n[0] > 0, "{n:?}");
}
