//! Property tests of "never a panic on any input". Inputs: random
//! streams of the language's own tokens; models generated from the
//! grammar's productions; a one-joint template with every value random;
//! random byte and word mutations of the bundled models (replaced,
//! inserted, deleted, duplicated and swapped tokens); their numbers set to
//! extreme values; deeply nested and very long expressions. Each must come back from the parser and checker
//! as a model or as located diagnostics, and a model that compiles must
//! start and run a short simulation (or fail with an error), all without a
//! panic or a stack overflow, and each case within `MSK_FUZZ_CASE_SECONDS`.
//!
//! Bounded for CI: `MSK_FUZZ_CASES` cases per property (default 10000), and
//! each property stops taking new cases after `MSK_FUZZ_SECONDS` (default
//! 20 s) of wall-clock time. `MSK_FUZZ_SEED` picks the random seed (default
//! fixed, so CI runs are reproducible); `MSK_FUZZ_DUMP=1` prints every
//! refused input with its diagnostics, to see what the generators reach.

use msk::compile::{Options, compile};
use msk::diag::Source;
use msk::eval::Evaluator;
use msk::sim::{Inputs, Method, Stepper};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use std::time::{Duration, Instant};

const MODELS: &[(&str, &str)] = &[
    ("pendulum.msk", include_str!("../models/pendulum.msk")),
    (
        "double_pendulum.msk",
        include_str!("../models/double_pendulum.msk"),
    ),
    ("elbow.msk", include_str!("../models/elbow.msk")),
    (
        "hill_modified.msk",
        include_str!("../models/hill_modified.msk"),
    ),
    (
        "hill_classical.msk",
        include_str!("../models/hill_classical.msk"),
    ),
];

/// Every keyword of grammar/msk.pest.
const KEYWORDS: &[&str] = &[
    "model",
    "gravity",
    "down",
    "angle",
    "param",
    "estimate",
    "in",
    "guess",
    "let",
    "subject",
    "default",
    "segment",
    "fixed",
    "mass",
    "com",
    "inertia",
    "check",
    "about",
    "joint",
    "bar",
    "cylinder",
    "rod",
    "load",
    "drag",
    "hinge",
    "slider",
    "coordinate",
    "absolute",
    "start",
    "velocity",
    "offset",
    "axis",
    "range",
    "damping",
    "friction",
    "limit",
    "above",
    "below",
    "stiffness",
    "when",
    "entering",
    "muscle",
    "modified_hill",
    "classical_hill",
    "path",
    "wrap",
    "radius",
    "cw",
    "ccw",
    "on",
    "arc",
    "straight",
    "at",
    "tendon",
    "rigid",
    "compliant",
    "slack",
    "rest",
    "spring",
    "series",
    "damper",
    "contractile",
    "input",
    "activation",
    "torque",
    "output",
    "sensor",
    "delay",
    "experiment",
    "data",
    "duration",
];

/// Names a model might use, functions, constants and qualified outputs.
const IDENTS: &[&str] = &[
    "theta",
    "theta_dot",
    "theta_a",
    "theta_b",
    "x",
    "x_dot",
    "m",
    "l",
    "g",
    "k",
    "b",
    "c",
    "alpha",
    "ground",
    "bar",
    "forearm",
    "upper_arm",
    "elbow",
    "pivot",
    "biceps",
    "triceps",
    "F_ce1",
    "u",
    "P1",
    "P2",
    "exp1",
    "t",
    "pi",
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "atan2",
    "sqrt",
    "exp",
    "ln",
    "abs",
    "sign",
    "min",
    "max",
    "step",
    "nosuch",
    "energy.total",
    "biceps.force",
    "gravity.torque",
    "elbow.angle",
    "_",
    "a1",
];

const NUMBERS: &[&str] = &[
    "0",
    "1",
    "2",
    "0.5",
    ".5",
    "1.",
    "9.81",
    "180",
    "1e-3",
    "2.5E+2",
    "1e308",
    "1e999",
    "123456789012345678901234567890",
    "0.000000001",
    "1e-320",
    "00",
    "3",
];

const UNITS: &[&str] = &[
    "m",
    "mm",
    "cm",
    "km",
    "kg",
    "g",
    "mg",
    "s",
    "ms",
    "us",
    "min",
    "rad",
    "mrad",
    "deg",
    "rev",
    "rpm",
    "N",
    "kN",
    "mN",
    "J",
    "mJ",
    "W",
    "Pa",
    "kPa",
    "Hz",
    "percent",
    "N/m",
    "N s/m",
    "N m",
    "N m/rad",
    "N m s/rad",
    "m/s^2",
    "kg m^2",
    "m^-1",
    "m^2",
    "s^-2",
    "m^99",
    "m^99999999999",
    "N/(m s)",
    "rad/s",
];

const PUNCT: &[&str] = &[
    "+",
    "-",
    "*",
    "/",
    "^",
    "=",
    "==",
    ",",
    ":",
    "..",
    ".",
    "(",
    ")",
    "[",
    "]",
    "{",
    "}",
    "->",
    "\"",
    "\"x.csv\"",
    "\"\"",
    "#",
    "# comment\n",
    "\n",
    "\t",
    ";",
    "@",
    "é",
    "\u{0}",
];

/// `--set` values and names, good and bad.
const SETS: &[&str] = &[
    "theta=45deg",
    "theta=abc",
    "theta=3kg",
    "nosuch=1",
    "theta",
    "=",
    "theta=",
    "theta=1e999",
    "theta=-0.2",
    "theta_dot=1 rad/s",
    "m=1kg",
    "m=0kg",
    "m=-1 kg",
    "m_load=2 kg",
    "c=1 N m s/rad",
    "k_p=0 N/m",
    "b=-1 N s/m",
    "x=0.5 m",
    "x=-10 m",
    "alpha=90deg",
    "F_ce1=10 N",
    "u=5 N",
    "theta_a=1e-300 rad",
    "I_pivot=0 kg m^2",
    "d21=1 m",
    "l_com=-1 m",
    "theta=1 m^99999",
];

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(default)
}

fn config() -> Config {
    Config {
        cases: env_u64("MSK_FUZZ_CASES", 10000) as u32,
        rng_seed: RngSeed::Fixed(env_u64("MSK_FUZZ_SEED", 0x6d73_6b21)),
        failure_persistence: None,
        max_shrink_time: 30_000,
        ..Config::default()
    }
}

/// The longest one case may take (`MSK_FUZZ_CASE_SECONDS`, default 10 s:
/// a case takes milliseconds; this catches a run that its integration
/// bounds fail to stop, with room for a loaded machine).
fn case_bound() -> Duration {
    Duration::from_secs(env_u64("MSK_FUZZ_CASE_SECONDS", 10))
}

/// Wall-clock budget of one property: true once it is spent.
struct Budget {
    start: Instant,
    limit: Duration,
}

impl Budget {
    fn new() -> Budget {
        Budget {
            start: Instant::now(),
            limit: Duration::from_secs(env_u64("MSK_FUZZ_SECONDS", 20)),
        }
    }
    fn spent(&self) -> bool {
        self.start.elapsed() > self.limit
    }
}

/// One input through the whole pipeline: parse, check, render every
/// diagnostic, and for a model that compiles, print it, serialise it,
/// build the evaluator and simulate 0.05 s. Errors are fine; only a panic
/// (or a diagnostic without its promised location) fails.
fn exercise(name: &str, text: &str, opts: &Options) -> Reached {
    let source = Source::new(name, text);
    match compile(&source, opts) {
        Err(e) => {
            let rendered = e.render();
            if std::env::var("MSK_FUZZ_DUMP").is_ok() {
                eprintln!("----\n{text}\n{rendered}");
            }
            assert!(!rendered.is_empty(), "an error renders to nothing");
            assert!(
                !e.message().is_empty(),
                "an error without a message:\n{rendered}"
            );
            let has_span = e
                .diagnostics
                .iter()
                .find(|d| d.is_error())
                .is_some_and(|d| d.span.is_some());
            if has_span {
                let loc = e.location().expect("a located error has a location");
                assert!(loc.starts_with(&format!("{name}:")), "{loc}");
                assert!(
                    rendered.contains(&loc),
                    "the rendering does not name {loc}:\n{rendered}"
                );
            }
            let _ = e.to_string();
            if msk::syntax::parse(&source).is_err() {
                Reached::Parse
            } else {
                Reached::Check
            }
        }
        Ok(c) => {
            let _ = c.render_warnings();
            let _ = msk::ir::print::model_text(&c.model);
            let json = serde_json::to_string(&c.model).expect("a compiled model serialises");
            assert!(json.starts_with('{'));
            let ev = Evaluator::new(c.model.clone());
            let method = Method::Dopri5 {
                rtol: 1e-6,
                atol: 1e-8,
            };
            let Ok(mut st) = Stepper::new(&ev, None, 0.0, None, Inputs::Model, method) else {
                return Reached::Compiled;
            };
            st.max_events = 2_000;
            // The simulator's own bound, smaller than the command line's
            // (2 million steps) so that a stiff case ends in about a second.
            st.max_steps = 200_000;
            if st.advance_to(0.05).is_err() {
                return Reached::Compiled;
            }
            let times = msk::sim::grid(0.0, 0.05, 0.01);
            let _ = st.solution().sample(&times, &c.model.outputs);
            Reached::Simulated
        }
    }
}

fn pick(list: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop::sample::select(list).prop_map(str::to_string)
}

/// One token of the language, or a stray character.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => pick(KEYWORDS),
        4 => pick(IDENTS),
        2 => pick(NUMBERS),
        3 => (pick(NUMBERS), pick(UNITS)).prop_map(|(n, u)| format!("{n} {u}")),
        1 => (pick(NUMBERS), pick(UNITS)).prop_map(|(n, u)| format!("{n}{u}")),
        2 => pick(UNITS),
        4 => pick(PUNCT),
        1 => "[a-z_][a-z0-9_]{0,8}",
        1 => any::<char>().prop_map(|c| c.to_string()),
    ]
}

/// Tokens joined by a space, a newline or nothing.
fn token_stream() -> impl Strategy<Value = String> {
    let sep = prop_oneof![6 => Just(" "), 2 => Just("\n"), 1 => Just("")];
    (any::<bool>(), prop::collection::vec((token(), sep), 0..150)).prop_map(|(header, toks)| {
        let mut s = if header {
            "model fz \"fuzz\"\n".to_string()
        } else {
            String::new()
        };
        for (t, sep) in toks {
            s.push_str(&t);
            s.push_str(sep);
        }
        s
    })
}

/// Names of the grammar-guided generator: few, so that declarations and
/// uses meet.
const NAMES: &[&str] = &[
    "ground", "bar", "arm", "pivot", "theta", "x", "m", "k", "b", "l", "u", "mu", "S1", "e1",
];
const NAME_USES: &[&str] = &[
    "ground",
    "bar",
    "arm",
    "pivot",
    "theta",
    "theta_dot",
    "x",
    "x_dot",
    "m",
    "k",
    "b",
    "l",
    "u",
    "mu",
    "t",
    "pi",
    "energy.total",
    "mu.force",
    "pivot.angle",
    "gravity.torque",
    "mu.length",
];
/// Numbers the generator writes into expressions (all parse).
const VALUES: &[&str] = &[
    "0", "1", "2", "0.5", "0.1", "10", "9.81", "180", "90", "1e-3", "0.05", "100", "1e308",
    "1e-300",
];
const FUNCS: &[&str] = &[
    "sin", "cos", "sqrt", "exp", "ln", "abs", "sign", "min", "max", "step", "atan2", "asin",
    "nosuch",
];

fn name() -> impl Strategy<Value = String> {
    pick(NAMES)
}

/// An expression: numbers with units, names, calls, operators.
fn expr() -> BoxedStrategy<String> {
    let leaf = prop_oneof![
        3 => (pick(VALUES), pick(UNITS)).prop_map(|(n, u)| format!("{n} {u}")),
        2 => pick(VALUES),
        3 => pick(NAME_USES),
    ];
    leaf.prop_recursive(3, 12, 3, |inner| {
        prop_oneof![
            3 => (inner.clone(), pick(&["+", "-", "*", "/", "^"]), inner.clone()).prop_map(|(a, o, b)| format!("{a} {o} {b}")),
            1 => inner.clone().prop_map(|a| format!("-{a}")),
            1 => inner.clone().prop_map(|a| format!("({a})")),
            2 => (pick(FUNCS), prop::collection::vec(inner, 0..3)).prop_map(|(f, a)| format!("{f}({})", a.join(", "))),
        ]
    })
    .boxed()
}

fn opt(s: impl Strategy<Value = String>) -> impl Strategy<Value = String> {
    opt_p(0.6, s)
}

/// `s` with probability `p`, else nothing.
fn opt_p(p: f64, s: impl Strategy<Value = String>) -> impl Strategy<Value = String> {
    prop::option::weighted(p, s).prop_map(Option::unwrap_or_default)
}

fn many(
    s: impl Strategy<Value = String>,
    n: std::ops::Range<usize>,
) -> impl Strategy<Value = String> {
    prop::collection::vec(s, n).prop_map(|v| v.join("\n  "))
}

/// One declaration, following the grammar.
fn statement() -> impl Strategy<Value = String> {
    let e = expr;
    let segment_item = prop_oneof![
        (e()).prop_map(|v| format!("mass {v}")),
        (e()).prop_map(|v| format!("com {v}")),
        (e(), e()).prop_map(|(a, b)| format!("com ({a}, {b})")),
        (pick(&["", "check "]), e(), pick(&["com", "joint"]))
            .prop_map(|(c, v, a)| format!("{c}inertia {v} about {a}")),
        (
            pick(&["bar", "cylinder", "rod"]),
            many(
                (pick(&["length", "width", "radius", "mass", "foo"]), e())
                    .prop_map(|(k, v)| format!("{k} = {v}")),
                1..4
            ),
            pick(&["com", "joint"])
        )
            .prop_map(|(s, a, b)| format!("inertia {s}({}) about {b}", a.replace("\n  ", ", "))),
        (e(), e()).prop_map(|(a, b)| format!("load {a} at {b}")),
        e().prop_map(|v| format!("drag {v}")),
    ];
    let joint_item = prop_oneof![
        3 => (name(), pick(&["", " absolute"]), opt(e().prop_map(|v| format!(" start {v}"))), opt(e().prop_map(|v| format!(" velocity {v}"))))
            .prop_map(|(n, a, s, v)| format!("coordinate {n}{a}{s}{v}")),
        1 => (e(), e()).prop_map(|(a, b)| format!("range {a} .. {b}")),
        1 => e().prop_map(|v| format!("damping {v}")),
        1 => e().prop_map(|v| format!("friction {v}")),
        1 => e().prop_map(|v| format!("offset {v}")),
        1 => e().prop_map(|v| format!("axis {v}")),
        1 => (pick(&["above", "below"]), e(), e(), opt((e(), pick(&["", " when entering"])).prop_map(|(d, w)| format!(" damping {d}{w}"))))
            .prop_map(|(s, a, k, d)| format!("limit {s} {a} stiffness {k}{d}")),
    ];
    let node = prop_oneof![
        3 => (name(), e()).prop_map(|(s, v)| format!("{s} at {v}")),
        1 => (name(), e(), pick(&["cw", "ccw"])).prop_map(|(j, r, d)| format!("wrap {j} radius {r} {d}")),
        1 => (name(), name(), e()).prop_map(|(s, c, v)| format!("{s} on arc straight at {c} = {v}")),
    ];
    let muscle_item = prop_oneof![
        2 => (name(), e(), prop::collection::vec(node, 1..4)).prop_map(|(s, v, n)| format!("path {s} at {v} -> {}", n.join(" -> "))),
        1 => e().prop_map(|v| format!("tendon rigid {v}")),
        1 => (e(), e()).prop_map(|(a, b)| format!("tendon compliant slack {a} stiffness {b}")),
        1 => e().prop_map(|v| format!("rest {v}")),
        1 => e().prop_map(|v| format!("spring {v}")),
        1 => (e(), e()).prop_map(|(a, b)| format!("series {a} rest {b}")),
        1 => e().prop_map(|v| format!("damper {v}")),
        1 => (name(), opt(e().prop_map(|v| format!(" activation {v}")))).prop_map(|(n, a)| format!("contractile input {n}{a}")),
    ];
    let assign = || (pick(NAME_USES), e()).prop_map(|(n, v)| format!("{n} = {v}"));
    prop_oneof![
        2 => (e(), opt(prop_oneof![Just(" down".to_string()), e().prop_map(|v| format!(" angle {v}"))])).prop_map(|(g, d)| format!("gravity {g}{d}")),
        3 => (name(), opt(pick(UNITS).prop_map(|u| format!(" : {u}"))), opt(e().prop_map(|v| format!(" = {v}")))).prop_map(|(n, u, v)| format!("param {n}{u}{v}")),
        1 => (name(), pick(UNITS), opt(e().prop_map(|v| format!(" = {v}"))), opt((e(), e()).prop_map(|(a, b)| format!(" in [{a}, {b}]"))), opt(e().prop_map(|v| format!(" guess {v}"))))
            .prop_map(|(n, u, v, b, g)| format!("estimate {n} : {u}{v}{b}{g}")),
        1 => (name(), e()).prop_map(|(n, v)| format!("let {n} = {v}")),
        1 => (name(), pick(&["", " default"]), many(assign(), 0..4)).prop_map(|(n, d, a)| format!("subject {n}{d} {{\n  {a}\n}}")),
        2 => (name(), opt(e().prop_map(|v| format!(" angle {v}")))).prop_map(|(n, a)| format!("segment {n} fixed{a}")),
        3 => (name(), many(segment_item, 0..5)).prop_map(|(n, b)| format!("segment {n} {{\n  {b}\n}}")),
        3 => (name(), pick(&["hinge", "slider"]), name(), name(), opt(e().prop_map(|v| format!(" at {v}"))), many(joint_item, 0..5))
            .prop_map(|(n, k, p, c, a, b)| format!("joint {n} {k} {p} -> {c}{a} {{\n  {b}\n}}")),
        2 => (name(), pick(&["modified_hill", "classical_hill"]), many(muscle_item, 0..7)).prop_map(|(n, k, b)| format!("muscle {n} {k} {{\n  {b}\n}}")),
        1 => (name(), pick(UNITS), name()).prop_map(|(n, u, j)| format!("input {n} : {u} torque on {j}")),
        1 => prop::collection::vec(pick(NAME_USES), 1..4).prop_map(|v| format!("output {}", v.join(", "))),
        1 => (name(), e(), opt(e().prop_map(|v| format!(" offset {v}"))), opt(e().prop_map(|v| format!(" delay {v}"))))
            .prop_map(|(n, v, o, d)| format!("sensor {n} = {v}{o}{d}")),
        1 => (name(), many(prop_oneof![assign(), e().prop_map(|v| format!("duration {v}")), Just("data \"d.csv\"".to_string())], 0..4))
            .prop_map(|(n, b)| format!("experiment {n} {{\n  {b}\n}}")),
    ]
}

/// A model built from the grammar's productions, then lightly corrupted
/// at the token level (a token dropped, replaced or inserted).
fn grammar_model() -> impl Strategy<Value = String> {
    let edit = (any::<prop::sample::Index>(), any::<u8>(), token());
    let words = prop_oneof![2 => Just(Vec::new()), 1 => prop::collection::vec(edit, 1..3)];
    (prop::collection::vec(statement(), 1..12), words).prop_map(|(stmts, edits)| {
        let text = format!("model g\n{}\n", stmts.join("\n"));
        mutate_words(&text, &edits)
    })
}

/// A value for a slot that wants `units`: mostly a plausible number in one
/// of them (negative, zero and huge now and then), sometimes any expression.
fn val(units: &'static [&'static str]) -> BoxedStrategy<String> {
    prop_oneof![
        140 => (pick(&["0.05", "0.1", "0.2", "0.3", "1", "2", "0.01", "90", "45", "150"]), pick(units)).prop_map(|(n, u)| format!("{n} {u}")),
        3 => (pick(&["0", "-1", "-0.05", "1e300", "1e-300", "100000"]), pick(units)).prop_map(|(n, u)| format!("{n} {u}")),
        1 => expr(),
    ]
    .boxed()
}

/// Unit names to pick from.
type Units = &'static [&'static str];

const LEN: &[&str] = &["m", "mm"];
const ANG: &[&str] = &["deg", "rad"];

/// A one-joint model with an optional muscle, every slot random: the
/// structure is mostly valid, so the values reach the mechanics, the muscle
/// paths, the range checks and the simulator.
fn template_model() -> impl Strategy<Value = String> {
    let gravity = (
        val(&["m/s^2"]),
        opt(val(ANG).prop_map(|a| format!(" angle {a}"))),
    )
        .prop_map(|(g, a)| format!("gravity {g}{a}"));
    let params = (val(&["kg"]), val(&["N/m"]), val(&["N s/m"]), val(LEN), opt(prop_oneof![
        4 => Just("estimate c : N m s/rad in [0, 1] guess 0.01".to_string()),
        1 => (val(&["N m s/rad"]), val(&["N m s/rad"])).prop_map(|(a, b)| format!("estimate c : N m s/rad in [{a}, {b}] guess 0.01 N m s/rad")),
    ]))
        .prop_map(|(m, k, b, l, c)| format!("param m = {m}\nparam k = {k}\nparam b = {b}\nparam l = {l}\n{c}"));
    let ground = opt(val(ANG).prop_map(|a| format!(" angle {a}")))
        .prop_map(|a| format!("segment ground fixed{a}"));
    let inertia = prop_oneof![
        3 => (val(&["kg m^2"]), pick(&["com", "joint"])).prop_map(|(v, a)| format!("inertia {v} about {a}")),
        2 => (pick(&["bar(length = L, width = W)", "cylinder(radius = W, length = L)", "rod(length = L)", "rod(length = L, mass = M)"]), val(LEN), val(LEN), val(&["kg"]), pick(&["com", "joint"]))
            .prop_map(|(s, l, w, m, a)| format!("inertia {} about {a}", s.replace('L', &l).replace('W', &w).replace('M', &m))),
        1 => Just(String::new()),
    ];
    let inertia = prop_oneof![8 => inertia, 1 => Just(String::new())];
    let arm = (
        opt_p(0.95, val(&["kg"]).prop_map(|m| format!("mass {m}"))),
        opt(prop_oneof![
            val(LEN),
            (val(LEN), val(LEN)).prop_map(|(a, b)| format!("({a}, {b})"))
        ]
        .prop_map(|c| format!("com {c}"))),
        inertia,
        opt((val(&["kg"]), val(LEN)).prop_map(|(m, d)| format!("load {m} at {d}"))),
        opt(val(&["kg m^2"]).prop_map(|d| format!("drag {d}"))),
    )
        .prop_map(|(m, c, i, l, d)| {
            format!("segment arm {{\n  {m}\n  {c}\n  {i}\n  {l}\n  {d}\n}}")
        });
    let kind = prop_oneof![5 => Just(true), 1 => Just(false)];
    let joint = kind.prop_flat_map(|hinge| {
        let (pos, vel, damp, tq, stiff): (Units, Units, Units, Units, Units) = if hinge {
            (ANG, &["rad/s", "deg/s"], &["N m s/rad"], &["N m"], &["N m/rad"])
        } else {
            (LEN, &["m/s"], &["N s/m"], &["N"], &["N/m"])
        };
        (
            Just(if hinge { "hinge" } else { "slider" }),
            opt(val(LEN).prop_map(|a| format!(" at {a}"))),
            (pick(&["", "", " absolute"]), opt(val(pos).prop_map(|v| format!(" start {v}"))), opt(val(vel).prop_map(|v| format!(" velocity {v}")))),
            opt(prop_oneof![
                6 => (pick(&["-180", "-90", "0", "10"]), pick(&["90", "180", "200"]), pick(pos)).prop_map(|(a, b, u)| format!("range {a} {u} .. {b} {u}")),
                1 => (val(pos), val(pos)).prop_map(|(a, b)| format!("range {a} .. {b}")),
            ]),
            opt(val(damp).prop_map(|v| format!("damping {v}"))),
            opt(val(tq).prop_map(|v| format!("friction {v}"))),
            prop::collection::vec((pick(&["above", "below"]), val(pos), val(stiff), opt((val(damp), pick(&["", " when entering"])).prop_map(|(d, w)| format!(" damping {d}{w}")))), 0..2),
        )
    })
    .prop_map(|(k, at, (abs, st, vel), r, d, f, lims)| {
        let lims: Vec<String> = lims.into_iter().map(|(s, a, k, d)| format!("limit {s} {a} stiffness {k}{d}")).collect();
        format!("joint pivot {k} ground -> arm{at} {{\n  coordinate theta{abs}{st}{vel}\n  {r}\n  {d}\n  {f}\n  {}\n}}", lims.join("\n  "))
    });
    let path = prop_oneof![
        2 => (val(LEN), val(LEN)).prop_map(|(a, b)| format!("path ground at {a} -> arm at {b}")),
        2 => (val(LEN), val(LEN), pick(&["cw", "ccw"]), val(LEN)).prop_map(|(a, r, d, b)| format!("path ground at {a} -> wrap pivot radius {r} {d} -> arm at {b}")),
        2 => (val(LEN), val(LEN), pick(&["cw", "ccw"]), val(ANG)).prop_map(|(a, r, d, q)| format!("path ground at {a} -> wrap pivot radius {r} {d} -> arm on arc straight at theta = {q}")),
    ];
    let tendon = prop_oneof![
        2 => Just(String::new()),
        2 => val(LEN).prop_map(|t| format!("tendon rigid {t}")),
        1 => (val(LEN), val(&["N/m"])).prop_map(|(a, k)| format!("tendon compliant slack {a} stiffness {k}")),
    ];
    let muscle = (
        pick(&["modified_hill", "classical_hill"]),
        path,
        tendon,
        opt_p(0.9, val(LEN).prop_map(|r| format!("rest {r}"))),
        pick(&["spring k", "spring 10 N/m", ""]),
        pick(&["damper b", "damper 1 N s/m", ""]),
        opt_p(
            0.7,
            (val(&["N/m"]), val(LEN)).prop_map(|(k, r)| format!("series {k} rest {r}")),
        ),
        opt(
            opt(val(&["s", "ms"]).prop_map(|a| format!(" activation {a}")))
                .prop_map(|a| format!("contractile input u{a}")),
        ),
    )
        .prop_map(|(k, p, t, r, sp, d, se, c)| {
            format!("muscle mu {k} {{\n  {p}\n  {t}\n  {r}\n  {sp}\n  {d}\n  {se}\n  {c}\n}}")
        });
    let experiment = (
        opt(val(ANG).prop_map(|v| format!("theta = {v}"))),
        opt(val(&["N"]).prop_map(|v| format!("u = {v} * step(t - 0.01 s)"))),
        opt(val(&["s"]).prop_map(|v| format!("duration {v}"))),
    )
        .prop_map(|(a, b, c)| format!("experiment e1 {{ {a} {b} {c} }}"));
    let outputs = prop::collection::vec(prop_oneof![
        9 => pick(&["theta", "theta_dot", "energy.total", "pivot.angle", "gravity.torque", "pivot.limit_torque"]),
        1 => pick(&["mu.force", "mu.length", "mu.moment_arm", "mu.velocity", "thetaa"]),
    ], 0..4)
        .prop_map(|o| if o.is_empty() { String::new() } else { format!("output {}", o.join(", ")) });
    (
        gravity,
        params,
        ground,
        arm,
        joint,
        opt(muscle),
        opt(experiment),
        outputs,
    )
        .prop_map(|(g, p, gr, a, j, m, e, o)| {
            // The input `u` exists only with the muscle.
            let e = match e.split_once(" u = ") {
                Some((head, _)) if m.is_empty() => format!("{head} }}"),
                _ => e,
            };
            format!("model tpl\n{g}\n{p}\n{gr}\n{a}\n{j}\n{m}\n{e}\n{o}\n")
        })
}

fn options() -> impl Strategy<Value = Options> {
    let name = prop_oneof![
        3 => Just(None),
        1 => pick(&["P1", "P2", "P3", "P4", "P9", "exp1", "exp3", "release", "step", "thesis", "e1", "e1", "nosuch", ""]).prop_map(Some),
    ];
    // Listed settings, and random text after a name (printable ASCII and
    // any character).
    let set = prop_oneof![
        4 => pick(SETS),
        1 => ("[a-z_]{1,8}", "[ -~]{0,16}").prop_map(|(n, v)| format!("{n}={v}")),
        1 => any::<String>(),
    ];
    (name.clone(), name, prop::collection::vec(set, 0..3)).prop_map(
        |(subject, experiment, sets)| Options {
            subject,
            experiment,
            // The command line parses each once (a bad one is its error,
            // not the compiler's); a panic in that parse fails the test too.
            sets: sets
                .iter()
                .filter_map(|s| msk::syntax::parse_assignment(s).ok())
                .collect(),
        },
    )
}

#[derive(Clone, Debug)]
enum Edit {
    /// Replace the byte at a position.
    Byte(prop::sample::Index, u8),
    /// Insert a token at a position.
    Insert(prop::sample::Index, String),
    /// Delete a range.
    Delete(prop::sample::Index, usize),
    /// Copy a range elsewhere.
    Duplicate(prop::sample::Index, usize, prop::sample::Index),
}

fn edit() -> impl Strategy<Value = Edit> {
    let idx = any::<prop::sample::Index>;
    prop_oneof![
        (idx(), any::<u8>()).prop_map(|(i, b)| Edit::Byte(i, b)),
        (idx(), token()).prop_map(|(i, t)| Edit::Insert(i, t)),
        (idx(), 1usize..40).prop_map(|(i, n)| Edit::Delete(i, n)),
        (idx(), 1usize..80, idx()).prop_map(|(i, n, j)| Edit::Duplicate(i, n, j)),
    ]
}

/// Applies byte-level edits; the result may not be UTF-8, in which case it
/// is read lossily (as `msk` reading a file would refuse it before parsing).
fn mutate_bytes(text: &str, edits: &[Edit]) -> String {
    let mut b: Vec<u8> = text.as_bytes().to_vec();
    for e in edits {
        let len = b.len().max(1);
        match e {
            Edit::Byte(i, v) => {
                if !b.is_empty() {
                    let k = i.index(len);
                    b[k] = *v;
                }
            }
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
                let piece: Vec<u8> = b[k..end].to_vec();
                let at = j.index(b.len() + 1);
                b.splice(at..at, piece);
            }
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

/// Token-level edits of a model: whitespace-separated words replaced,
/// inserted or removed, so that most of the file still parses and the
/// checker's later stages see odd values and names.
fn mutate_words(text: &str, edits: &[(prop::sample::Index, u8, String)]) -> String {
    let mut words: Vec<String> = text.split(' ').map(str::to_string).collect();
    for (i, kind, tok) in edits {
        let k = i
            .index(words.len().max(1))
            .min(words.len().saturating_sub(1));
        match kind % 4 {
            0 if !words.is_empty() => words[k] = tok.clone(),
            1 => words.insert(k, tok.clone()),
            3 if k + 1 < words.len() => words.swap(k, k + 1),
            _ if !words.is_empty() => {
                words.remove(k);
            }
            _ => words.push(tok.clone()),
        }
    }
    words.join(" ")
}

fn model_index() -> impl Strategy<Value = usize> {
    0..MODELS.len()
}

/// How far an input got.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Reached {
    /// Refused by the parser.
    Parse,
    /// Parsed, refused by the checker.
    Check,
    /// Compiled; the simulation refused to start or stopped with an error.
    Compiled,
    /// Compiled and simulated.
    Simulated,
}

/// Runs a property over `strategy` within the case count and the time
/// budget; returns how many cases reached each stage.
fn fuzz<S: Strategy>(what: &str, strategy: S, run: impl Fn(&S::Value) -> Reached) -> [usize; 4]
where
    S::Value: std::fmt::Debug,
{
    let budget = Budget::new();
    let tally = std::cell::RefCell::new([0usize; 4]);
    let slowest = std::cell::Cell::new(Duration::ZERO);
    let bound = case_bound();
    let mut runner = proptest::test_runner::TestRunner::new(config());
    let result = runner.run(&strategy, |v| {
        if !budget.spent() {
            let t0 = Instant::now();
            let r = run(&v);
            let took = t0.elapsed();
            slowest.set(slowest.get().max(took));
            // Every run ends within its bound: the integration budgets
            // stop a runaway model, never the wall clock.
            prop_assert!(took < bound, "one case took {:?}", took);
            tally.borrow_mut()[r as usize] += 1;
        }
        Ok(())
    });
    let tally = tally.into_inner();
    eprintln!(
        "{what}: {} cases in {:.1} s (slowest {:.3} s): {} refused by the parser, {} by the checker, {} compiled, {} simulated",
        tally.iter().sum::<usize>(),
        budget.start.elapsed().as_secs_f64(),
        slowest.get().as_secs_f64(),
        tally[0],
        tally[1],
        tally[2],
        tally[3]
    );
    if let Err(e) = result {
        panic!("{what}: {e}");
    }
    tally
}

#[test]
fn random_token_streams_never_panic() {
    let t = fuzz(
        "token streams",
        (token_stream(), options()),
        |(text, opts)| exercise("fuzz.msk", text, opts),
    );
    // The streams must get past the parser now and then, or they test
    // nothing beyond it.
    let n: usize = t.iter().sum();
    assert!(
        n < 50 || t[1] + t[2] + t[3] > 0,
        "no token stream got past the parser: {t:?}"
    );
}

#[test]
fn grammar_guided_models_never_panic() {
    let t = fuzz(
        "grammar-guided",
        (grammar_model(), options()),
        |(text, opts)| exercise("gen.msk", text, opts),
    );
    let n: usize = t.iter().sum();
    assert!(
        n < 50 || t[1] + t[2] + t[3] > n / 10,
        "the generator mostly fails to parse: {t:?}"
    );
}

#[test]
fn template_models_never_panic() {
    let t = fuzz(
        "templates",
        (template_model(), options()),
        |(text, opts)| exercise("tpl.msk", text, opts),
    );
    let n: usize = t.iter().sum();
    assert!(
        n < 50 || t[3] > 0,
        "no template model reached the simulator: {t:?}"
    );
}

#[test]
fn byte_mutations_of_models_never_panic() {
    let strategy = (
        model_index(),
        prop::collection::vec(edit(), 1..6),
        options(),
    );
    let t = fuzz("byte mutations", strategy, |(m, edits, opts)| {
        let (name, text) = MODELS[*m];
        exercise(name, &mutate_bytes(text, edits), opts)
    });
    let n: usize = t.iter().sum();
    assert!(
        n < 50 || t[3] > 0,
        "no mutated model reached the simulator: {t:?}"
    );
}

#[test]
fn word_mutations_of_models_never_panic() {
    let words = prop::collection::vec((any::<prop::sample::Index>(), any::<u8>(), token()), 1..5);
    let strategy = (model_index(), words, options());
    let t = fuzz("word mutations", strategy, |(m, edits, opts)| {
        let (name, text) = MODELS[*m];
        exercise(name, &mutate_words(text, edits), opts)
    });
    let n: usize = t.iter().sum();
    assert!(
        n < 50 || t[3] > 0,
        "no mutated model reached the simulator: {t:?}"
    );
}

/// Values out of any physical scale (and the plain extremes 0 and -1).
const EXTREMES: &[&str] = &[
    "0",
    "-0",
    "-1",
    "1e308",
    "-1e308",
    "1e-308",
    "5e-324",
    "1e30",
    "-1e30",
    "1e-30",
    "123456789012345678901234567890",
    "99999",
];

/// Byte ranges of the numeric literals of `text` (digits, a point, an
/// exponent), not parts of names such as `k_m1`.
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            && (i == 0
                || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_' || b[i - 1] == b'.'));
        if !starts {
            i += 1;
            continue;
        }
        let s = i;
        while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
            i += 1;
        }
        if i + 1 < b.len() && (b[i] == b'e' || b[i] == b'E') {
            let mut j = i + 1;
            if b[j] == b'-' || b[j] == b'+' {
                j += 1;
            }
            if j < b.len() && b[j].is_ascii_digit() {
                i = j;
                while i < b.len() && b[i].is_ascii_digit() {
                    i += 1;
                }
            }
        }
        out.push((s, i));
    }
    out
}

/// Replaces the picked numeric literals by extreme values.
fn perturb_numbers(text: &str, picks: &[(prop::sample::Index, usize)]) -> String {
    let spans = numbers(text);
    if spans.is_empty() {
        return text.to_string();
    }
    let mut chosen: Vec<(usize, usize, &str)> = picks
        .iter()
        .map(|(i, v)| {
            let (s, e) = spans[i.index(spans.len())];
            (s, e, EXTREMES[v % EXTREMES.len()])
        })
        .collect();
    chosen.sort_by_key(|c| std::cmp::Reverse(c.0));
    chosen.dedup_by_key(|c| c.0);
    let mut out = text.to_string();
    for (s, e, v) in chosen {
        out.replace_range(s..e, v);
    }
    out
}

#[test]
fn extreme_numbers_in_models_never_panic_or_run_away() {
    let picks = prop::collection::vec((any::<prop::sample::Index>(), any::<usize>()), 1..4);
    let strategy = (model_index(), picks, options());
    let t = fuzz("extreme numbers", strategy, |(m, picks, opts)| {
        let (name, text) = MODELS[*m];
        exercise(name, &perturb_numbers(text, picks), opts)
    });
    let n: usize = t.iter().sum();
    assert!(
        n < 50 || t[3] > 0,
        "no model with extreme numbers reached the simulator: {t:?}"
    );
}

/// Deeply nested or very long input: parentheses, operator chains, calls,
/// prefix minus, right-associative powers, chains of `let`s and of
/// parameters. These must be refused (or accepted) with a diagnostic, never
/// overflow the stack: a stack overflow aborts this whole test binary.
fn deep_input() -> impl Strategy<Value = String> {
    (0usize..8, 1usize..5000).prop_map(|(kind, n)| {
        let base = "model deep\ngravity 9.81 m/s^2 down\nsegment ground fixed\nsegment bar { mass 1 kg  com 0.1 m  inertia 0.01 kg m^2 about joint }\njoint pivot hinge ground -> bar { coordinate theta start 0.5 rad }\n";
        let value = match kind {
            0 => format!("{}1{}", "(".repeat(n), ")".repeat(n)),
            1 => vec!["1 m"; n].join(" + "),
            2 => format!("{}1", "-".repeat(n)),
            3 => vec!["1"; n].join(" ^ "),
            4 => format!("{}1{}", "abs(".repeat(n), ")".repeat(n)),
            5 => vec!["2"; n].join(" * "),
            _ => String::new(),
        };
        let mut text = base.to_string();
        match kind {
            6 => {
                text.push_str("let l0 = 1 m\n");
                for i in 0..n {
                    text.push_str(&format!("let l{} = l{i} * 1 + 1 m\n", i + 1));
                }
                text.push_str(&format!("param z = l{n}\n"));
            }
            7 => {
                for i in 0..n {
                    text.push_str(&format!("param p{i} = p{} + 1 m\n", i + 1));
                }
                text.push_str(&format!("param p{n} = 1 m\n"));
            }
            _ => text.push_str(&format!("param z = {value}\n")),
        }
        text
    })
}

#[test]
fn deeply_nested_input_never_overflows_the_stack() {
    let mut cfg = config();
    cfg.cases = cfg.cases.min(60);
    let budget = Budget::new();
    let mut runner = proptest::test_runner::TestRunner::new(cfg);
    let result = runner.run(&deep_input(), |text| {
        if !budget.spent() {
            exercise("deep.msk", &text, &Options::default());
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
}

/// The unmutated models must pass through `exercise` and compile, so the
/// mutation properties start from inputs that reach every stage.
#[test]
fn bundled_models_compile_and_simulate() {
    for (name, text) in MODELS {
        let c = compile(&Source::new(*name, *text), &Options::default());
        assert!(
            c.is_ok(),
            "{name}: {}",
            c.err().map(|e| e.render()).unwrap_or_default()
        );
        assert_eq!(
            exercise(name, text, &Options::default()),
            Reached::Simulated,
            "{name}"
        );
    }
}
