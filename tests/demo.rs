//! `msk demo`: the report folder it writes on the bundled elbow.

use std::path::Path;
use std::process::Command;

const RUNS: [&str; 9] = [
    "exp1", "exp1_1kg", "exp1_2kg", "exp2", "exp2_1kg", "exp2_2kg", "exp3", "exp3_1kg", "exp3_2kg",
];
const PLOTS: [&str; 4] = ["exp1_theta", "exp2_theta", "exp3_theta", "exp3_forces"];

fn demo(out: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(["demo", "-o"])
        .arg(out)
        .output()
        .expect("msk runs")
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The number of points of the longest `<polyline>` (or `<path>`) in an SVG.
fn longest_curve(svg: &str) -> usize {
    let mut best = 0;
    for tag in svg
        .split('<')
        .filter(|t| t.starts_with("polyline") || t.starts_with("path"))
    {
        let attr = if tag.starts_with("polyline") {
            "points=\""
        } else {
            "d=\""
        };
        if let Some(i) = tag.find(attr) {
            let rest = &tag[i + attr.len()..];
            let body = &rest[..rest.find('"').unwrap_or(rest.len())];
            let n = if tag.starts_with("polyline") {
                body.split_whitespace().count()
            } else {
                body.matches(|c: char| c.is_ascii_alphabetic()).count()
            };
            best = best.max(n);
        }
    }
    best
}

#[test]
fn demo_writes_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let o = demo(&out);
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "msk demo failed\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );

    // One line per step, then the report's path.
    for step in [
        "check:",
        "ode:",
        "simulate:",
        "fmu:",
        "ident:",
        "fit:",
        "diagnose:",
        "mvc:",
    ] {
        assert!(
            stdout
                .lines()
                .any(|l| l.contains(step) && !l.contains("FAILED")),
            "{step} missing in\n{stdout}"
        );
    }
    let last = stdout.lines().last().unwrap_or("");
    assert!(
        last.starts_with("report: ") && last.contains("index.html"),
        "{stdout}"
    );

    let md = read(&out.join("index.md"));
    let html = read(&out.join("index.html"));
    for doc in [&md, &html] {
        // Every subject was checked; the P1 inertia disagreement is shown.
        for s in ["P1", "P2", "P3", "P4"] {
            assert!(doc.contains(s), "subject {s} missing");
        }
        assert!(
            doc.contains("0.0279") && doc.contains("0.0357") && doc.contains("J_table"),
            "P1 inertia warning missing"
        );
        assert!(doc.contains("redundant data disagree"));
        // The generated ODE of P2.
        assert!(
            doc.contains("subject P2") && doc.contains("theta_dot' = "),
            "ODE missing"
        );
        // Every run of the protocol.
        for r in RUNS {
            assert!(doc.contains(r), "run {r} missing");
            assert!(doc.contains(&format!("sim/{r}.csv")), "CSV of {r} missing");
        }
    }
    // The HTML is self-contained: the plots are inlined, no image is loaded.
    // Every plot of the report (simulation, fit, MVC, FES) is inlined once.
    let plots: Vec<String> = std::fs::read_dir(out.join("plots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(plots.len() > PLOTS.len(), "{plots:?}");
    assert_eq!(html.matches("<svg").count(), plots.len());
    for p in &plots {
        assert!(md.contains(&format!("](plots/{p})")), "{p} not linked");
    }
    assert!(!html.contains("<img"));
    for p in PLOTS {
        assert!(
            md.contains(&format!("](plots/{p}.svg)")),
            "{p} not linked from index.md"
        );
    }

    for r in RUNS {
        let csv = read(&out.join("sim").join(format!("{r}.csv")));
        let mut lines = csv.lines();
        let header = lines.next().unwrap();
        assert!(header.starts_with("time,theta,"), "{r}: {header}");
        assert!(header.contains("biceps.force") && header.contains("triceps.force"));
        // 2 s at 200 Hz, both ends included.
        assert_eq!(lines.count(), 401, "{r}");
    }

    for p in PLOTS {
        let svg = read(&out.join("plots").join(format!("{p}.svg")));
        assert!(
            svg.trim_start().starts_with("<svg") || svg.contains("<svg "),
            "{p}: not SVG"
        );
        let n = longest_curve(&svg);
        assert!(n >= 200, "{p}: longest curve has {n} points");
        assert!(svg.contains("<text"), "{p}: no text");
        assert!(svg.contains("time (s)"), "{p}: no x axis label");
        let y = if p.ends_with("forces") {
            "force (N)"
        } else {
            "elbow angle θ (deg)"
        };
        assert!(svg.contains(y), "{p}: no y axis label `{y}`");
        for kg in ["0 kg", "1 kg", "2 kg"] {
            assert!(svg.contains(kg), "{p}: legend entry {kg} missing");
        }
    }
    let forces = read(&out.join("plots/exp3_forces.svg"));
    assert!(forces.contains("biceps force (N)") && forces.contains("triceps force (N)"));
    assert!(read(&out.join("ode-P2.txt")).contains("switches"));
    // The diagnose example: dry friction found, its interval holding the
    // 0.08 N m it was simulated with, the after-RMSE at the 16-start optimum.
    assert!(md.contains("Chosen: coulomb_friction."), "{md}");
    assert!(
        md.contains("the truth 0.08 N m lies inside the interval"),
        "{md}"
    );
    assert!(md.contains("(within 2 %: the global optimum)"), "{md}");
    // The structural identifiability of the protocol.
    assert!(md.contains("Structural identifiability of the thesis protocol"));
    assert!(md.contains("| `k_m1` | unidentifiable | global |"), "{md}");
    let two = read(&out.join("ident-exp2-exp3.json"));
    let v: serde_json::Value = serde_json::from_str(&two).unwrap();
    assert_eq!(v["parameters"]["b_m1"]["verdict"], "global");
}

#[test]
fn demo_reports_an_unwritable_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    let o = demo(&file.join("report"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("cannot create folder"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
