//! `--inputs FILE`: a measured input signal drives `msk simulate` exactly
//! as the same signal written as an expression of time.

use std::path::Path;
use std::process::Command;

fn msk(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(args)
        .output()
        .unwrap()
}

fn rows(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

/// The pendulum with a torque input, ramped by an experiment.
fn model(dir: &Path) -> String {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("models/pendulum.msk"),
    )
    .unwrap()
    .replace(
        "output theta, theta_dot, energy.total",
        "input tau : N m torque on pivot\noutput theta, theta_dot\nexperiment ramp { tau = 0.02 N m * t / 1 s }",
    );
    let p = dir.join("driven.msk");
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

#[test]
fn a_measured_input_file_drives_simulate_as_its_expression_would() {
    let dir = tempfile::tempdir().unwrap();
    let m = model(dir.path());
    // The same ramp, sampled (linear interpolation is exact on it), in mN m.
    let mut csv = String::from("time [s],tau [mN m]\n");
    for k in 0..=20 {
        let t = k as f64 * 0.1;
        csv.push_str(&format!("{t},{}\n", 20.0 * t));
    }
    let file = dir.path().join("tau.csv");
    std::fs::write(&file, csv).unwrap();
    let f = file.display().to_string();
    let common = ["--t-end", "2s", "--dt", "50ms", "--rtol", "1e-10"];
    let mut by_expr = vec!["simulate", &m, "--experiment", "ramp"];
    by_expr.extend(common);
    let mut by_file = vec!["simulate", &m, "--inputs", &f];
    by_file.extend(common);
    let (a, b) = (msk(&by_expr), msk(&by_file));
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let (ra, rb) = (
        rows(&String::from_utf8_lossy(&a.stdout)),
        rows(&String::from_utf8_lossy(&b.stdout)),
    );
    assert_eq!(ra.len(), 41);
    assert_eq!(ra.len(), rb.len());
    let mut moved = 0.0f64;
    for (x, y) in ra.iter().zip(&rb) {
        for (u, v) in x.iter().zip(y) {
            assert!((u - v).abs() < 1e-7, "{x:?} vs {y:?}");
        }
        moved = moved.max((x[1] - 0.75).abs());
    }
    assert!(moved > 0.1, "the pendulum did not move: {moved}");
    // Unbound: no such input, a record too short, a wrong unit.
    for (text, says) in [
        ("time,torque\n0,0\n2,1\n", "not an input"),
        ("time,tau\n0,0\n1,1\n", "the run needs 0 to 2 s"),
        ("time,tau [m]\n0,0\n2,1\n", "not of the input's kind"),
    ] {
        std::fs::write(&file, text).unwrap();
        let o = msk(&by_file);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(says), "{err}");
    }
}
