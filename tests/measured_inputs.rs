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

#[test]
fn a_measured_input_file_drives_an_fmu_as_the_same_held_value_would() {
    let dir = tempfile::tempdir().unwrap();
    let m = model(dir.path());
    let fmu = dir.path().join("driven.fmu").display().to_string();
    let b = msk(&["build", &m, "-o", &fmu]);
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    // 20 mN m from the file, every row the same, against the input's start
    // value set to the same torque: the host holds both over every step.
    let mut csv = String::from("time [s],tau [mN m]\n");
    for k in 0..=20 {
        csv.push_str(&format!("{},20\n", k as f64 * 0.1));
    }
    let file = dir.path().join("tau.csv");
    std::fs::write(&file, csv).unwrap();
    let f = file.display().to_string();
    let common = ["--t-end", "2", "--dt", "0.05"];
    let mut by_file = vec!["run", &fmu, "--inputs", &f];
    by_file.extend(common);
    let mut by_set = vec!["run", &fmu, "--set", "tau=0.02"];
    by_set.extend(common);
    let (a, b) = (msk(&by_file), msk(&by_set));
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    assert!(b.status.success(), "{}", String::from_utf8_lossy(&b.stderr));
    let (ra, rb) = (
        rows(&String::from_utf8_lossy(&a.stdout)),
        rows(&String::from_utf8_lossy(&b.stdout)),
    );
    assert!(ra.len() > 40, "{} rows", ra.len());
    assert_eq!(ra.len(), rb.len());
    for (x, y) in ra.iter().zip(&rb) {
        for (u, v) in x.iter().zip(y) {
            assert!((u - v).abs() < 1e-9, "{x:?} vs {y:?}");
        }
    }
    // The torque acts: without it the swing differs.
    let mut free = vec!["run", &fmu];
    free.extend(common);
    let rf = rows(&String::from_utf8_lossy(&msk(&free).stdout));
    let apart = ra
        .iter()
        .zip(&rf)
        .map(|(x, y)| (x[1] - y[1]).abs())
        .fold(0.0, f64::max);
    assert!(apart > 1e-3, "the file's torque did not act: {apart}");
    // A column that is no input of the FMU is an error naming it.
    std::fs::write(&file, "time,torque\n0,0\n2,1\n").unwrap();
    let o = msk(&by_file);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("torque"), "{err}");
}
