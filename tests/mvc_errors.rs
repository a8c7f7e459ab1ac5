//! `msk mvc` and `msk fes` on bad input: every error names where it is
//! (file, row, column or flag) and no command prints inf, null or a fit
//! that failed as if it were a result.

use std::path::{Path, PathBuf};
use std::process::Command;

/// (exit success, stdout, stderr) of `msk args`.
fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run msk");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A scratch file of this test process.
fn scratch(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("msk_mvc_errors_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `msk mvc FILE` for P1 with the Table 6.1 rig, plus `extra`.
fn mvc(file: &Path, direction: &str, extra: &[&str]) -> (bool, String, String) {
    let f = file.to_str().unwrap();
    let mut args = vec![
        "mvc",
        f,
        "--model",
        "models/elbow.msk",
        "--subject",
        "P1",
        "--direction",
        direction,
        "--d-load",
        "255mm",
        "--d-cross-a",
        "242.5mm",
    ];
    args.extend_from_slice(extra);
    run(&args)
}

/// The command fails and its message contains every one of `parts`.
fn fails_with(r: (bool, String, String), parts: &[&str]) {
    let (ok, out, err) = r;
    assert!(!ok, "succeeded: {out}");
    for p in parts {
        assert!(err.contains(p), "`{p}` not in: {err}");
    }
}

#[test]
fn an_angle_outside_the_range_or_with_the_wrong_moment_arm_names_row_and_column() {
    // The comment line counts: row 2 of the data is line 4 of the file.
    let f = scratch(
        "range.csv",
        "# P1 flexion\nangle [deg],force [N]\n90,-40\n190,-40\n",
    );
    fails_with(
        mvc(&f, "flexion", &[]),
        &[
            "range.csv",
            "row 2 (line 4)",
            "column `angle`",
            "outside the range",
        ],
    );
    // The biceps flexes at 57.2 deg: an extension reading cannot be its.
    fails_with(
        run(&[
            "mvc",
            "tests/data/mvc/p1_flexion.csv",
            "--model",
            "models/elbow.msk",
            "--subject",
            "P1",
            "--direction",
            "extension",
            "--muscle",
            "biceps",
            "--d-load",
            "255mm",
            "--d-cross-a",
            "242.5mm",
        ]),
        &["row 1 (line 3)", "column `angle`", "pulls in flexion"],
    );
}

#[test]
fn a_vanishing_moment_arm_is_an_error_not_inf() {
    for angle in ["0", "180"] {
        let f = scratch(
            &format!("zero_{angle}.csv"),
            &format!("angle [deg],force [N]\n90,-40\n{angle},-40\n"),
        );
        fails_with(
            mvc(&f, "flexion", &["--json"]),
            &["row 2 (line 3)", "column `angle`", "vanishes"],
        );
    }
    // Near zero but not zero (172 deg for P7) stays a flagged, finite row.
    let (ok, out, err) = run(&[
        "mvc",
        "tests/data/mvc/p7_flexion.csv",
        "--model",
        "models/elbow.msk",
        "--subject",
        "P7",
        "--direction",
        "flexion",
        "--d-load",
        "270mm",
        "--d-cross-a",
        "265mm",
        "--json",
    ]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    for r in j["rows"].as_array().unwrap() {
        for k in [
            "force_n",
            "force_sd_n",
            "length_m",
            "normalised",
            "moment_arm_m",
        ] {
            assert!(r[k].as_f64().is_some_and(f64::is_finite), "{k}: {r}");
        }
    }
}

#[test]
fn missing_or_non_finite_values_name_the_row_and_the_column() {
    let f = scratch("empty.csv", "angle [deg],force [N]\n90,-40\n100,\n");
    fails_with(
        mvc(&f, "flexion", &[]),
        &["row 2 (line 3)", "column `force [N]`", "required"],
    );
    let f = scratch("nan.csv", "angle [deg],force [N]\n90,-40\nNaN,-30\n");
    fails_with(
        mvc(&f, "flexion", &[]),
        &["row 2 (line 3)", "column `angle [deg]`", "not finite"],
    );
    let f = scratch(
        "sd.csv",
        "angle [deg],force [N],force_sd [N]\n90,-40,1\n100,-30,-2\n",
    );
    fails_with(
        mvc(&f, "flexion", &[]),
        &["row 2 (line 3)", "column `force_sd [N]`", "negative"],
    );
    let f = scratch("positive.csv", "angle [deg],force [N]\n90,40\n100,30\n");
    fails_with(
        mvc(&f, "flexion", &[]),
        &["positive contractile-element force"],
    );
}

#[test]
fn negative_standard_deviations_on_the_command_line_are_refused() {
    fails_with(
        mvc(
            Path::new("tests/data/mvc/p1_flexion.csv"),
            "flexion",
            &["--angle-sd=-1deg"],
        ),
        &["--angle-sd -1deg", "negative"],
    );
    let fes = |extra: &[&str]| {
        let mut a = vec![
            "fes",
            "--model",
            "models/elbow.msk",
            "--subject",
            "P1",
            "--experiment",
            "fes_p1",
            "--measured-start",
            "126deg",
            "--measured-angle",
            "97.9deg",
        ];
        a.extend_from_slice(extra);
        run(&a)
    };
    fails_with(
        fes(&["--measured-angle-sd=-1deg"]),
        &["--measured-angle-sd -1deg", "negative"],
    );
    fails_with(
        fes(&["--measured-angle-sd=0deg"]),
        &["--measured-angle-sd 0deg", "positive"],
    );
    fails_with(
        fes(&["--measured-angle-sd=10deg", "--measured-start-sd=-1deg"]),
        &["--measured-start-sd -1deg", "negative"],
    );
    fails_with(
        fes(&[
            "--measured-angle-sd=10deg",
            "--iso-angle",
            "141deg",
            "--iso-force=-8.03N",
            "--iso-force-sd=-0.4N",
            "--d-load",
            "255mm",
            "--d-cross-a",
            "242.5mm",
        ]),
        &["--iso-force-sd -0.4N", "negative"],
    );
}

#[test]
fn a_muscle_without_a_contractile_element_is_refused_on_every_run() {
    let text = std::fs::read_to_string("models/elbow.msk").unwrap();
    let without = text.replace("  contractile input F_ce2\n", "");
    assert_ne!(
        without, text,
        "the triceps declares its contractile element"
    );
    let model = scratch("no_ce.msk", &without);
    let (ok, _, err) = run(&["check", model.to_str().unwrap()]);
    assert!(ok, "the model without F_ce2 compiles: {err}");
    let (ok, _, err) = run(&[
        "mvc",
        "tests/data/mvc/p1_extension.csv",
        "--model",
        model.to_str().unwrap(),
        "--subject",
        "P1",
        "--direction",
        "extension",
        "--d-load",
        "255mm",
        "--d-cross-a",
        "242.5mm",
    ]);
    assert!(!ok);
    assert!(
        err.contains("`triceps` has no contractile element"),
        "{err}"
    );
}

#[test]
fn fes_refuses_an_experiment_without_a_force_step_and_a_failed_fit() {
    fails_with(
        run(&[
            "fes",
            "--model",
            "models/elbow.msk",
            "--subject",
            "P1",
            "--experiment",
            "exp1",
        ]),
        &["`exp1` has no contractile force step"],
    );
    // Degrees under a header without a unit: read as radians, outside
    // the joint's range.
    let rows: String = (0..20)
        .map(|k| format!("{},{}\n", k as f64 * 0.5, 126.0 - k as f64))
        .collect();
    let deg = scratch("traj_deg.csv", &format!("time [s],theta\n{rows}"));
    fails_with(
        run(&[
            "fes",
            "--model",
            "models/elbow.msk",
            "--subject",
            "P1",
            "--experiment",
            "fes_p1",
            "--data",
            deg.to_str().unwrap(),
        ]),
        &["row 1", "outside its range", "theta [deg]"],
    );
    // Radians labelled as degrees: in range, but no scale reaches 2 deg
    // of elbow angle; the fit fails and says so (exit 1, no scale 0).
    let rows: String = (0..20)
        .map(|k| format!("{},{}\n", k as f64 * 0.5, 2.2 - 0.02 * k as f64))
        .collect();
    let rad = scratch("traj_rad.csv", &format!("time [s],theta [deg]\n{rows}"));
    let (ok, out, err) = run(&[
        "fes",
        "--model",
        "models/elbow.msk",
        "--subject",
        "P1",
        "--experiment",
        "fes_p1",
        "--data",
        rad.to_str().unwrap(),
    ]);
    assert!(!ok, "succeeded: {out}");
    assert!(
        err.contains("fit failed") && err.contains("spread"),
        "{err}"
    );
    assert!(!out.contains("NaN"), "{out}");
    // Held above the passive rest angle: only a negative scale would do,
    // and the fit runs towards zero, where the data no longer determine
    // it; that is a failure, not "scale 0, CI NaN".
    let rows: String = (0..20).map(|k| format!("{k},150\n")).collect();
    let up = scratch("traj_up.csv", &format!("time [s],theta [deg]\n{rows}"));
    fails_with(
        run(&[
            "fes",
            "--model",
            "models/elbow.msk",
            "--subject",
            "P1",
            "--experiment",
            "fes_p1",
            "--data",
            up.to_str().unwrap(),
        ]),
        &["fit failed", "the scale", "check the units of the data"],
    );
}
