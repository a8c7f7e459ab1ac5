//! `msk mvc` and `msk fes` against the thesis's chapter 6 and 7 tables
//! (tests/data/mvc, typed from the thesis; see its README).

mod common;

use msk::mvc::{self, Direction, Geometry, Rig};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/mvc")
        .join(name)
}

fn msk(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run msk");
    assert!(
        out.status.success(),
        "msk {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// Rows of a CSV with a header (comment lines skipped), as strings.
fn table(name: &str) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(data(name)).expect("data file");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .skip(1)
        .map(|l| l.split(',').map(|s| s.trim().to_string()).collect())
        .collect()
}

/// The rig of Table 6.1: (d_load mm, d_crossA mm).
fn rig(subject: &str, direction: &str) -> (String, String) {
    let r = table("rig.csv")
        .into_iter()
        .find(|r| r[0] == subject && r[1] == direction)
        .expect("rig row");
    (format!("{}mm", r[2]), format!("{}mm", r[3]))
}

/// `msk mvc --json` for one subject and direction, with extra arguments.
fn mvc_json(subject: &str, direction: &str, extra: &[&str]) -> Value {
    let (dl, da) = rig(subject, direction);
    let file = data(&format!("{}_{direction}.csv", subject.to_lowercase()));
    let file = file.to_str().unwrap().to_string();
    let mut args = vec![
        "mvc",
        &file,
        "--model",
        "models/elbow.msk",
        "--subject",
        subject,
        "--direction",
        direction,
        "--d-load",
        &dl,
        "--d-cross-a",
        &da,
        "--json",
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&msk(&args)).expect("one JSON object")
}

const SUBJECTS: [&str; 5] = ["P1", "P2", "P3", "P6", "P7"];
const DIRECTIONS: [&str; 2] = ["flexion", "extension"];

/// (subject, direction, angle, length rel. error, force rel. error) of
/// every row of Tables 6.8-6.12, computed with `extra` arguments per
/// subject and direction.
fn compare_with_tables(
    extra: &dyn Fn(&str, &str) -> Vec<String>,
) -> Vec<(String, String, f64, f64, f64)> {
    let expected = table("ce_force_length.csv");
    let mut out = Vec::new();
    for s in SUBJECTS {
        for d in DIRECTIONS {
            let ex = extra(s, d);
            let ex: Vec<&str> = ex.iter().map(String::as_str).collect();
            let j = mvc_json(s, d, &ex);
            let rows = j["rows"].as_array().unwrap();
            let want: Vec<&Vec<String>> =
                expected.iter().filter(|r| r[0] == s && r[1] == d).collect();
            assert_eq!(rows.len(), want.len(), "{s} {d}: row count");
            for (r, w) in rows.iter().zip(want) {
                let angle: f64 = w[3].parse().unwrap();
                assert!((r["angle_deg"].as_f64().unwrap() - angle).abs() < 1e-9);
                let x: f64 = w[4].parse().unwrap();
                let f: f64 = w[5].parse().unwrap();
                let ex = r["length_m"].as_f64().unwrap() / x - 1.0;
                let ef = r["force_n"].as_f64().unwrap() / f - 1.0;
                out.push((s.to_string(), d.to_string(), angle, ex, ef));
            }
        }
    }
    out
}

#[test]
fn worked_example_p1_flexion() {
    // docs/physics.md 4: P1 flexion at 57.2 deg, F_measured = -34.8 N,
    // d_load 0.255 m, d_crossA 0.2425 m -> x1 = 0.148 m, F_ce1 = 442 N.
    let j = mvc_json("P1", "flexion", &[]);
    let r = &j["rows"][0];
    assert_eq!(r["angle_deg"].as_f64().unwrap(), 57.2);
    let x = r["length_m"].as_f64().unwrap();
    let f = r["force_n"].as_f64().unwrap();
    assert!((x - 0.148).abs() < 5e-4, "x1 = {x}");
    assert!((f / 442.0 - 1.0).abs() < 0.005, "F_ce1 = {f}");
    // The CE force is positive, the hand force has the rig's sign.
    assert!(r["load_n"].as_f64().unwrap() < 0.0);
    assert_eq!(j["muscle"], "biceps");
}

#[test]
fn tables_6_8_to_6_12_are_reproduced_and_the_rest_explained() {
    let ok = |e: &(String, String, f64, f64, f64)| e.3.abs() <= 0.02 && e.4.abs() <= 0.02;
    // 1. With the geometry exactly as printed (Tables 5.2 and 6.2).
    let rows = compare_with_tables(&|_, _| Vec::new());
    assert_eq!(rows.len(), 69);
    let bad: Vec<_> = rows.iter().filter(|e| !ok(e)).collect();
    // Every row of P1, P2 and P3 and every force but one: within 2 %.
    for e in &rows {
        if ["P1", "P2", "P3"].contains(&e.0.as_str()) {
            assert!(ok(e), "{e:?}");
        }
        if !(e.0 == "P6" && e.2 == 162.0) {
            assert!(e.4.abs() <= 0.011, "force {e:?}");
        }
    }
    // The rows missed: P6 biceps lengths (the printed lengths are all
    // longer), P7 triceps lengths (all shorter), and P6 at 162 deg.
    for e in &bad {
        let explained = (e.0 == "P6" && e.1 == "flexion") || (e.0 == "P7" && e.1 == "extension");
        assert!(explained, "unexplained row {e:?}");
    }
    assert_eq!(bad.len(), 7, "{bad:?}");
    // 2. Why: in those two muscles the printed lengths differ from the
    // model's by a constant, not by noise, i.e. the tables were computed
    // with another tendon length than Tables 6.2 prints. P6 biceps: the
    // printed x1 are 2.0 mm longer (sd 0.4 mm over 7 rows): x1t = 114 mm,
    // not 116 +- 8 mm. P7 triceps: 4.0 mm shorter (sd 0.3 mm): x2t =
    // 137 mm, not 133 +- 8.7 mm. Both within the measurement's own SD.
    let expected = table("ce_force_length.csv");
    for (s, d, mean_mm) in [("P6", "flexion", 2.0), ("P7", "extension", -4.0)] {
        let j = mvc_json(s, d, &[]);
        let diffs: Vec<f64> = j["rows"]
            .as_array()
            .unwrap()
            .iter()
            .zip(expected.iter().filter(|r| r[0] == s && r[1] == d))
            .map(|(r, w)| (w[4].parse::<f64>().unwrap() - r["length_m"].as_f64().unwrap()) * 1e3)
            .collect();
        let n = diffs.len() as f64;
        let mean = diffs.iter().sum::<f64>() / n;
        let sd = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!((mean - mean_mm).abs() < 0.1, "{s} {d}: offset {mean} mm");
        assert!(sd < 0.5, "{s} {d}: offset sd {sd} mm (not a constant)");
    }
    // 3. With those tendon lengths every row but one is within 2 %...
    let rows = compare_with_tables(&|s, d| match (s, d) {
        ("P6", "flexion") => vec!["--set".into(), "x1t=114mm".into()],
        ("P7", "extension") => vec!["--set".into(), "x2t=137mm".into()],
        _ => Vec::new(),
    });
    let good = rows.iter().filter(|e| ok(e)).count();
    assert_eq!(good, 68, "{rows:?}");
    assert!(good as f64 / rows.len() as f64 >= 0.95);
    let last: Vec<_> = rows.iter().filter(|e| !ok(e)).collect();
    assert_eq!((last[0].0.as_str(), last[0].2), ("P6", 162.0));
    // 4. ... and that one, P6 at 162 deg (704 N printed, 726 N here), is
    // the angle's rounding: printed to 3 significant figures it lies in
    // [161.5, 162.5] deg, and the moment arm changes by 2.8 % per degree
    // there; at 161.5 deg the printed force is reproduced.
    let j = mvc_json("P6", "flexion", &["--set", "x1t=114mm"]);
    let r = &j["rows"][6];
    assert!(r["sensitivity_per_deg"].as_f64().unwrap() > 0.025);
    let text = "angle [deg],force [N]\n161.5,-15.0\n";
    let path = std::env::temp_dir().join(format!("msk_mvc_p6_{}.csv", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let out = msk(&[
        "mvc",
        path.to_str().unwrap(),
        "--model",
        "models/elbow.msk",
        "--subject",
        "P6",
        "--direction",
        "flexion",
        "--d-load",
        "240mm",
        "--d-cross-a",
        "232.5mm",
        "--set",
        "x1t=114mm",
        "--json",
    ]);
    let _ = std::fs::remove_file(&path);
    let j: Value = serde_json::from_str(&out).unwrap();
    let f = j["rows"][0]["force_n"].as_f64().unwrap();
    assert!((f / 704.0 - 1.0).abs() < 0.01, "F at 161.5 deg: {f}");
}

#[test]
fn rows_the_model_cannot_explain_are_flagged_with_a_reason() {
    // P7 at 172 deg: the biceps moment arm is 12 % of its largest; the
    // thesis's 1350 N there "was presumed to be unrealistic".
    let j = mvc_json("P7", "flexion", &[]);
    let rows = j["rows"].as_array().unwrap();
    for r in rows {
        let flagged = r["flags"]
            .as_array()
            .unwrap()
            .iter()
            .any(|f| f["kind"] == "moment_arm_near_zero");
        assert_eq!(flagged, r["angle_deg"].as_f64().unwrap() == 172.0, "{r}");
    }
    let reason = rows[6]["flags"][0]["reason"].as_str().unwrap();
    assert!(reason.contains("moment arm"), "{reason}");
    // It is left out of the normalisation, as in the thesis (the maximum
    // is taken at 156 deg).
    assert!((rows[5]["normalised"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    // P1 is explained throughout.
    for d in DIRECTIONS {
        let j = mvc_json("P1", d, &[]);
        for r in j["rows"].as_array().unwrap() {
            assert!(r["flags"].as_array().unwrap().is_empty(), "P1 {d}: {r}");
        }
    }
    // The rows the thesis itself doubts carry a `note` in the data files
    // and are flagged `noted` with it: P7 at 172 deg (6.5.3), P2 at 41.5
    // deg (the trunk pushed, seen on video) and the fully extended rows
    // with a rotated humerus (6.5.4).
    let flagged = |j: &Value, kind: &str| -> Vec<f64> {
        j["rows"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| {
                r["flags"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|f| f["kind"] == kind)
            })
            .map(|r| r["angle_deg"].as_f64().unwrap())
            .collect()
    };
    for (s, d, angles, section) in [
        ("P7", "flexion", vec![172.0], "6.5.3"),
        ("P2", "extension", vec![41.5, 167.0], "6.5.4"),
        ("P3", "extension", vec![164.0], "6.5.4"),
        ("P6", "extension", vec![171.0], "6.5.4"),
    ] {
        let j = mvc_json(s, d, &["--fit", "sarcomere"]);
        assert_eq!(flagged(&j, "noted"), angles, "{s} {d}");
        let rows = j["rows"].as_array().unwrap();
        for (i, r) in rows.iter().enumerate() {
            let noted = r["flags"]
                .as_array()
                .unwrap()
                .iter()
                .find(|f| f["kind"] == "noted");
            if let Some(f) = noted {
                assert!(f["reason"].as_str().unwrap().contains(section), "{f}");
                // Left out of the fit.
                let used = j["fit"]["rows"].as_array().unwrap();
                assert!(!used.iter().any(|u| u.as_u64() == Some(i as u64)));
            }
        }
    }
    // With its two doubted rows set aside, P2 extension is explained by
    // one smooth curve within its SDs: the screen flags no outlier.
    let j = mvc_json("P2", "extension", &["--angle-sd", "1.87deg"]);
    assert!(flagged(&j, "outlier").is_empty(), "{j}");
}

#[test]
fn a_note_flags_its_row_and_keeps_it_out_of_the_fit() {
    let c = common::load("elbow.msk", Some("P1"), None, &[]);
    let text = std::fs::read_to_string(data("p1_flexion.csv")).unwrap();
    let plain = mvc::parse_csv(&text).unwrap();
    // The same rows with a note on the strongest.
    let noted_text = text
        .replace(
            "angle [deg],force [N],force_sd [N]",
            "angle [deg],force [N],force_sd [N],note",
        )
        .lines()
        .map(|l| {
            if l.starts_with('#') || l.ends_with("note") {
                l.to_string()
            } else if l.starts_with("107,") {
                format!("{l},\"doubted, for a reason\"")
            } else {
                format!("{l},")
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let noted = mvc::parse_csv(&noted_text).unwrap();
    assert_eq!(noted[3].note.as_deref(), Some("doubted, for a reason"));
    let mut opts = mvc::Options::new(
        Direction::Flexion,
        Rig {
            d_load: 0.255,
            d_cross_a: 0.2425,
            d_cross_b: mvc::D_CROSS_B,
        },
    );
    opts.fit = Some(mvc::CurveKind::Gaussian);
    let a = mvc::analyse(&c, &plain, &opts).unwrap();
    let b = mvc::analyse(&c, &noted, &opts).unwrap();
    assert!(a.rows[3].flags.is_empty());
    assert_eq!(b.rows[3].flags[0].kind, "noted");
    assert_eq!(b.rows[3].flags[0].reason, "doubted, for a reason");
    // Still reported, with the same force.
    assert_eq!(a.rows[3].force_n, b.rows[3].force_n);
    let (fa, fb) = (a.fit.unwrap(), b.fit.unwrap());
    assert_eq!(fa.rows.len(), plain.len());
    assert!(!fb.rows.contains(&3) && fb.rows.len() == plain.len() - 1);
    assert!(fa.f_max_n != fb.f_max_n);
    // A note is text: a unit on its header is refused.
    let err = mvc::parse_csv("angle [deg],force [N],note [N]\n90,-40,x\n").unwrap_err();
    assert!(err.message().contains("note"), "{}", err.message());
}

#[test]
fn uncertainty_propagates_from_the_force_and_angle_sds() {
    let c = common::load("elbow.msk", Some("P1"), None, &[]);
    let rig = Rig {
        d_load: 0.255,
        d_cross_a: 0.2425,
        d_cross_b: mvc::D_CROSS_B,
    };
    let m = |angle_deg: f64, force: f64, fsd: f64, asd: f64| mvc::Measurement {
        angle: angle_deg.to_radians(),
        force,
        force_sd: Some(fsd),
        angle_sd: Some(asd.to_radians()),
        ..Default::default()
    };
    let opts = mvc::Options::new(Direction::Flexion, rig);
    let run = |d: &[mvc::Measurement]| mvc::analyse(&c, d, &opts).unwrap().rows;
    // Force SD alone: F_ce is linear in the reading.
    let base = run(&[m(89.0, -78.3, 3.10, 0.0)]);
    let up = run(&[m(89.0, -78.3 - 3.10, 0.0, 0.0)]);
    assert!((up[0].force_n - base[0].force_n - base[0].force_sd_n).abs() < 1e-9);
    // Angle SD: first order in the angle (central difference, 0.01 deg).
    for angle in [57.2, 121.0, 153.0] {
        let with = run(&[m(angle, -40.0, 0.0, 1.87)]);
        let a = run(&[m(angle + 0.01, -40.0, 0.0, 0.0)]);
        let b = run(&[m(angle - 0.01, -40.0, 0.0, 0.0)]);
        let slope = (a[0].force_n - b[0].force_n) / 0.02;
        assert!(
            (with[0].force_sd_n / (slope.abs() * 1.87) - 1.0).abs() < 1e-3,
            "{angle}: {} vs {}",
            with[0].force_sd_n,
            slope.abs() * 1.87
        );
        let lslope = (a[0].length_m - b[0].length_m) / 0.02;
        assert!((with[0].length_sd_m / (lslope.abs() * 1.87) - 1.0).abs() < 1e-3);
    }
}

#[test]
fn anatomical_sds_propagate_apart_from_the_measurement_sd() {
    // P1's Table 5.2 SDs from geometry.csv (mm).
    let g = table("geometry.csv")
        .into_iter()
        .find(|r| r[0] == "P1")
        .unwrap();
    let sd = |name: &str| {
        let cols = ["d11", "d12", "x1t", "d21", "d22", "x2t"];
        let k = cols.iter().position(|c| *c == name).unwrap();
        g[3 + 2 * k].clone()
    };
    let rows = |extra: &[&str]| -> Vec<Value> {
        let mut a = vec!["--angle-sd", "1.87deg"];
        a.extend_from_slice(extra);
        mvc_json("P1", "flexion", &a)["rows"]
            .as_array()
            .unwrap()
            .clone()
    };
    let f = |r: &Value, k: &str| r[k].as_f64().unwrap();
    let base = rows(&[]);
    // The tendon length shifts the bulk length one for one and leaves the
    // moment arm alone.
    let x1t = format!("x1t={}mm", sd("x1t"));
    let with_t = rows(&["--param-sd", &x1t]);
    for (a, b) in base.iter().zip(&with_t) {
        assert!((f(b, "length_param_sd_m") - 5.5e-3).abs() < 1e-9, "{b}");
        assert!(f(b, "force_param_sd_n") < 1e-9 * f(b, "force_n"), "{b}");
        // The measurement's SDs are untouched.
        assert_eq!(f(a, "force_sd_n"), f(b, "force_sd_n"));
        assert_eq!(f(a, "length_sd_m"), f(b, "length_sd_m"));
        assert_eq!(f(a, "length_param_sd_m"), 0.0);
    }
    // d11 (3.2 mm) against the model recompiled at d11 +- 3.2 mm.
    let d11 = format!("d11={}mm", sd("d11"));
    let with_d = rows(&["--param-sd", &d11]);
    let up = rows(&["--set", "d11=48.2mm"]);
    let down = rows(&["--set", "d11=41.8mm"]);
    for i in 0..base.len() {
        for (k, sdk) in [
            ("force_n", "force_param_sd_n"),
            ("length_m", "length_param_sd_m"),
        ] {
            let half = (f(&up[i], k) - f(&down[i], k)).abs() / 2.0;
            let got = f(&with_d[i], sdk);
            assert!(
                half > 0.0 && (got / half - 1.0).abs() < 0.01,
                "{k} row {i}: {got} vs {half}"
            );
        }
    }
    // Independent parameters add in quadrature.
    let both = rows(&["--param-sd", &d11, "--param-sd", &x1t]);
    for i in 0..base.len() {
        let want = f(&with_d[i], "length_param_sd_m").hypot(f(&with_t[i], "length_param_sd_m"));
        assert!((f(&both[i], "length_param_sd_m") / want - 1.0).abs() < 1e-9);
    }
    // Unknown names, wrong units and negative SDs are refused.
    let (dl, da) = rig("P1", "flexion");
    for (bad, why) in [
        ("d99=1mm", "no parameter `d99`"),
        ("d11=1kg", "expected a value in m"),
        ("d11=-1mm", "negative"),
        ("d11", "NAME=VALUE"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_msk"))
            .args([
                "mvc",
                data("p1_flexion.csv").to_str().unwrap(),
                "--model",
                "models/elbow.msk",
                "--subject",
                "P1",
                "--direction",
                "flexion",
                "--d-load",
                &dl,
                "--d-cross-a",
                &da,
                &format!("--param-sd={bad}"),
            ])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(why), "{bad}: {err}");
    }
}

#[test]
fn the_fitted_curve_declared_in_the_model_reproduces_the_mvc_moments() {
    // P1 and P2, both muscles, both curves: fit, write the .msk, compile it
    // and evaluate the declared curve through the IR (ce_force times the
    // moment arm at each angle, the input at the fitted maximum). Every
    // row it was fitted to lies within 2 SD (force-plate and 1.87 deg
    // angle SD, thesis 6.4) and chi^2 is below its 99th percentile.
    let dir = std::env::temp_dir().join(format!("msk_mvc_fit_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for s in ["P1", "P2"] {
        for (d, muscle, input) in [
            ("flexion", "biceps", "F_ce1"),
            ("extension", "triceps", "F_ce2"),
        ] {
            for curve in ["gaussian", "sarcomere"] {
                let out = dir.join(format!("{s}_{d}_{curve}.msk"));
                let out_s = out.to_str().unwrap().to_string();
                let j = mvc_json(
                    s,
                    d,
                    &["--fit", curve, "--angle-sd", "1.87deg", "--write", &out_s],
                );
                let fit = &j["fit"];
                let fmax = fit["f_max_n"].as_f64().unwrap();
                let text = std::fs::read_to_string(&out).unwrap();
                assert!(
                    text.contains(&format!("force_length {curve}(optimal = ")),
                    "{text}"
                );
                let c = match msk::compile::compile_path(
                    &out,
                    &msk::compile::Options {
                        subject: Some(s.into()),
                        ..Default::default()
                    },
                ) {
                    Ok(c) => c,
                    Err(e) => panic!("{}", e.render()),
                };
                let dirn = mvc::Direction::parse(d).unwrap();
                let g = Geometry::new(&c, Some(muscle), None, dirn, 1.5).unwrap();
                let iu = c.model.input_index(input).unwrap();
                let used: Vec<usize> = fit["rows"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap() as usize)
                    .collect();
                let rows = j["rows"].as_array().unwrap();
                // Every unflagged row (P2 extension: 5 of 7, the two the
                // thesis doubts are noted).
                let clean = rows
                    .iter()
                    .filter(|r| r["flags"].as_array().unwrap().is_empty())
                    .count();
                assert!(used.len() == clean && used.len() >= 5, "{s} {d}: {used:?}");
                let mut chi2 = 0.0;
                for &i in &used {
                    let r = &rows[i];
                    let q = r["angle_deg"].as_f64().unwrap().to_radians();
                    let f = g
                        .quantity_at(&format!("{muscle}.ce_force"), q, &[(iu, fmax)])
                        .unwrap();
                    let (arm, _) = g.at(q);
                    let moment = f * arm.abs();
                    let sd = r["force_sd_n"].as_f64().unwrap() * arm.abs();
                    let z = (moment - r["moment_nm"].as_f64().unwrap()) / sd;
                    assert!(z.abs() <= 2.0, "{s} {d} {curve} at {q}: z = {z}");
                    chi2 += z * z;
                }
                assert!(
                    chi2 <= mvc::chi2_quantile_99(used.len() - 3),
                    "{s} {d} {curve}: chi2 {chi2}"
                );
                // The IR agrees with the fitter's own curve (the declaration
                // rounds lengths to 0.01 mm).
                let own = fit["chi2"].as_f64().unwrap();
                assert!((chi2 - own).abs() < 0.01 * (1.0 + own), "{chi2} vs {own}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn csv_and_text_and_plot_outputs() {
    let (dl, da) = rig("P2", "flexion");
    let file = data("p2_flexion.csv");
    let svg = std::env::temp_dir().join(format!("msk_mvc_{}.svg", std::process::id()));
    let base = [
        "mvc",
        file.to_str().unwrap(),
        "--model",
        "models/elbow.msk",
        "--subject",
        "P2",
        "--direction",
        "flexion",
        "--d-load",
        &dl,
        "--d-cross-a",
        &da,
    ];
    let csv = msk(&[&base[..], &["--csv"]].concat());
    let mut lines = csv.lines();
    assert!(lines.next().unwrap().starts_with("angle [deg],length [m]"));
    assert_eq!(lines.count(), 6);
    let text = msk(&[
        &base[..],
        &["--fit", "gaussian", "--plot", svg.to_str().unwrap()],
    ]
    .concat());
    assert!(text.contains("fitted gaussian curve"), "{text}");
    let s = std::fs::read_to_string(&svg).unwrap();
    let _ = std::fs::remove_file(&svg);
    assert!(s.contains("normalised CE force") && s.contains("<svg"));
}

// ------------------------------------------------------------------ FES

/// The thesis's chapter 7 row for a subject (tests/data/mvc/fes.csv).
fn fes_row(subject: &str) -> Vec<String> {
    table("fes.csv")
        .into_iter()
        .find(|r| r[0] == subject)
        .expect("fes row")
}

fn fes_json(subject: &str, extra: &[&str]) -> Value {
    let r = fes_row(subject);
    let exp = format!("fes_{}", subject.to_lowercase());
    let v = |i: usize, u: &str| format!("{}{u}", r[i]);
    let (ia, f, fsd, dl, da) = (v(3, "deg"), v(4, "N"), v(5, "N"), v(8, "mm"), v(9, "mm"));
    let (st, stsd, an, ansd) = (v(10, "deg"), v(11, "deg"), v(12, "deg"), v(13, "deg"));
    let iso_force = format!("--iso-force={f}");
    let mut args = vec![
        "fes",
        "--model",
        "models/elbow.msk",
        "--subject",
        subject,
        "--experiment",
        &exp,
        "--iso-angle",
        &ia,
        &iso_force,
        "--iso-force-sd",
        &fsd,
        "--d-load",
        &dl,
        "--d-cross-a",
        &da,
        "--measured-start",
        &st,
        "--measured-start-sd",
        &stsd,
        "--measured-angle",
        &an,
        "--measured-angle-sd",
        &ansd,
        "--json",
    ];
    args.extend_from_slice(extra);
    serde_json::from_str(&msk(&args)).expect("one JSON object")
}

#[test]
fn fes_steady_angles_for_p1_and_p3() {
    for s in ["P1", "P3"] {
        let row = fes_row(s);
        let num = |i: usize| row[i].parse::<f64>().unwrap();
        let j = fes_json(s, &[]);
        // Posture and mass of the experiment (7.3.4, Table 7.3).
        assert!((j["alpha_deg"].as_f64().unwrap() - num(14)).abs() < 1e-9);
        assert!((j["m_arm_kg"].as_f64().unwrap() - num(1)).abs() < 1e-12);
        assert!((j["start_deg"].as_f64().unwrap() - num(10)).abs() < 1e-9);
        // Table 7.4: the hand force of Eqn 6.8 is reproduced; the CE force
        // by Eqn 6.10 with the model's moment arm is reported beside the
        // table's (which the thesis's own equations do not give).
        let iso = &j["isometric"];
        assert!((iso["load_n"].as_f64().unwrap() / num(6) - 1.0).abs() < 0.01);
        assert!(iso["force_n"].as_f64().unwrap() > num(7));
        assert_eq!(j["experiment_force_n"].as_f64().unwrap(), num(7));
        // Table 7.5 is shown beside the predictions.
        assert!((j["measured_steady_deg"][0].as_f64().unwrap() - num(12)).abs() < 1e-9);
        assert!((j["measured_start_deg"][0].as_f64().unwrap() - num(10)).abs() < 1e-9);
        // The prediction from the isometric force (the experiment's step)
        // is an equilibrium of the model: at its steady angle the torques
        // of gravity, both muscles and the joint cancel.
        let preds = j["predictions"].as_array().unwrap();
        let p = &preds[1];
        assert_eq!(p["scale"].as_f64().unwrap(), 1.0);
        assert!(p["settled"].as_bool().unwrap());
        let exp = format!("fes_{}", s.to_lowercase());
        let csv = msk(&[
            "simulate",
            "models/elbow.msk",
            "--subject",
            s,
            "--experiment",
            &exp,
            "--dt",
            "1s",
            "--outputs",
            "theta,gravity.torque,biceps.torque,triceps.torque,elbow.limit_torque,elbow.damping_torque",
        ]);
        let last: Vec<f64> = csv
            .lines()
            .last()
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        assert!((last[1].to_degrees() - p["steady_deg"].as_f64().unwrap()).abs() < 1e-6);
        let sum: f64 = last[2..].iter().sum();
        let biggest = last[2..].iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(
            biggest > 0.5 && sum.abs() < 1e-3 * biggest,
            "{s}: torque sum {sum} at {last:?}"
        );
        // More force flexes further (theta decreases), and the scale fitted
        // to the measured angle reaches it.
        assert!(p["steady_deg"].as_f64().unwrap() < preds[0]["steady_deg"].as_f64().unwrap());
        let fit = &j["fit_steady"];
        assert!((fit["steady_deg"].as_f64().unwrap() - num(12)).abs() < 0.05);
        let (lo, hi) = (
            fit["ci95"][0].as_f64().unwrap(),
            fit["ci95"][1].as_f64().unwrap(),
        );
        let sc = fit["scale"].as_f64().unwrap();
        assert!(lo < sc && sc < hi && sc < 1.0, "{fit}");
    }
}

#[test]
fn fes_shows_the_thesis_simulated_angles_beside_msk_and_why_they_differ() {
    // fes.csv carries the thesis's own simulated steady angles (Figs
    // 7.8-7.9): P1 7.15 deg with the Table 7.4 force and 97.9 deg with its
    // scale 0.066; P3 115 deg with 0.12 (its expected angle is not printed).
    for (s, want) in [
        ("P1", vec![(1.0, 7.15), (0.066, 97.9)]),
        ("P3", vec![(0.12, 115.0)]),
    ] {
        let r = fes_row(s);
        let scale: f64 = r[15].parse().unwrap();
        let mut got = Vec::new();
        for (sc, col) in [(1.0, 16), (scale, 17)] {
            if !r[col].is_empty() {
                got.push((sc, r[col].parse::<f64>().unwrap()));
            }
        }
        assert_eq!(got, want, "{s}");
        let flags: Vec<String> = got
            .iter()
            .flat_map(|(sc, a)| ["--thesis-sim".to_string(), format!("{sc}={a}deg")])
            .collect();
        let flags: Vec<&str> = flags.iter().map(String::as_str).collect();
        let j = fes_json(s, &flags);
        let t = j["thesis_simulated"].as_array().unwrap();
        assert_eq!(t.len(), got.len());
        for (row, (sc, a)) in t.iter().zip(&got) {
            assert!((row["thesis_deg"].as_f64().unwrap() - a).abs() < 1e-9);
            assert_eq!(row["scale"].as_f64().unwrap(), *sc);
            // msk's own prediction at that scale, not the thesis's.
            let msk_deg = row["msk_deg"].as_f64().unwrap();
            let same = j["predictions"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["scale"].as_f64().unwrap() == *sc);
            if let Some(p) = same {
                assert!((p["steady_deg"].as_f64().unwrap() - msk_deg).abs() < 1e-9);
            }
            assert!((msk_deg - a).abs() > 1.0, "{s} {sc}: msk {msk_deg}");
        }
        let text = {
            let mut a: Vec<&str> = vec!["fes", "--model", "models/elbow.msk", "--subject", s];
            let e = format!("fes_{}", s.to_lowercase());
            a.extend(["--experiment", &e]);
            a.extend(&flags);
            msk(&a)
        };
        assert!(
            text.contains("the thesis's simulation") && text.contains("static balance"),
            "{text}"
        );
        // Why they differ is not the inertia (the experiments take J from
        // Eqn 5.4, Table 7.3 prints others) nor the reading time: the
        // settled angle moves by < 0.1 deg with a 47 % longer forearm
        // cylinder (J about doubled) or at 8 s instead of 10 s.
        let steady = |j: &Value| -> Vec<f64> {
            j["thesis_simulated"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| t["msk_deg"].as_f64().unwrap())
                .collect()
        };
        let base = steady(&j);
        let l_arm: f64 = if s == "P1" { 340.0 } else { 380.0 };
        let longer = format!("l_arm={}mm", l_arm * 1.47);
        let mut with_j = flags.clone();
        with_j.extend(["--set", &longer]);
        let mut at_8 = flags.clone();
        at_8.extend(["--t-end", "8s"]);
        let jj = fes_json(s, &with_j);
        // The longer cylinder does change the dynamics: the step is slower.
        let t90 = |j: &Value| j["predictions"][1]["t90_s"].as_f64().unwrap();
        assert!(
            t90(&jj) > 1.1 * t90(&j),
            "{s}: t90 {} vs {}",
            t90(&jj),
            t90(&j)
        );
        for other in [steady(&jj), steady(&fes_json(s, &at_8))] {
            for (a, b) in base.iter().zip(&other) {
                assert!((a - b).abs() < 0.1, "{s}: {a} vs {b}");
            }
        }
    }
}

/// Deterministic standard normal deviates.
fn normals(seed: u64, n: usize) -> Vec<f64> {
    let mut noise = common::Noise::from_state(seed);
    (0..n).map(|_| noise.gauss()).collect()
}

#[test]
fn fes_force_scale_is_recovered_from_a_noisy_trajectory() {
    // Trajectories simulated with a known scale, plus 0.5 deg of noise;
    // the fit must put the true scale inside its 95 % interval, and the
    // interval must be tight enough to tell the thesis's factors apart.
    for (s, truth, seed) in [("P1", 0.066, 7u64), ("P3", 0.12, 11u64)] {
        let exp = format!("fes_{}", s.to_lowercase());
        let set = format!("fes_scale={truth}");
        let csv = msk(&[
            "simulate",
            "models/elbow.msk",
            "--subject",
            s,
            "--experiment",
            &exp,
            "--set",
            &set,
            "--dt",
            "50ms",
            "--outputs",
            "theta",
        ]);
        let rows: Vec<(f64, f64)> = csv
            .lines()
            .skip(1)
            .map(|l| {
                let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                (v[0], v[1])
            })
            .collect();
        let noise = normals(seed, rows.len());
        let mut text = String::from("time [s],theta [deg]\n");
        for ((t, th), e) in rows.iter().zip(noise) {
            text.push_str(&format!("{t},{}\n", th.to_degrees() + 0.5 * e));
        }
        let path = std::env::temp_dir().join(format!("msk_fes_{s}_{}.csv", std::process::id()));
        std::fs::write(&path, text).unwrap();
        let j = fes_json(s, &["--data", path.to_str().unwrap()]);
        let _ = std::fs::remove_file(&path);
        let f = &j["fit_trajectory"];
        let sc = f["scale"].as_f64().unwrap();
        let (lo, hi) = (
            f["ci95"][0].as_f64().unwrap(),
            f["ci95"][1].as_f64().unwrap(),
        );
        assert!(
            lo <= truth && truth <= hi,
            "{s}: {truth} not in [{lo}, {hi}] (fit {sc})"
        );
        assert!(hi - lo < 0.2 * truth, "{s}: interval [{lo}, {hi}] too wide");
        let rmse = f["rmse_deg"].as_f64().unwrap();
        assert!(
            (rmse - 0.5).abs() < 0.1,
            "{s}: residual {rmse} deg for 0.5 deg noise"
        );
    }
}

#[test]
fn a_curve_the_rows_cannot_determine_is_said_to_be_undetermined() {
    // P1's biceps lengths bracket the optimum: every parameter has an
    // interval. P7's lie on the ascending limb only (after its 172 deg row
    // is flagged), so the sarcomere curve's optimum and width trade off.
    let p1 = mvc_json("P1", "flexion", &["--fit", "sarcomere"]);
    assert_eq!(p1["fit"]["determined"], true, "{}", p1["fit"]);
    let sd = p1["fit"]["optimal_sd_m"].as_f64().unwrap();
    assert!(sd > 0.0 && sd < 0.02, "P1 optimum sd {sd} m");
    let p7 = mvc_json("P7", "flexion", &["--fit", "sarcomere"]);
    assert_eq!(p7["fit"]["determined"], false, "{}", p7["fit"]);
    let (dl, da) = rig("P7", "flexion");
    let text = msk(&[
        "mvc",
        data("p7_flexion.csv").to_str().unwrap(),
        "--model",
        "models/elbow.msk",
        "--subject",
        "P7",
        "--direction",
        "flexion",
        "--d-load",
        &dl,
        "--d-cross-a",
        &da,
        "--fit",
        "sarcomere",
    ]);
    assert!(text.contains("(not determined)"), "{text}");
}

#[test]
fn a_fit_whose_optimum_lies_beyond_the_data_is_undetermined() {
    // P2 extension with every row (the note column dropped, so the two
    // rows the thesis doubts count): the sarcomere optimum lands near
    // 500 mm for lengths of 131-241 mm with a small formal SD; the rows sit
    // on the ascending limb, below 90 % of the peak.
    let text = std::fs::read_to_string(data("p2_extension.csv")).unwrap();
    let no_notes: String = text
        .lines()
        .map(|l| {
            if l.starts_with('#') {
                l.to_string()
            } else {
                l.splitn(4, ',').take(3).collect::<Vec<_>>().join(",")
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let path = std::env::temp_dir().join(format!("msk_mvc_p2e_{}.csv", std::process::id()));
    std::fs::write(&path, no_notes).unwrap();
    let (dl, da) = rig("P2", "extension");
    let args = |extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = [
            "mvc",
            path.to_str().unwrap(),
            "--model",
            "models/elbow.msk",
            "--subject",
            "P2",
            "--direction",
            "extension",
            "--d-load",
            &dl,
            "--d-cross-a",
            &da,
            "--angle-sd",
            "1.87deg",
            "--fit",
            "sarcomere",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let run = |extra: &[&str]| {
        let a = args(extra);
        msk(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let j: Value = serde_json::from_str(&run(&["--json"])).unwrap();
    let text = run(&[]);
    let _ = std::fs::remove_file(&path);
    let f = &j["fit"];
    assert_eq!(f["rows"].as_array().unwrap().len(), 6, "{f}");
    let lengths: Vec<f64> = j["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["length_m"].as_f64().unwrap())
        .collect();
    let max_len = lengths.iter().copied().fold(0.0, f64::max);
    let opt = f["optimal_m"].as_f64().unwrap();
    let sd = f["optimal_sd_m"].as_f64().unwrap();
    assert!(
        opt > max_len + 0.2,
        "optimum {opt} m, rows up to {max_len} m"
    );
    // The formal SD alone would call it determined...
    assert!(sd > 0.0 && sd < opt, "sd {sd}");
    // ... but the rows do not reach the peak.
    assert!(f["peak_reached"].as_f64().unwrap() < mvc::PEAK_SEEN, "{f}");
    assert_eq!(f["determined"], false, "{f}");
    assert!(
        text.contains("(not determined)") && text.contains("of its peak"),
        "{text}"
    );
    // With the doubted rows noted, the five others bracket the optimum.
    let j = mvc_json(
        "P2",
        "extension",
        &["--angle-sd", "1.87deg", "--fit", "sarcomere"],
    );
    assert_eq!(j["fit"]["determined"], true, "{}", j["fit"]);
    assert!(j["fit"]["peak_reached"].as_f64().unwrap() >= mvc::PEAK_SEEN);
    // A Gaussian through exact points on one limb only: small formal SDs,
    // yet the peak is an extrapolation of the curve's assumed shape.
    let pts: Vec<(f64, f64, f64)> = (0..8)
        .map(|k| {
            let x = 0.10 + 0.01 * k as f64;
            (x, 500.0 * (-((x - 0.3_f64) / 0.1).powi(2)).exp(), 1.0)
        })
        .collect();
    let fit = mvc::fit_curve(mvc::CurveKind::Gaussian, &pts).unwrap();
    assert!((fit.optimal_m - 0.3).abs() < 1e-3, "{fit:?}");
    // Every formal SD below its value (the old criterion) ...
    assert!(
        fit.f_max_sd_n < fit.f_max_n
            && fit.optimal_sd_m < fit.optimal_m
            && fit.width_sd_m < fit.width_m,
        "{fit:?}"
    );
    assert!(!fit.determined, "{fit:?}");
}
