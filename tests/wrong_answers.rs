//! Inputs that once gave a plausible but wrong answer with exit 0: each is
//! now a clear error naming its place (or the answer says what it is).

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs msk in the repository, expecting exit 1 and a message containing
/// every one of `says`; returns stderr.
#[track_caller]
fn refused(args: &[&str], says: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(1),
        "msk {args:?}\nstdout:\n{}\nstderr:\n{err}",
        String::from_utf8_lossy(&out.stdout)
    );
    for s in says {
        assert!(err.contains(s), "msk {args:?}: no `{s}` in\n{err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// The bundled exp2 trial with `edit` applied to its lines, as a file in `dir`.
fn edited_trial(dir: &Path, edit: impl Fn(usize, &str) -> String) -> PathBuf {
    let text = std::fs::read_to_string(repo("models/data/elbow_P2_exp2.csv")).unwrap();
    let out: Vec<String> = text.lines().enumerate().map(|(i, l)| edit(i, l)).collect();
    let p = dir.join("trial.csv");
    std::fs::write(&p, out.join("\n") + "\n").unwrap();
    p
}

fn fit_args(data: &Path) -> Vec<String> {
    [
        "fit",
        "models/elbow.msk",
        "--subject",
        "P2",
        "--seeds",
        "guess",
        "--data",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([format!("{}@exp2", data.display())])
    .collect()
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

#[test]
fn one_out_of_scale_data_cell_is_refused_with_its_row() {
    let dir = tempfile::tempdir().unwrap();
    // Line 10 of the file (index 9) is a data row.
    let p = edited_trial(dir.path(), |i, l| {
        if i == 9 {
            format!("{},1e308", l.split(',').next().unwrap())
        } else {
            l.to_string()
        }
    });
    refused(
        &strs(&fit_args(&p)),
        &["row 10", "`theta`", "beyond any physical scale"],
    );
}

#[test]
fn milliseconds_under_a_seconds_header_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    // 200 Hz in ms (one sample in the 2 s window), and a record stretched
    // so that three samples fall in it.
    for (factor, n) in [(1000.0, "only 1 of 401"), (200.0, "only 3 of 401")] {
        let p = edited_trial(dir.path(), |_, l| match l.split_once(',') {
            Some((t, rest)) if t.parse::<f64>().is_ok() => {
                format!("{},{rest}", t.parse::<f64>().unwrap() * factor)
            }
            _ => l.to_string(),
        });
        refused(&strs(&fit_args(&p)), &[n, "the unit its header names"]);
    }
}

#[test]
fn set_of_an_estimated_parameter_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = edited_trial(dir.path(), |_, l| l.to_string());
    let mut a = fit_args(&p);
    a.extend(["--set".to_string(), "k_m1=50N/m".to_string()]);
    refused(&strs(&a), &["--set k_m1=50N/m", "is estimated"]);
}

#[test]
fn an_unclosed_quote_is_refused_not_read_as_fewer_rows() {
    // msk CSV (fit data).
    let text = "time [s],theta [rad]\n0,1\n0.01,\"1.1\n0.02,1.2\n0.03,1.3\n";
    let e = msk::data::parse_csv("q.csv", text).unwrap_err().to_string();
    assert!(e.contains("row 3") && e.contains("closing quote"), "{e}");
    // mvc readings, with a note column.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("mvc.csv");
    std::fs::write(
        &p,
        "angle [deg],force [N],force_sd [N],note\n56.5,-44.6,2.25,\n74.5,-69.3,2.23,\"moved\n94,-77.6,2.03,\n110,-80.1,2.1,\n",
    )
    .unwrap();
    refused(&mvc_args(&p), &["row", "closing quote"]);
}

fn mvc_args(p: &Path) -> Vec<&str> {
    vec![
        "mvc",
        p.to_str().unwrap(),
        "--model",
        "models/elbow.msk",
        "--subject",
        "P2",
        "--direction",
        "flexion",
        "--d-load",
        "255mm",
        "--d-cross-a",
        "300mm",
    ]
}

#[test]
fn an_empty_force_sd_cell_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("mvc.csv");
    std::fs::write(
        &p,
        "angle [deg],force [N],force_sd [N]\n56.5,-44.6,2.25\n74.5,-69.3,\n94,-77.6,2.03\n",
    )
    .unwrap();
    refused(&mvc_args(&p), &["force_sd [N]", "empty"]);
}

#[test]
fn fes_with_a_negative_span_is_refused() {
    refused(
        &[
            "fes",
            "--model",
            "models/elbow.msk",
            "--subject",
            "P1",
            "--experiment",
            "fes_p1",
            "--t-end=-1s",
        ],
        &["--t-end", "positive time"],
    );
}

#[test]
fn a_truncated_model_description_is_refused() {
    let src = std::fs::read_to_string(repo("models/pendulum.msk")).unwrap();
    let c = msk::compile::compile(
        &msk::diag::Source::new("pendulum.msk", src),
        &msk::compile::Options::default(),
    )
    .unwrap();
    let xml = msk::fmi::package::prepare(&c.model).unwrap().xml;
    assert!(msk::fmi::host::ModelDescription::parse(&xml).is_ok());
    for percent in [10, 50, 90, 99] {
        let mut cut = xml.len() * percent / 100;
        while !xml.is_char_boundary(cut) {
            cut -= 1;
        }
        let e = msk::fmi::host::ModelDescription::parse(&xml[..cut])
            .err()
            .unwrap_or_else(|| panic!("cut at {percent} % accepted"))
            .to_string();
        assert!(e.contains("modelDescription.xml"), "{e}");
    }
}

#[test]
fn an_unconverged_fit_says_so_and_gives_units() {
    use msk::fit::{FitOptions, Problem, Seeds, TrialSpec};
    let session = msk::session::Session::new(msk::diag::Source::new(
        "models/elbow.msk",
        std::fs::read_to_string(repo("models/elbow.msk")).unwrap(),
    ))
    .unwrap();
    let (table, units) = msk::data::read_csv(&repo("models/data/elbow_P2_exp2.csv")).unwrap();
    let spec = TrialSpec {
        label: "exp2".into(),
        table,
        units,
        experiment: Some("exp2".into()),
        sets: vec![],
    };
    let opts = FitOptions {
        subject: Some("P2".into()),
        seeds: Seeds::Guess,
        max_iter: 1,
        ..FitOptions::default()
    };
    let pb = Problem::new(&session, &[spec], &opts).unwrap();
    let res = pb.fit(&opts).unwrap();
    assert!(!res.converged);
    let text = res.text();
    assert!(text.contains("NOT CONVERGED"), "{text}");
    assert!(text.lines().next().unwrap().contains(" rad, MAE"), "{text}");
}

#[test]
fn an_angle_column_in_degrees_without_a_unit_is_doubted() {
    use msk::fit::{FitOptions, Problem, Seeds, TrialSpec};
    let session = msk::session::Session::new(msk::diag::Source::new(
        "models/elbow.msk",
        std::fs::read_to_string(repo("models/elbow.msk")).unwrap(),
    ))
    .unwrap();
    let text = std::fs::read_to_string(repo("models/data/elbow_P2_exp2.csv")).unwrap();
    let spec = |header: &str| {
        let deg: Vec<String> = text
            .lines()
            .map(|l| match l.split_once(',') {
                Some((t, v)) if v.parse::<f64>().is_ok() => {
                    format!("{t},{}", v.parse::<f64>().unwrap().to_degrees())
                }
                _ if l.starts_with('#') => l.to_string(),
                Some(_) => header.to_string(),
                None => l.to_string(),
            })
            .collect();
        let (table, units) = msk::data::parse_csv("deg.csv", &deg.join("\n")).unwrap();
        TrialSpec {
            label: "exp2".into(),
            table,
            units,
            experiment: Some("exp2".into()),
            sets: vec![],
        }
    };
    let opts = FitOptions {
        subject: Some("P2".into()),
        seeds: Seeds::Guess,
        max_iter: 1,
        ..FitOptions::default()
    };
    let doubts = |header: &str| {
        let pb = Problem::new(&session, &[spec(header)], &opts).unwrap();
        pb.fit(&opts).unwrap().warnings
    };
    let w = doubts("time [s],theta");
    assert!(
        w.iter()
            .any(|w| w.contains("`theta` has no unit") && w.contains("theta [deg]")),
        "{w:?}"
    );
    // Declared in degrees, the same values raise no doubt.
    let w = doubts("time [s],theta [deg]");
    assert!(!w.iter().any(|w| w.contains("no unit")), "{w:?}");
}

#[test]
fn an_unused_let_is_checked_and_reported() {
    let base = std::fs::read_to_string(repo("models/pendulum.msk")).unwrap();
    let compile = |extra: &str| {
        msk::compile::compile(
            &msk::diag::Source::new("p.msk", format!("{base}\n{extra}\n")),
            &msk::compile::Options::default(),
        )
    };
    let e = compile("let loop = loop + 1 m").unwrap_err().render();
    assert!(e.contains("`loop` is defined in terms of itself"), "{e}");
    let e = compile("let wrong = 1 m + 1 s").unwrap_err().render();
    assert!(e.contains("unit mismatch") || e.contains("mismatch"), "{e}");
    let c = compile("let spare = 2 m").unwrap();
    assert!(
        c.render_warnings()
            .contains("`spare` is defined but never used"),
        "{}",
        c.render_warnings()
    );
}

#[test]
fn a_length_column_in_millimetres_without_a_unit_is_doubted() {
    use msk::fit::{FitOptions, Problem, Seeds, TrialSpec};
    let dir = std::env::temp_dir().join(format!("msk-mm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .args([
            "simulate",
            repo("models/hill_modified.msk").to_str().unwrap(),
            "--experiment",
            "step",
            "--t-end",
            "2",
            "--dt",
            "10ms",
            "--outputs",
            "x",
            "-o",
        ])
        .arg(dir.join("h.csv"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("h.csv")).unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let session = msk::session::Session::new(msk::diag::Source::new(
        "models/hill_modified.msk",
        std::fs::read_to_string(repo("models/hill_modified.msk")).unwrap(),
    ))
    .unwrap();
    let warnings = |header: &str, scale: f64| {
        let mut lines = vec![header.to_string()];
        for l in text.lines().skip(1) {
            let (t, x) = l.split_once(',').unwrap();
            lines.push(format!("{t},{}", x.parse::<f64>().unwrap() * scale));
        }
        let (table, units) = msk::data::parse_csv("h.csv", &lines.join("\n")).unwrap();
        let spec = TrialSpec {
            label: "step".into(),
            table,
            units,
            experiment: Some("step".into()),
            sets: vec![],
        };
        let opts = FitOptions {
            seeds: Seeds::Guess,
            max_iter: 1,
            ..FitOptions::default()
        };
        let pb = Problem::new(&session, &[spec], &opts).unwrap();
        let res = pb.fit(&opts).unwrap();
        (res.warnings.clone(), res.text())
    };
    let (w, text_out) = warnings("time [s],x", 1000.0);
    assert!(
        w.iter()
            .any(|w| w.contains("`x` has no unit, so it is read in m") && w.contains("x [mm]")),
        "{w:?}"
    );
    assert!(text_out.contains(" m, MAE "), "{text_out}");
    // In metres, or declared in millimetres, no doubt.
    assert!(warnings("time [s],x", 1.0).0.is_empty());
    assert!(warnings("time [s],x [mm]", 1000.0).0.is_empty());
}
