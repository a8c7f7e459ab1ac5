//! No output of a command may destroy its own inputs, and no file is
//! written that the user did not name: each case is refused before any
//! work, with a message naming the flag, and the input is left as it was.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Copies a repository file into `dir`.
fn copy(dir: &Path, rel: &str) -> PathBuf {
    let to = dir.join(Path::new(rel).file_name().unwrap());
    std::fs::copy(repo(rel), &to).unwrap();
    to
}

/// Runs msk in `cwd`, expecting a refusal (status 1, no panic) whose
/// message contains `says`; returns stderr.
#[track_caller]
fn refused(cwd: &Path, args: &[&str], says: &str) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "msk {args:?}:\n{err}");
    assert!(err.contains(says), "msk {args:?}:\n{err}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

/// Asserts that `f` still holds the repository file `rel`.
#[track_caller]
fn intact(f: &Path, rel: &str) {
    assert_eq!(std::fs::read(f).unwrap(), std::fs::read(repo(rel)).unwrap());
}

#[test]
fn simulate_and_build_refuse_to_write_over_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    copy(d, "models/pendulum.msk");
    for cmd in ["simulate", "build"] {
        let err = refused(
            d,
            &[cmd, "pendulum.msk", "-o", "./pendulum.msk"],
            "is an input of the command",
        );
        assert!(err.contains("-o ./pendulum.msk"), "{err}");
        intact(&d.join("pendulum.msk"), "models/pendulum.msk");
    }
    // Through a link the file is the same.
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink("pendulum.msk", d.join("link.msk")).unwrap();
        refused(
            d,
            &["simulate", "pendulum.msk", "-o", "link.msk"],
            "is an input",
        );
        intact(&d.join("pendulum.msk"), "models/pendulum.msk");
    }
}

#[test]
fn run_refuses_to_write_over_the_fmu() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Any existing file stands for the FMU: the refusal comes before it is opened.
    std::fs::write(d.join("e.fmu"), b"PK").unwrap();
    refused(d, &["run", "e.fmu", "-o", "e.fmu"], "is an input");
    assert_eq!(std::fs::read(d.join("e.fmu")).unwrap(), b"PK");
}

#[test]
fn diagnose_and_fit_refuse_to_write_over_the_data_or_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    copy(d, "models/elbow.msk");
    let data = "models/data/elbow_P2_exp2.csv";
    copy(d, data);
    let base = [
        "elbow.msk",
        "--subject",
        "P2",
        "--data",
        "elbow_P2_exp2.csv@exp2",
    ];
    let with = |cmd: &str, extra: &[&str]| {
        let mut v = vec![cmd.to_string()];
        v.extend(base.iter().chain(extra).map(|s| s.to_string()));
        v
    };
    for (cmd, extra) in [
        ("diagnose", &["-o", "elbow_P2_exp2.csv"][..]),
        ("diagnose", &["-o", "elbow.msk"][..]),
        ("fit", &["--plot", "elbow_P2_exp2.csv"][..]),
    ] {
        let args = with(cmd, extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        // (--plot is checked for its .svg extension first: either refusal will do.)
        let out = Command::new(env!("CARGO_BIN_EXE_msk"))
            .current_dir(d)
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        intact(&d.join("elbow_P2_exp2.csv"), data);
        intact(&d.join("elbow.msk"), "models/elbow.msk");
    }
    // A trials file's data are inputs too.
    std::fs::copy(d.join("elbow_P2_exp2.csv"), d.join("trial.svg")).unwrap();
    std::fs::write(
        d.join("t.toml"),
        "[[trial]]\ndata = \"trial.svg\"\nexperiment = \"exp2\"\n",
    )
    .unwrap();
    refused(
        d,
        &[
            "fit",
            "elbow.msk",
            "--subject",
            "P2",
            "--trials",
            "t.toml",
            "--plot",
            "trial.svg",
        ],
        "is an input",
    );
}

#[test]
fn fit_surface_without_plot_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    copy(d, "models/elbow.msk");
    copy(d, "models/data/elbow_P2_exp2.csv");
    refused(
        d,
        &[
            "fit",
            "elbow.msk",
            "--subject",
            "P2",
            "--data",
            "elbow_P2_exp2.csv@exp2",
            "--surface",
            "k_m1,k_m2",
        ],
        "needs --plot",
    );
    assert!(!d.join("error_surface.svg").exists());
    // Nor may the plot and the surface be one file.
    refused(
        d,
        &[
            "fit",
            "elbow.msk",
            "--subject",
            "P2",
            "--data",
            "elbow_P2_exp2.csv@exp2",
            "--surface",
            "k_m1,k_m2",
            "--plot",
            "error_surface.svg",
        ],
        "the same file as --plot",
    );
}

#[test]
fn mvc_refuses_to_write_over_its_data_or_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let data = "tests/data/mvc/p2_flexion.csv";
    copy(d, data);
    copy(d, "models/elbow.msk");
    let rig = [
        "--subject",
        "P2",
        "--direction",
        "flexion",
        "--d-load",
        "255mm",
        "--d-cross-a",
        "300mm",
        "--fit",
        "gaussian",
    ];
    for extra in [
        ["--write", "p2_flexion.csv"],
        ["--plot", "p2_flexion.csv"],
        ["--write", "elbow.msk"],
    ] {
        let mut args = vec!["mvc", "p2_flexion.csv", "--model", "elbow.msk"];
        args.extend(rig);
        args.extend(extra);
        refused(d, &args, "is an input");
        intact(&d.join("p2_flexion.csv"), data);
        intact(&d.join("elbow.msk"), "models/elbow.msk");
    }
}

#[test]
fn demo_refuses_a_folder_of_user_files() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("index.md"), "my notes").unwrap();
    refused(d, &["demo", "-o", "."], "not empty");
    assert_eq!(
        std::fs::read_to_string(d.join("index.md")).unwrap(),
        "my notes"
    );
    assert_eq!(std::fs::read_dir(d).unwrap().count(), 1);
}
