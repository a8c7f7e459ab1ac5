//! `msk ident`: structural identifiability. Verdicts of the
//! muscle models, the thesis's first-order example and the elbow protocol,
//! checked against independent derivations (tests/python/ident_sympy.py
//! derives each system from the element laws of docs/physics.md with sympy),
//! the exact linearisation against the numerical Jacobian, the transfer
//! function's rank against Markov parameters, and the command line.

mod common;

use msk::eval::jacobian::Jacobian;
use msk::eval::{FrictionMode, Modes};
use msk::ident::field::{Fp, Mat, Rng, ratfunc_mod};
use msk::ident::poly::{Names, RatFunc};
use msk::ident::verdict::Verdict;
use msk::ident::{self, Options, Report, analyse_path};
use msk::ir::expr::Node;
use msk::session::Session;
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

fn model(name: &str) -> PathBuf {
    common::model(name)
}

fn analyse(name: &str, experiments: &[&str], outputs: &[&str], estimate: &[&str]) -> Report {
    let opts = Options {
        experiments: experiments.iter().map(|s| s.to_string()).collect(),
        outputs: outputs.iter().map(|s| s.to_string()).collect(),
        estimate: estimate.iter().map(|s| s.to_string()).collect(),
        ..Options::default()
    };
    match analyse_path(&model(name), &opts) {
        Ok(r) => r,
        Err(e) => panic!("{}", e.render()),
    }
}

fn verdicts(r: &Report) -> Vec<(String, &'static str)> {
    verdicts_of(&r.verdicts)
}

fn python() -> PathBuf {
    match std::env::var_os("MSK_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => {
            let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
            assert!(
                venv.is_file(),
                "set MSK_PYTHON to a Python with sympy (tests/python/requirements.txt), or run `bash .ci/setup`"
            );
            venv
        }
    }
}

/// The sympy script's results, computed once per test binary.
fn sympy() -> &'static Value {
    static OUT: OnceLock<Value> = OnceLock::new();
    OUT.get_or_init(|| {
        let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/python/ident_sympy.py");
        let out = Command::new(python())
            .arg(&script)
            .arg("--time")
            .output()
            .expect("run the sympy script");
        assert!(
            out.status.success(),
            "ident_sympy.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("sympy script prints JSON")
    })
}

/// Our verdicts equal the sympy computation's, parameter by parameter.
fn assert_same_as_sympy(r: &Report, case: &str) {
    assert_analysis_as_sympy(&r.verdicts, case)
}

fn coefficient_strings(r: &Report) -> Vec<String> {
    let names = r.names();
    r.experiments[0].tfs[0]
        .named_coefficients()
        .iter()
        .map(|(n, _, c)| format!("{n} = {}", c.fmt(&Names(&names))))
        .collect()
}

#[test]
fn modified_hill_stiffness_and_damper_are_global() {
    let r = analyse("hill_modified.msk", &["step"], &[], &[]);
    assert_eq!(r.experiments[0].lin.output_names, vec!["x"]);
    assert_eq!(r.experiments[0].lin.input_names, vec!["u"]);
    // m = 2 kg: x/u = -(1/m) / (s^2 + b/m s + k_p/m), the thesis's Eqn 4.82
    // with the tension u pulling the mass up.
    assert_eq!(
        coefficient_strings(&r),
        vec!["beta_1 = -0.5", "alpha_1 = 0.5*b", "alpha_2 = 0.5*k_p"]
    );
    assert_eq!(r.verdict("k_p"), Some(Verdict::Global));
    assert_eq!(r.verdict("b"), Some(Verdict::Global));

    // With the mass unknown too, beta gives it (thesis: m = 1/beta).
    let r = analyse("hill_modified.msk", &["step"], &[], &["m"]);
    assert_eq!(
        coefficient_strings(&r),
        vec!["beta_1 = -1/m", "alpha_1 = b/m", "alpha_2 = k_p/m"]
    );
    assert!(
        r.verdicts
            .params
            .iter()
            .all(|p| p.verdict == Verdict::Global)
    );
}

#[test]
fn classical_hill_from_the_element_laws() {
    // Length and force: the state space comes from the compiled model (the
    // CE length is the third state), not from thesis Eqn 4.54.
    let r = analyse("hill_classical.msk", &["step"], &["x", "muscle.force"], &[]);
    let e = &r.experiments[0];
    assert_eq!(e.lin.state_names.len(), 3);
    assert_eq!(e.tfs.len(), 2);
    assert_eq!(
        coefficient_strings(&r),
        vec![
            "beta_1 = -0.5*k_s/b",
            "alpha_1 = k_s/b",
            "alpha_2 = 0.5*k_p + 0.5*k_s",
            "alpha_3 = 0.5*k_p*k_s/b"
        ]
    );
    // Every coefficient positive for positive parameters: stable, unlike
    // the printed Eqn 4.54 (docs/physics.md's correction).
    let nominal = r.syms.nominal_point();
    for (_, _, c) in e.tfs[0].named_coefficients().iter().skip(1) {
        assert!(c.eval_f64(&nominal) > 0.0);
    }
    assert!(
        r.verdicts
            .params
            .iter()
            .all(|p| p.verdict == Verdict::Global)
    );

    // Length alone.
    let r = analyse("hill_classical.msk", &["step"], &["x"], &["m"]);
    assert!(
        r.verdicts
            .params
            .iter()
            .all(|p| p.verdict == Verdict::Global)
    );
}

#[test]
fn classical_hill_force_alone_gives_ratios_to_the_mass() {
    let r = analyse("hill_classical.msk", &["step"], &["muscle.force"], &["m"]);
    assert!(
        r.verdicts
            .params
            .iter()
            .all(|p| p.verdict == Verdict::Unidentifiable)
    );
    // docs/physics.md section 5: only k_p/m, k_s/m and b/m.
    let mut combos: Vec<&str> = r
        .verdicts
        .combinations
        .iter()
        .map(|c| c.expr.as_str())
        .collect();
    combos.sort();
    assert_eq!(combos, vec!["b/m", "k_p/m", "k_s/m"]);
    assert!(
        r.verdicts
            .combinations
            .iter()
            .all(|c| c.kind == "monomial" && c.global == Some(true))
    );
    // Measuring the mass makes the rest global.
    assert!(
        r.verdicts
            .if_known
            .iter()
            .any(|k| k.parameters == ["m"] && k.then == Verdict::Global),
        "{:?}",
        r.verdicts.if_known
    );
}

/// The Hill-model verdicts above equal the sympy derivation's.
#[test]
#[ignore = "needs Python with sympy (MSK_PYTHON or .venv)"]
fn hill_verdicts_equal_the_sympy_derivation() {
    let cases: [(&str, &[&str], &[&str], &str); 6] = [
        ("hill_modified.msk", &[], &[], "hill_modified_x"),
        (
            "hill_modified.msk",
            &[],
            &["m"],
            "hill_modified_x_m_unknown",
        ),
        (
            "hill_classical.msk",
            &["x", "muscle.force"],
            &[],
            "hill_classical_x_F",
        ),
        ("hill_classical.msk", &["x"], &[], "hill_classical_x"),
        (
            "hill_classical.msk",
            &["x"],
            &["m"],
            "hill_classical_x_m_unknown",
        ),
        (
            "hill_classical.msk",
            &["muscle.force"],
            &["m"],
            "hill_classical_F_m_unknown",
        ),
    ];
    for (file, outputs, estimate, case) in cases {
        assert_same_as_sympy(&analyse(file, &["step"], outputs, estimate), case);
    }
}

/// The weight of `b` relative to `a` in a linear combination.
fn weight(r: &Report, a: &str, b: &str) -> f64 {
    let c = r
        .verdicts
        .combinations
        .iter()
        .find(|c| c.parameters.iter().any(|p| p == a) && c.parameters.iter().any(|p| p == b))
        .unwrap_or_else(|| {
            panic!(
                "no combination of {a} and {b}: {:?}",
                r.verdicts.combinations
            )
        });
    let w = |n: &str| c.weights[c.parameters.iter().position(|p| p == n).unwrap()];
    w(b) / w(a)
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

#[test]
#[ignore = "needs Python with sympy (MSK_PYTHON or .venv)"]
fn elbow_one_posture_identifies_only_sums() {
    let r = analyse("elbow.msk", &["exp3"], &[], &[]);
    let e = &r.experiments[0];
    let py = &sympy()["elbow_exp3"];
    // The same rest angle (nominal equilibrium, read to 0.01 deg).
    let rest = e.op.states_f64[0].to_degrees();
    assert!(
        (rest - py["exp3"]["rest_deg"].as_f64().unwrap()).abs() < 0.006,
        "rest {rest} vs {}",
        py["exp3"]["rest_deg"]
    );
    // Both muscles taut there, no limit.
    let on: Vec<&str> =
        e.op.switches
            .iter()
            .filter(|s| s.on)
            .map(|s| s.name.as_str())
            .collect();
    assert_eq!(on, vec!["biceps.taut", "triceps.taut"]);
    assert_same_as_sympy(&r, "elbow_exp3");
    // The stiffnesses only as their moment-arm weighted sum, the dampers
    // likewise, with the weights of the independent derivation.
    let k = &py["exp3"]["K"];
    let b = &py["exp3"]["B"];
    let f = |v: &Value, n: &str| v[n].as_f64().unwrap();
    assert!(close(
        weight(&r, "k_m1", "k_m2"),
        f(k, "k_m2") / f(k, "k_m1"),
        1e-5
    ));
    assert!(close(
        weight(&r, "b_arm", "b_m1"),
        f(b, "b_m1") / f(b, "b_arm"),
        1e-5
    ));
    assert!(close(
        weight(&r, "b_arm", "b_m2"),
        f(b, "b_m2") / f(b, "b_arm"),
        1e-5
    ));
    // The triceps moment arm is d21 = 50 mm: b_m2 weighs d21^2.
    assert!(close(weight(&r, "b_arm", "b_m2"), 0.0025, 1e-9));
    for p in ["k_lim", "b_lim"] {
        assert!(r.verdicts.params.iter().any(|x| x.name == p && x.absent));
    }
    // The static balance at an observed rest angle separates the stiffnesses.
    let s = r.with_static.as_ref().expect("static balance");
    let v = |n: &str| s.params.iter().find(|p| p.name == n).unwrap().verdict;
    assert_eq!(v("k_m1"), Verdict::Global);
    assert_eq!(v("k_m2"), Verdict::Global);
    assert_eq!(v("b_m1"), Verdict::Unidentifiable);
}

#[test]
#[ignore = "needs Python with sympy (MSK_PYTHON or .venv)"]
fn elbow_two_postures_as_the_independent_derivation_says() {
    let r = analyse("elbow.msk", &["exp2", "exp3"], &[], &[]);
    assert_eq!(r.experiments.len(), 2);
    let py = &sympy()["elbow_exp2_exp3"];
    for (e, name) in r.experiments.iter().zip(["exp2", "exp3"]) {
        let rest = e.op.states_f64[0].to_degrees();
        assert!(
            (rest - py[name]["rest_deg"].as_f64().unwrap()).abs() < 0.006,
            "{name}: {rest}"
        );
    }
    assert_same_as_sympy(&r, "elbow_exp2_exp3");
    // Whatever the combination is, it is the one sympy's weights give.
    let w = weight(&r, "b_arm", "b_m2");
    let want =
        py["exp3"]["B"]["b_m2"].as_f64().unwrap() / py["exp3"]["B"]["b_arm"].as_f64().unwrap();
    assert!(close(w, want, 1e-5), "{w} vs {want}");
    // Each alone is less than both together.
    assert_eq!(r.per_experiment.len(), 2);
    for (_, a) in &r.per_experiment {
        assert!(a.rank < r.verdicts.rank);
    }
}

#[test]
fn pole_zero_cancellation_reports_the_hidden_mass_unidentifiable() {
    // Two masses each hanging from its own muscle; only the first is driven
    // and measured. The second's poles cancel from x_a / u.
    let text = r#"
model two "two independent hanging masses"
param g = 9.81 m/s^2
gravity g down
param m_a = 1 kg
param m_b = 3 kg
estimate k_a : N/m = 100 N/m in [1, 1000] guess 50
estimate b_a : N s/m = 5 N s/m in [0.1, 100] guess 1
estimate k_b : N/m = 200 N/m in [1, 1000] guess 50
estimate b_b : N s/m = 7 N s/m in [0.1, 100] guess 1
param x0 = 0.3 m
segment ceiling fixed
segment a { mass m_a  com 0 m }
segment b { mass m_b  com 0 m }
joint ja slider ceiling -> a {
  coordinate xa start x0 + m_a * g / k_a
  range 0.05 m .. 1 m
}
joint jb slider ceiling -> b {
  coordinate xb start x0 + m_b * g / k_b
  range 0.05 m .. 1 m
}
muscle ma modified_hill {
  path ceiling at 0 m -> a at 0 m
  rest x0
  spring k_a
  damper b_a
  contractile input u
}
muscle mb modified_hill {
  path ceiling at 0 m -> b at 0 m
  rest x0
  spring k_b
  damper b_b
  contractile input v
}
output xa, xb
experiment drive { u = 5 N * step(t - 0.1 s)  duration 2 s }
experiment both { u = 5 N * step(t - 0.1 s)  v = 3 N * step(t - 0.2 s)  duration 2 s }
"#;
    let src = Session::from_text("two.msk", text).unwrap();
    let opts = Options {
        outputs: vec!["xa".into()],
        experiments: vec!["drive".into()],
        ..Options::default()
    };
    let r = match ident::analyse(&src, &opts) {
        Ok(r) => r,
        Err(e) => panic!("{}", e.render()),
    };
    let t = &r.experiments[0].tfs[0];
    assert_eq!(t.full_order, 4);
    assert_eq!(t.order(), 2);
    let cancelled = t.cancelled.as_ref().expect("a cancellation");
    let shown = r.fmt(&RatFunc::from_poly(cancelled.clone()));
    assert!(shown.contains("k_b") && shown.contains("s^2"), "{shown}");
    assert_eq!(
        verdicts(&r),
        vec![
            ("k_a".to_string(), "global"),
            ("b_a".to_string(), "global"),
            ("k_b".to_string(), "unidentifiable"),
            ("b_b".to_string(), "unidentifiable"),
        ]
    );
    assert!(r.text().contains("pole-zero cancellation"));
    // Measuring the second mass is not enough while nothing drives it
    // (v = 0, at rest): still unidentifiable.
    let opts = Options {
        outputs: vec!["xa".into(), "xb".into()],
        experiments: vec!["drive".into()],
        ..Options::default()
    };
    let r = ident::analyse(&src, &opts).expect("analysis");
    assert_eq!(r.verdict("k_b"), Some(Verdict::Unidentifiable));
    // Measured and driven, it is identified.
    let opts = Options {
        outputs: vec!["xa".into(), "xb".into()],
        experiments: vec!["both".into()],
        ..Options::default()
    };
    let r = ident::analyse(&src, &opts).expect("analysis");
    assert_eq!(r.verdict("k_b"), Some(Verdict::Global));
    assert_eq!(r.verdict("b_b"), Some(Verdict::Global));
}

#[test]
fn a_switch_on_its_surface_takes_the_branch_the_experiment_enters() {
    // Without gravity the hanging muscle rests exactly at its rest length,
    // on the slack/taut surface; the contractile step makes it taut, so the
    // linearisation is the taut one (k_p and b global), and the report says
    // that the verdicts are one-sided.
    let opts = Options {
        sets: vec![msk::syntax::parse_assignment("g=0m/s^2").unwrap()],
        ..Options::default()
    };
    let r = match analyse_path(&model("hill_modified.msk"), &opts) {
        Ok(r) => r,
        Err(e) => panic!("{}", e.render()),
    };
    let sw = &r.experiments[0].op.switches;
    let taut = sw
        .iter()
        .find(|w| w.name == "muscle.taut")
        .expect("the taut switch");
    assert!(taut.boundary && taut.on, "{taut:?}");
    assert_eq!(r.verdict("k_p"), Some(Verdict::Global));
    assert_eq!(r.verdict("b"), Some(Verdict::Global));
    let j = r.json();
    let notes = j["notes"].as_array().expect("notes");
    assert!(
        notes
            .iter()
            .any(|n| n.as_str().unwrap().contains("muscle.taut")),
        "{notes:?}"
    );
    // With gravity it hangs taut, off the surface: no such note.
    let r = analyse("hill_modified.msk", &[], &[], &[]);
    assert!(r.experiments[0].op.switches.iter().all(|w| !w.boundary));
    assert!(r.notes.is_empty(), "{:?}", r.notes);
}

#[test]
fn exact_linearisation_matches_the_numerical_jacobian() {
    // The exact A and C at the nominal values against eval::jacobian's
    // f64 Jacobian at the same point and modes.
    for (file, exp) in [
        ("elbow.msk", "exp3"),
        ("hill_classical.msk", "step"),
        ("elbow.msk", "exp1"),
    ] {
        let r = analyse(file, &[exp], &[], &[]);
        // exp1 rests inside the extension limit, where its "when entering"
        // damping switches with the velocity's sign: one side each, and the
        // side the simulator's modes at the point pick must match.
        let sides = if exp == "exp1" { 2 } else { 1 };
        assert_eq!(r.experiments.len(), sides, "{file} {exp}");
        let e0 = &r.experiments[0];
        let c = common::load(file, None, Some(exp), &[]);
        let m = &c.model;
        let ns = m.states.len();
        let knowns: Vec<Node> = (0..ns).map(|i| Node::State(i as u32)).collect();
        let jac = Jacobian::new(m, &knowns, &[]);
        let mut ws = jac.workspace(&m.param_values());
        let x = &e0.op.states_f64;
        let modes = Modes {
            switches: {
                let ev = msk::eval::Evaluator::new(m.clone());
                common::modes_at(&ev, x, &vec![0.0; m.inputs.len()]).switches
            },
            friction: vec![FrictionMode::Positive; 0],
        };
        let num = jac
            .eval(&mut ws, 0.0, x, &vec![0.0; m.inputs.len()], &modes)
            .expect("regular");
        let nominal = r.syms.nominal_point();
        // The linear model is E dx' = A dx: A against E times the Jacobian.
        let mismatch = |e: &ident::Experiment| -> Option<String> {
            let e_at = |i: usize, k: usize| -> f64 {
                match &e.lin.e {
                    Some(m) => m[i][k].eval_f64(&nominal),
                    None => f64::from(u8::from(i == k)),
                }
            };
            for i in 0..ns {
                for j in 0..ns {
                    let exact = e.lin.a[i][j].eval_f64(&nominal);
                    let f: f64 = (0..ns).map(|k| e_at(i, k) * num.dx[(k, j)]).sum();
                    if (exact - f).abs() > 1e-9 * (1.0 + f.abs()) {
                        return Some(format!("A[{i},{j}] exact {exact} numerical {f}"));
                    }
                }
            }
            None
        };
        let misses: Vec<String> = r.experiments.iter().filter_map(mismatch).collect();
        assert_eq!(misses.len(), sides - 1, "{file} {exp}: {misses:?}");
    }
}

#[test]
fn transfer_function_rank_equals_the_markov_parameter_rank() {
    // The rank of d(coefficients)/dp (after cancellation) equals the rank
    // of d(C A^k B, k < 2n)/dp computed from the linear model directly:
    // no GCD, no normalisation.
    for (file, exps, outputs) in [
        (
            "hill_classical.msk",
            vec!["step"],
            vec!["x", "muscle.force"],
        ),
        ("elbow.msk", vec!["exp2", "exp3"], vec![]),
    ] {
        let r = analyse(file, &exps, &outputs, &[]);
        let np = r.syms.len();
        let mut rows: Vec<RatFunc> = Vec::new();
        for e in &r.experiments {
            let l = &e.lin;
            let n = l.a.len();
            let mut vs: Vec<Vec<RatFunc>> = (0..l.input_names.len())
                .map(|j| l.b.iter().map(|row| row[j].clone()).collect())
                .collect();
            if let Some(x0) = &l.x0 {
                vs.push(x0.clone());
            }
            for mut v in vs {
                for _k in 0..2 * n {
                    for crow in &l.c {
                        let mut acc = RatFunc::zero(r.syms.nv());
                        for (c, x) in crow.iter().zip(&v) {
                            acc = acc.add(&c.mul(x));
                        }
                        rows.push(acc);
                    }
                    v = (0..n)
                        .map(|i| {
                            let mut acc = RatFunc::zero(r.syms.nv());
                            for (a, x) in l.a[i].iter().zip(&v) {
                                acc = acc.add(&a.mul(x));
                            }
                            acc
                        })
                        .collect();
                }
            }
            for (o, crow) in l.d.iter().enumerate() {
                let _ = o;
                rows.extend(crow.iter().cloned());
            }
        }
        let mut rng = Rng::new(99);
        let x: Vec<Fp> = (0..=np).map(|_| rng.fp()).collect();
        let jrows: Vec<Vec<Fp>> = rows
            .iter()
            .map(|f| {
                (0..np)
                    .map(|i| ratfunc_mod(&f.deriv(i), &x).expect("regular point"))
                    .collect()
            })
            .collect();
        let rank = Mat::from_rows(&jrows, np).rank();
        assert_eq!(rank, r.verdicts.rank, "{file}");
    }
}

#[test]
fn verdicts_are_deterministic_and_seed_independent() {
    let opts = |seed| Options {
        experiments: vec!["exp2".into(), "exp3".into()],
        seed,
        ..Options::default()
    };
    let a = analyse_path(&model("elbow.msk"), &opts(1)).unwrap();
    let b = analyse_path(&model("elbow.msk"), &opts(1)).unwrap();
    let c = analyse_path(&model("elbow.msk"), &opts(123_456_789)).unwrap();
    assert_eq!(a.json(), b.json());
    assert_eq!(verdicts(&a), verdicts(&c));
    assert!(a.verdicts.failure_probability < 1e-15);
}

fn msk(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(args)
        .output()
        .expect("run msk")
}

#[test]
fn command_line_json_text_and_markdown() {
    let file = model("elbow.msk");
    let file = file.to_str().unwrap();
    let out = msk(&["ident", file, "--experiment", "exp3", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["parameters"]["k_m1"]["verdict"], "unidentifiable");
    assert_eq!(v["parameters"]["k_lim"]["enters"], false);
    assert!(v["combinations"].as_array().unwrap().len() == 2);
    assert_eq!(v["experiments"][0]["operating_point"]["kind"], "rest");
    let tf = &v["experiments"][0]["transfer_functions"][0];
    assert_eq!(tf["kind"], "initial_condition");
    assert_eq!(tf["order"], 2);

    let out = msk(&[
        "ident",
        file,
        "--experiment",
        "exp2",
        "--experiment",
        "exp3",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    assert!(text.contains("exp2 + exp3 together"), "{text}");
    assert!(text.contains("b_arm + 0.0025*b_m2 (global)"), "{text}");
    let out = msk(&["ident", file, "--experiment", "exp3", "--markdown"]);
    let md = String::from_utf8_lossy(&out.stdout);
    assert!(md.starts_with("# Structural identifiability"), "{md}");
    assert!(md.contains("| `k_m1` | unidentifiable |"), "{md}");

    // A given rest angle replaces the computed one.
    let out = msk(&[
        "ident",
        file,
        "--experiment",
        "exp3",
        "--rest",
        "theta=126deg",
        "--json",
    ]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let th = v["experiments"][0]["operating_point"]["states"]["theta"]
        .as_f64()
        .unwrap();
    assert!((th.to_degrees() - 126.0).abs() < 1e-9);
    assert_eq!(v["experiments"][0]["operating_point"]["rest_given"], true);

    // Errors: exit 1 with a message.
    let out = msk(&["ident", file, "--experiment", "nope"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no experiment `nope`"));
    let out = msk(&["ident", file, "--estimate", "nope"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--estimate nope") && err.contains("known parameters:"),
        "{err}"
    );
    let out = msk(&["ident", file, "--outputs", "nope"]);
    assert_eq!(out.status.code(), Some(1));
    let out = msk(&["ident", file, "--rest", "theta=1kg"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not a unit of `theta`"));
}

fn case(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/ident")
        .join(name)
}

fn analyse_case(name: &str, opts: &Options) -> Report {
    match analyse_path(&case(name), opts) {
        Ok(r) => r,
        Err(e) => panic!("{}", e.render()),
    }
}

fn verdicts_of(a: &msk::ident::verdict::Analysis) -> Vec<(String, &'static str)> {
    a.params
        .iter()
        .map(|p| (p.name.clone(), p.verdict.as_str()))
        .collect()
}

/// Verdicts of an analysis against a sympy case, parameter by parameter.
fn assert_analysis_as_sympy(a: &msk::ident::verdict::Analysis, case: &str) {
    let want = &sympy()[case];
    let want = want.get("verdicts").unwrap_or(want);
    let got = verdicts_of(a);
    assert_eq!(
        got.len(),
        want.as_object().map(|o| o.len()).unwrap_or(0),
        "{case}: {got:?} vs {want}"
    );
    for (name, v) in &got {
        assert_eq!(
            want[name.as_str()].as_str(),
            Some(*v),
            "{case}: `{name}` is {v} here, {} in sympy",
            want[name.as_str()]
        );
    }
}

#[test]
fn every_set_to_measure_is_checked_not_guessed() {
    // Six parallel extensors: the swing shows sum k and sum b; any ten
    // measured leaving one k and one b makes those two global, for all 36
    // sets (sympy solves each).
    let r = analyse_case("six_extensors.msk", &Options::default());
    assert_same_as_sympy(&r, "six_extensors");
    let py = sympy()["six_extensors"]["if_known"].as_object().unwrap();
    assert_eq!(r.verdicts.if_known.len(), 36);
    for k in &r.verdicts.if_known {
        let mut names = k.parameters.clone();
        names.sort();
        let key = names.join(",");
        assert!(k.checked, "{key} not checked");
        assert_eq!(k.then, Verdict::Global, "{key}");
        assert_eq!(py[&key], serde_json::json!(["global"]), "{key}");
    }
    let j = r.json();
    assert!(
        j["if_known"]
            .as_array()
            .unwrap()
            .iter()
            .all(|k| k["checked"] == true && k["then"] == "global")
    );
}

#[test]
fn a_release_across_a_kink_at_rest_is_analysed_on_both_sides() {
    // The rest hangs exactly on the limit's surface and the release swings
    // across it: both one-sided linearisations, their union the verdict.
    let r = analyse_case("kink.msk", &Options::default());
    assert_eq!(r.experiments.len(), 2, "one linearisation per side");
    assert!(
        r.experiments[0].name.contains("on"),
        "{}",
        r.experiments[0].name
    );
    assert!(
        r.experiments[1].name.contains("off"),
        "{}",
        r.experiments[1].name
    );
    assert_same_as_sympy(&r, "kink_both_sides");
    assert_eq!(r.verdict("k"), Some(Verdict::Global));
    // The slack side alone would miss k: shown as that side's, not the
    // experiment's.
    let (name, alone) = &r.per_experiment[1];
    assert!(name.contains("off"));
    assert_analysis_as_sympy(alone, "kink_slack_side_alone");
    let text = r.text();
    assert!(text.contains("the release crosses it"), "{text}");
}

#[test]
fn a_sensor_delay_is_identifiable_and_its_offset_shows_at_rest() {
    let r = analyse_case("sensor.msk", &Options::default());
    assert_same_as_sympy(&r, "sensor");
    assert_eq!(r.verdict("T"), Some(Verdict::Global));
    let s = r.with_static.as_ref().expect("the rest reading is used");
    assert_analysis_as_sympy(s, "sensor_with_static");
    let off = s.params.iter().find(|p| p.name == "off").unwrap();
    assert_eq!(off.verdict, Verdict::Global);
    let j = r.json();
    assert_eq!(
        j["with_static_balance"]["parameters"]["off"]["verdict"],
        "global"
    );
    assert_eq!(j["parameters"]["T"]["verdict"], "global");
}

#[test]
fn an_equilibrium_start_as_a_formula_or_a_number_gives_the_same_verdicts() {
    for exp in ["formula", "number"] {
        let opts = Options {
            experiments: vec![exp.into()],
            rest: vec![msk::syntax::parse_assignment("x=0.3981m").unwrap()],
            ..Options::default()
        };
        let r = analyse_case("rest_formula.msk", &opts);
        assert_same_as_sympy(&r, "rest_formula");
        let s = r.with_static.as_ref().expect("static balance");
        assert_analysis_as_sympy(s, "rest_formula_with_static");
        assert!(r.experiments[0].lin.x0.is_none(), "{exp}: no release");
    }
}

const TORQUED: &str = r#"
model torqued "A pendulum under a constant torque"
gravity 9.81 m/s^2 down
param m = 0.5 kg
param l = 0.3 m
estimate I : kg m^2 = 0.05 kg m^2 in [0.001 kg m^2, 1 kg m^2] guess 0.04 kg m^2
estimate c : N m s/rad = 0.02 N m s/rad in [0 N m s/rad, 1 N m s/rad] guess 0.01 N m s/rad
segment ground fixed
segment bar { mass m  com l  inertia I about joint }
joint pivot hinge ground -> bar { coordinate theta start 0.3 rad  damping c }
input tau : N m torque on pivot
output theta
experiment push { tau = 5 N m  duration 2 s }
"#;

#[test]
fn a_given_rest_that_is_no_equilibrium_is_refused() {
    // 5 N m exceeds m g l = 1.47 N m: no angle balances it, whatever I and c.
    let opts = Options {
        rest: vec![msk::syntax::parse_assignment("theta=1rad").unwrap()],
        ..Options::default()
    };
    let session = Session::from_text("torqued.msk", TORQUED.to_string()).expect("parses");
    let e = ident::analyse(&session, &opts).expect_err("refused");
    let msg = e.render();
    assert!(msg.contains("not an equilibrium"), "{msg}");
    assert!(msg.contains("theta"), "{msg}");
}

#[test]
fn an_estimated_wrap_radius_is_analysed() {
    let r = analyse_case("wrap.msk", &Options::default());
    assert_same_as_sympy(&r, "wrap");
    let notes = r.experiments[0].op.notes.join("\n");
    assert!(
        notes.contains("static balance of `theta` is not used"),
        "{notes}"
    );
    // k and r enter only as k r^2: the combination is reported.
    assert!(
        r.verdicts
            .combinations
            .iter()
            .any(|c| c.expr == "k*r^2" || c.expr == "r^2*k"),
        "{:?}",
        r.verdicts.combinations
    );
}

#[test]
fn a_start_inside_a_soft_limit_is_repeated_in_the_report() {
    // Elbow exp3 starts at 45 deg, inside the 50 deg flexion limit.
    let r = analyse("elbow.msk", &["exp3"], &[], &[]);
    let notes = r.experiments[0].op.notes.join("\n");
    assert!(notes.contains("inside a soft joint limit"), "{notes}");
    assert!(notes.contains("k_lim"), "{notes}");
    assert!(r.text().contains("inside a soft joint limit"));
}

#[test]
fn a_three_link_chain_in_descriptor_form() {
    let r = analyse_case("chain3.msk", &Options::default());
    assert_same_as_sympy(&r, "chain3_6");
    assert!(
        r.experiments[0].lin.e.is_some(),
        "M kept in E, not inverted"
    );
    // Twelve unknowns finish too (timed in benches/ident.rs, not here).
    let opts = Options {
        estimate: ["m1", "m2", "m3", "a1", "a2", "a3"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        ..Options::default()
    };
    let r12 = analyse_case("chain3.msk", &opts);
    assert_eq!(r12.verdicts.params.len(), 12);
}

#[test]
fn practical_intervals_on_data_beside_the_structural_verdicts() {
    // Thesis elbow, P2, six bundled trials: b_arm and b_m2 structurally
    // tied (they enter every linearisation as b_arm + b_m2 d21^2), yet the
    // data separate them; the structural verdicts are unchanged by --data.
    let root = env!("CARGO_MANIFEST_DIR");
    let mut args: Vec<String> = [
        "ident",
        "models/elbow.msk",
        "--subject",
        "P2",
        "--experiment",
        "exp2",
        "--experiment",
        "exp3",
        "--json",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args[1] = format!("{root}/models/elbow.msk");
    for e in [
        "exp2", "exp2_1kg", "exp2_2kg", "exp3", "exp3_1kg", "exp3_2kg",
    ] {
        args.push("--data".into());
        args.push(format!("{root}/models/data/elbow_P2_{e}.csv@{e}"));
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = msk(&refs);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let p = &j["parameters"];
    assert_eq!(p["b_arm"]["verdict"], "unidentifiable");
    assert_eq!(p["b_m2"]["verdict"], "unidentifiable");
    assert_eq!(p["b_arm"]["practical"]["identifiable"], true, "{p}");
    // b_m1: structurally global, yet these swings leave it loose (its
    // interval is wider than its value and reaches zero).
    assert_eq!(p["b_m1"]["verdict"], "global");
    assert_eq!(p["b_m1"]["practical"]["identifiable"], false, "{p}");
    // The values the example data were simulated with (thesis Table 5.3)
    // lie in every interval that claims to pin its parameter down.
    let truth = [
        ("b_arm", 0.285),
        ("k_m1", 218.0),
        ("b_m1", 0.188),
        ("k_m2", 148.0),
        ("b_m2", 0.192),
        ("k_lim", 0.0436),
        ("b_lim", 0.306),
    ];
    for (name, t) in truth {
        let q = &p[name]["practical"];
        if q["identifiable"] == true {
            let lo = q["ci95"][0].as_f64().unwrap();
            let hi = q["ci95"][1].as_f64().unwrap();
            assert!(lo <= t && t <= hi, "{name}: {t} outside [{lo}, {hi}]");
        }
    }
    assert_eq!(j["practical"]["trials"].as_array().unwrap().len(), 6);
}
