//! The command line's contracts (docs/design.md, "Fixed contracts"): exit
//! status, diagnostics naming file:line:column on stderr, `--json` printing
//! one JSON object and nothing else, the CSV of `simulate`, and errors that
//! name the argument at fault.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(name)
}

fn msk(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(args)
        .output()
        .expect("run msk")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Runs msk, expecting exit status 1; returns stderr.
#[track_caller]
fn fails(args: &[&str]) -> String {
    let out = msk(args);
    let err = text(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "msk {args:?} should fail with status 1\nstdout:\n{}\nstderr:\n{err}",
        text(&out.stdout)
    );
    assert!(
        out.stdout.is_empty(),
        "a failing msk {args:?} printed to stdout:\n{}",
        text(&out.stdout)
    );
    assert!(!err.contains("panicked"), "msk {args:?} panicked:\n{err}");
    err
}

/// Runs msk, expecting success; returns stdout.
#[track_caller]
fn succeeds(args: &[&str]) -> String {
    let out = msk(args);
    assert!(
        out.status.success(),
        "msk {args:?} failed ({:?}):\n{}",
        out.status,
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// Parses `simulate`'s CSV: header and rows of numbers.
fn csv(s: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut lines = s.lines();
    let header = lines
        .next()
        .expect("a header")
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| {
                    v.parse::<f64>()
                        .unwrap_or_else(|_| panic!("`{v}` in `{l}` is not a number"))
                })
                .collect()
        })
        .collect();
    (header, rows)
}

#[test]
fn check_of_a_bundled_model_succeeds() {
    let out = succeeds(&["check", model("elbow.msk").to_str().unwrap()]);
    assert!(out.starts_with("ok: model `elbow`"), "{out}");
    // P1-P4 (thesis chapter 5) and the MVC subjects P6, P7 (chapter 6).
    assert!(out.contains("6 subject(s)"), "{out}");
}

#[test]
fn check_of_a_bad_file_names_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.msk");
    let good = std::fs::read_to_string(model("pendulum.msk")).unwrap();
    // Line 15 of the pendulum: `  com l_com`.
    assert_eq!(good.lines().nth(14), Some("  com l_com"));
    std::fs::write(&path, good.replacen("  com l_com", "  com l_cmo", 1)).unwrap();
    let p = path.to_str().unwrap();
    let err = fails(&["check", p]);
    assert!(
        err.contains(&format!("error: {p}:15:7: unknown name `l_cmo`")),
        "{err}"
    );
    assert!(err.contains("did you mean `l_com`?"), "{err}");
    // The same for the other commands that read a model.
    for cmd in ["ode", "simulate"] {
        let err = fails(&[cmd, p]);
        assert!(err.contains(&format!("{p}:15:7")), "{cmd}: {err}");
    }
}

#[test]
fn syntax_error_exits_1_with_the_location() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("syntax.msk");
    std::fs::write(&path, "model s\ngravity 9.81 m/s^2 down\nparam k = = 3\n").unwrap();
    let p = path.to_str().unwrap();
    let err = fails(&["check", p]);
    assert!(err.contains(&format!("{p}:3:11: syntax error")), "{err}");
}

#[test]
fn missing_file_exits_1() {
    let err = fails(&["check", "/nonexistent/model.msk"]);
    assert!(err.contains("/nonexistent/model.msk: cannot read"), "{err}");
}

#[test]
fn ode_json_prints_exactly_one_json_object() {
    // Subject P1's tabulated inertia disagrees with its cylinder: a warning.
    let out = msk(&[
        "ode",
        model("elbow.msk").to_str().unwrap(),
        "--json",
        "--subject",
        "P1",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    // One value, an object, and nothing after it but the newline.
    let mut values = serde_json::Deserializer::from_str(&stdout).into_iter::<serde_json::Value>();
    let first = values.next().expect("a JSON value").expect("valid JSON");
    assert!(
        values.next().is_none(),
        "more than one JSON value on stdout"
    );
    let obj = first.as_object().expect("a JSON object");
    assert_eq!(obj.get("name").and_then(|n| n.as_str()), Some("elbow"));
    assert_eq!(obj.get("subject").and_then(|n| n.as_str()), Some("P1"));
    assert_eq!(stdout.trim_end(), stdout.trim(), "text around the object");
    assert!(stdout.trim_start().starts_with('{') && stdout.trim_end().ends_with('}'));
    // Warnings went to stderr, not into the JSON.
    assert!(
        text(&out.stderr).contains("warning: "),
        "the checker's warning should be on stderr"
    );
}

#[test]
fn ode_json_with_experiment() {
    let out = succeeds(&[
        "ode",
        model("elbow.msk").to_str().unwrap(),
        "--json",
        "--experiment",
        "exp3",
        "--subject",
        "P1",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).expect("one JSON object");
    assert_eq!(v["experiment"].as_str(), Some("exp3"));
    assert_eq!(v["subject"].as_str(), Some("P1"));
}

#[test]
fn simulate_writes_the_csv() {
    let out = succeeds(&[
        "simulate",
        model("pendulum.msk").to_str().unwrap(),
        "--t-end",
        "1",
        "--dt",
        "0.1",
    ]);
    let (header, rows) = csv(&out);
    assert_eq!(header[0], "time");
    assert_eq!(header[1], "theta");
    assert_eq!(rows.len(), 11, "{out}");
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len());
        assert!((r[0] - 0.1 * k as f64).abs() < 1e-9, "time column: {r:?}");
    }
    // The model's start: 0.75 rad at rest; then it swings.
    assert!((rows[0][1] - 0.75).abs() < 1e-12, "{:?}", rows[0]);
    assert!(
        rows[2][1] < rows[0][1],
        "theta should fall after release: {rows:?}"
    );
}

#[test]
fn set_changes_the_start() {
    let p = model("pendulum.msk");
    let p = p.to_str().unwrap();
    let (_, base) = csv(&succeeds(&["simulate", p, "--t-end", "1", "--dt", "0.1"]));
    let (_, set) = csv(&succeeds(&[
        "simulate",
        p,
        "--t-end",
        "1",
        "--dt",
        "0.1",
        "--set",
        "theta=45deg",
    ]));
    assert_eq!(set.len(), 11);
    assert!(
        (set[0][1] - std::f64::consts::FRAC_PI_4).abs() < 1e-12,
        "{:?}",
        set[0]
    );
    assert!((base[0][1] - 0.75).abs() < 1e-12, "{:?}", base[0]);
    // A higher release: more energy, in every row.
    let (header, _) = csv(&succeeds(&["simulate", p, "--t-end", "0.1", "--dt", "0.1"]));
    let e = header
        .iter()
        .position(|h| h == "energy.total")
        .expect("an energy column");
    assert!(
        base.iter().zip(&set).all(|(a, b)| b[e] > a[e] + 1e-3),
        "{base:?}\n{set:?}"
    );
    // A parameter too: more damping, a smaller swing after a second.
    let (_, damped) = csv(&succeeds(&[
        "simulate",
        p,
        "--t-end",
        "1",
        "--dt",
        "0.1",
        "--set",
        "c=0.01 N m s/rad",
    ]));
    assert_eq!(damped[0][1], base[0][1]);
    assert!(
        damped[10][1].abs() < base[10][1].abs(),
        "{:?} vs {:?}",
        damped[10],
        base[10]
    );
}

#[test]
fn bad_set_names_the_argument() {
    let p = model("pendulum.msk");
    let p = p.to_str().unwrap();
    for (set, message) in [
        ("theta=abc", "--set theta=abc: `abc` is not a number"),
        ("theta=3kg", "--set theta=3kg: unit mismatch"),
        (
            "nosuch=1",
            "--set nosuch=1: `nosuch` is not a parameter, start state or input",
        ),
        ("theta", "--set theta: expected NAME=VALUE"),
        ("theta=120deg", "--set theta=120deg: the start of `theta`"),
    ] {
        let p_range;
        let file = if set == "theta=120deg" {
            // The pendulum has no range; give it one in a copy.
            let dir = tempfile::tempdir().unwrap();
            let text = std::fs::read_to_string(p).unwrap().replacen(
                "  damping c\n",
                "  damping c\n  range -90 deg .. 90 deg\n",
                1,
            );
            let f = dir.path().join("ranged.msk");
            std::fs::write(&f, text).unwrap();
            p_range = (dir, f);
            p_range.1.to_str().unwrap().to_string()
        } else {
            p.to_string()
        };
        let err = fails(&["simulate", &file, "--set", set, "--t-end", "0.1"]);
        assert!(
            err.starts_with(&format!("error: {message}")),
            "--set {set}:\n{err}"
        );
    }
}

#[test]
fn unknown_subject_and_experiment_name_the_argument() {
    let p = model("elbow.msk");
    let p = p.to_str().unwrap();
    let err = fails(&["simulate", p, "--subject", "P9", "--t-end", "0.1"]);
    assert!(err.starts_with("error: --subject P9:"), "{err}");
    assert!(err.contains("P1, P2, P3, P4"), "{err}");
    let err = fails(&["check", p, "--subject", "P9"]);
    assert!(err.starts_with("error: --subject P9:"), "{err}");
    let err = fails(&["simulate", p, "--experiment", "exp9", "--t-end", "0.1"]);
    assert!(err.starts_with("error: --experiment exp9:"), "{err}");
    assert!(err.contains("exp1"), "{err}");
    let err = fails(&["ode", p, "--experiment", "exp9", "--json"]);
    assert!(err.starts_with("error: --experiment exp9:"), "{err}");
}

/// `--method bdf` gives the same swing as `dopri5` (and as the default,
/// `auto`, which is dopri5 on a model that is not stiff); an unknown method
/// or integrator is refused by name.
#[test]
fn simulate_method_bdf_agrees_and_unknown_methods_are_refused() {
    let p = model("elbow.msk");
    let p = p.to_str().unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["simulate", p, "--experiment", "exp1", "--dt", "0.05"];
        args.extend_from_slice(extra);
        csv(&succeeds(&args)).1
    };
    let dopri = run(&["--method", "dopri5", "--rtol", "1e-10"]);
    let bdf = run(&["--method", "bdf", "--rtol", "1e-10"]);
    assert_eq!(dopri.len(), bdf.len());
    for (a, b) in dopri.iter().zip(&bdf) {
        assert!((a[1] - b[1]).abs() < 1e-6, "theta: dopri5 {a:?}, bdf {b:?}");
    }
    assert_eq!(
        run(&[]),
        run(&["--method", "dopri5"]),
        "auto is dopri5 here"
    );
    let err = fails(&["simulate", p, "--method", "radau"]);
    assert!(
        err.starts_with("error: --method radau:") && err.contains("auto, dopri5, bdf or rk4"),
        "{err}"
    );
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/data/elbow_P2_exp2.csv");
    let data = format!("{}@exp2", data.display());
    let err = fails(&["fit", p, "--data", &data, "--integrator", "euler"]);
    assert!(err.starts_with("error: --integrator euler:"), "{err}");
}

#[test]
fn bad_times_name_the_argument() {
    let p = model("pendulum.msk");
    let p = p.to_str().unwrap();
    let err = fails(&["simulate", p, "--t-end", "2kg"]);
    assert!(err.starts_with("error: --t-end 2kg:"), "{err}");
    let err = fails(&["simulate", p, "--dt=-1"]);
    assert!(err.starts_with("error: --dt -1:"), "{err}");
    let err = fails(&["simulate", p, "--rtol", "2"]);
    assert!(err.starts_with("error: --rtol 2:"), "{err}");
}

#[test]
fn absurd_output_grid_is_refused() {
    // 1e300 rows would overflow the allocation of the time grid.
    let err = fails(&[
        "simulate",
        model("pendulum.msk").to_str().unwrap(),
        "--t-end",
        "1",
        "--dt",
        "1e-300",
    ]);
    assert!(
        err.starts_with("error: --t-end 1 with --dt 1e-300: 1.000e300 output rows"),
        "{err}"
    );
    let err = fails(&[
        "simulate",
        model("pendulum.msk").to_str().unwrap(),
        "--t-end",
        "1e300",
    ]);
    assert!(
        err.starts_with("error: --t-end 1e300 with --dt 5ms:"),
        "{err}"
    );
}

#[test]
fn usage_errors_exit_1() {
    // Errors exit with status 1 (docs/design.md), command-line misuse included.
    let err = fails(&[
        "simulate",
        model("pendulum.msk").to_str().unwrap(),
        "--no-such-flag",
    ]);
    assert!(err.contains("--no-such-flag"), "{err}");
    let err = fails(&["frobnicate"]);
    assert!(err.contains("frobnicate"), "{err}");
    // Asking for help is no error.
    assert!(succeeds(&["--help"]).contains("simulate"));
}

#[test]
fn output_file_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.csv");
    let stdout = succeeds(&[
        "simulate",
        model("pendulum.msk").to_str().unwrap(),
        "--t-end",
        "1",
        "--dt",
        "0.1",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(
        stdout.is_empty(),
        "with -o nothing goes to stdout: {stdout}"
    );
    let written = std::fs::read_to_string(&out).expect("the CSV file");
    let (header, rows) = csv(&written);
    assert_eq!(&header[..2], ["time", "theta"]);
    assert_eq!(rows.len(), 11);
    // The same numbers as on stdout.
    let direct = succeeds(&[
        "simulate",
        model("pendulum.msk").to_str().unwrap(),
        "--t-end",
        "1",
        "--dt",
        "0.1",
    ]);
    assert_eq!(written, direct);
}

#[test]
fn unwritable_output_file_exits_1() {
    let err = fails(&[
        "simulate",
        model("pendulum.msk").to_str().unwrap(),
        "--t-end",
        "0.1",
        "-o",
        "/nonexistent/dir/out.csv",
    ]);
    assert!(
        err.contains("/nonexistent/dir/out.csv: cannot write"),
        "{err}"
    );
}

#[test]
fn closed_stdout_is_not_a_panic() {
    use std::process::Stdio;
    // A reader that has gone (`msk ode ... | head -c 0`): its end of the
    // pipe is closed before msk, still compiling, writes anything.
    for args in [
        vec!["ode", "--json"],
        vec!["ode"],
        vec!["check"],
        vec!["simulate", "--t-end", "1"],
    ] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_msk"));
        cmd.arg(args[0])
            .arg(model("elbow.msk"))
            .args(&args[1..])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let mut child = cmd.spawn().unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = text(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
    }
}

/// Every command that takes `NAME=VALUE` arguments parses them once, at the
/// command line, and names the bad one; in a trials file, the trial too.
#[test]
fn name_value_arguments_are_parsed_once_and_named() {
    let elbow = model("elbow.msk");
    let elbow = elbow.to_str().unwrap();
    let data = format!("{}@exp3", model("data/elbow_P2_exp3.csv").to_str().unwrap());
    for (args, message) in [
        (
            vec!["fit", elbow, "--data", &data, "--set", "alpha=abc"],
            "--set alpha=abc: `abc` is not a number",
        ),
        (
            vec!["ident", elbow, "--set", "alpha"],
            "--set alpha: expected NAME=VALUE",
        ),
        (
            vec!["ident", elbow, "--rest", "theta"],
            "ident: --rest theta: expected NAME=VALUE",
        ),
    ] {
        let err = fails(&args);
        assert!(
            err.starts_with(&format!("error: {message}")),
            "{args:?}:\n{err}"
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let trials = dir.path().join("t.toml");
    std::fs::write(
        &trials,
        format!(
            "[[trial]]\nlabel = \"one\"\ndata = \"{}\"\nexperiment = \"exp3\"\nset = [\"alpha=1kgg\"]\n",
            model("data/elbow_P2_exp3.csv").display()
        ),
    )
    .unwrap();
    let err = fails(&["fit", elbow, "--trials", trials.to_str().unwrap()]);
    assert!(
        err.starts_with("error: trial one: set alpha=1kgg:"),
        "{err}"
    );
}

/// The FES experiment on the default subject comes to rest inside the
/// flexion limit, whose damping acts only while entering: the velocity
/// switch then flips on numerical noise at one instant. Both sides give the
/// same motion there (no velocity, no damping), so the switch is held and
/// the run goes on; the rest angle equals that of the same model with the
/// limit damped both ways, which has no velocity switch.
#[test]
fn a_switch_resting_on_its_surface_is_held_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let elbow = std::fs::read_to_string(model("elbow.msk")).unwrap();
    let both_ways = elbow.replace("damping b_lim when entering", "damping b_lim");
    assert_ne!(both_ways, elbow);
    let plain = dir.path().join("both_ways.msk");
    std::fs::write(&plain, both_ways).unwrap();
    let last_row = |file: &str, out: &str| -> Vec<f64> {
        let out = dir.path().join(out);
        let o = msk(&[
            "simulate",
            file,
            "--experiment",
            "fes_p1",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let csv = std::fs::read_to_string(&out).unwrap();
        let last = csv.lines().last().unwrap();
        last.split(',').map(|v| v.parse().unwrap()).collect()
    };
    let held = last_row(model("elbow.msk").to_str().unwrap(), "held.csv");
    let reference = last_row(plain.to_str().unwrap(), "plain.csv");
    assert_eq!(held[0], 10.0);
    assert!(
        (held[1] - reference[1]).abs() < 1e-8,
        "{held:?} vs {reference:?}"
    );
    assert!(held[2].abs() < 1e-8, "still moving: {held:?}");
}
