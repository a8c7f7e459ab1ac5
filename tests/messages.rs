//! Syntax errors that name what is really there: a non-breaking space is
//! not "end of file".

use msk::compile::{Options, compile};
use msk::diag::Source;

fn error_of(text: &str) -> String {
    compile(&Source::new("m.msk", text), &Options::default())
        .err()
        .map(|e| e.render())
        .unwrap_or_else(|| panic!("accepted:\n{text}"))
}

#[test]
fn a_non_breaking_space_is_named() {
    let e = error_of("model m\ngravity\u{a0}9.81 m/s^2 down\n");
    assert!(e.contains("a non-breaking space (U+00A0)"), "{e}");
    assert!(e.contains("m.msk:2:8"), "{e}");
    assert!(e.contains("replace it with a plain space"), "{e}");
    assert!(!e.contains("end of file"), "{e}");
}

#[test]
fn the_end_of_the_file_is_named_as_such() {
    let e = error_of("model m\ngravity");
    assert!(e.contains("found end of file"), "{e}");
}

const PENDULUM: &str = "model p\ngravity 9.81 m/s^2 down\nsegment ground fixed\nsegment bar { mass 0.2 kg  com 0.1 m  inertia 0.002 kg m^2 about joint }\njoint pivot hinge ground -> bar { coordinate theta start 0 rad }\noutput theta, theta_dot\n";

/// The message of the first error, and how many alternatives it offers.
fn syntax_message(text: &str) -> (String, usize) {
    let e = compile(&Source::new("m.msk", text), &Options::default())
        .err()
        .unwrap_or_else(|| panic!("accepted:\n{text}"));
    let m = e.message().to_string();
    let expected = m
        .split("expected ")
        .nth(1)
        .and_then(|s| s.split(", found").next())
        .unwrap_or_else(|| panic!("{m}"));
    let n = expected.matches(" or ").count() + expected.matches("`, ").count() + 1;
    (m, n)
}

#[test]
fn realistic_syntax_mistakes_name_the_token_that_is_missing() {
    for (mistake, from, to, want) in [
        (
            "no arrow between the parent and the child",
            "ground -> bar",
            "ground bar",
            "expected `->`, found `bar`",
        ),
        (
            "no colon before an input's unit",
            "output theta",
            "input tau N m torque on pivot\noutput theta",
            "expected `:`, found `N`",
        ),
        (
            "a comma left out of an output list",
            "output theta, theta_dot",
            "output theta theta_dot",
            "`,`",
        ),
        (
            "a segment block left open",
            "about joint }",
            "about joint",
            "`}`",
        ),
        (
            "no `=` in a parameter",
            "output theta",
            "param k 3 N/m\noutput theta",
            "`=`",
        ),
        (
            "a value left out",
            "output theta",
            "param k = = 3 N/m\noutput theta",
            "expected a value, found `=`",
        ),
        (
            "a misspelt keyword",
            "segment bar",
            "segmnet bar",
            "or a declaration (",
        ),
    ] {
        let text = PENDULUM.replace(from, to);
        assert_ne!(text, PENDULUM);
        let (m, n) = syntax_message(&text);
        assert!(m.contains(want), "{mistake}: {m}");
        // One token, or the few that make sense there; never the whole
        // list of declarations keyword by keyword.
        assert!(n <= 4, "{mistake}: {n} alternatives: {m}");
        assert!(!m.contains("experiment block"), "{mistake}: {m}");
    }
}

#[test]
fn a_syntax_error_is_said_once_in_its_rendering() {
    let text = PENDULUM.replace("ground -> bar", "ground bar");
    let e = error_of(&text);
    assert_eq!(e.matches("expected `->`").count(), 1, "{e}");
    assert!(e.contains("m.msk:5:26"), "{e}");
}

#[test]
fn a_slider_takes_a_force_input_and_a_hinge_says_to_write_torque() {
    let slider = "model c\ngravity 9.81 m/s^2 down\nsegment ground fixed\nsegment cart { mass 2 kg  com 0 m }\njoint slide slider ground -> cart { coordinate s start 0 m  axis 90 deg }\ninput push : N force on slide\noutput s\n";
    let c = compile(&Source::new("c.msk", slider), &Options::default())
        .unwrap_or_else(|e| panic!("{}", e.render()));
    assert_eq!(c.model.inputs.len(), 1);
    // In N only.
    let e = error_of(&slider.replace("push : N force", "push : N m force"));
    assert!(e.contains("a force input on `slide` must be in `N`"), "{e}");
    // On a hinge, a force input is an error that says what to write.
    let e = error_of(&PENDULUM.replace(
        "output theta",
        "input tau : N m force on pivot\noutput theta",
    ));
    assert!(e.contains("written `torque on pivot`"), "{e}");
    assert!(e.contains("m.msk:6:"), "{e}");
}

/// stdout and stderr of msk.
fn msk(args: &[&str]) -> (String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run msk");
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn fit_and_diagnose_say_each_warning_and_error_once() {
    let dir = std::env::temp_dir().join(format!("msk-once-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // Degrees under a header without units: a warning, and a fit.
    let text = std::fs::read_to_string("models/data/elbow_P2_exp3.csv").unwrap();
    let mut csv = String::from("time,theta\n");
    for line in text.lines().filter(|l| !l.starts_with('#')).skip(1) {
        let (t, th) = line.split_once(',').unwrap();
        let th: f64 = th.parse().unwrap();
        csv.push_str(&format!("{t},{}\n", th.to_degrees()));
    }
    let data = dir.join("deg.csv");
    std::fs::write(&data, csv).unwrap();
    let d = format!("{}@exp3", data.display());
    for cmd in [
        vec!["fit", "models/elbow.msk", "--data", &d, "--seeds", "guess"],
        vec![
            "diagnose",
            "models/elbow.msk",
            "--data",
            &d,
            "--seeds",
            "guess",
            "--max-effects",
            "0",
        ],
    ] {
        let (out, err) = msk(&cmd);
        let all = format!("{out}{err}");
        assert_eq!(all.matches("has no unit").count(), 1, "{}:\n{all}", cmd[0]);
        // The RMSE is printed with its unit.
        assert!(all.contains(" rad, MAE "), "{all}");
    }
    // An error, once.
    let (_, err) = msk(&["fit", "models/elbow.msk", "--data", &d, "--set", "nope=1"]);
    assert_eq!(err.matches("`nope` is not a parameter").count(), 1, "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
