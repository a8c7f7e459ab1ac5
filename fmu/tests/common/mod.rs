//! Helpers of the FMU runtime tests: the cdylib cargo built for this test
//! run, and FMUs of the bundled models.
#![allow(dead_code)]

use msk::compile::{Compiled, Options, compile_path};
use std::path::{Path, PathBuf};

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// The runtime cdylib cargo built for this test run: target/<profile>/deps,
/// next to the test executable (cargo copies it up to target/<profile>
/// only for `cargo build`), whatever CARGO_TARGET_DIR is.
pub fn runtime() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let p = exe
        .parent()
        .expect("target/<profile>/deps")
        .join("libmsk_fmu.so");
    assert!(
        p.is_file(),
        "the runtime cdylib {} was not built",
        p.display()
    );
    p
}

pub fn compile(model: &str, subject: Option<&str>, experiment: Option<&str>) -> Compiled {
    let opts = Options {
        subject: subject.map(String::from),
        experiment: experiment.map(String::from),
        sets: vec![],
    };
    match compile_path(&root().join("models").join(model), &opts) {
        Ok(c) => c,
        Err(e) => panic!("{}", e.render()),
    }
}

/// A fresh directory under the system temp dir.
pub fn tempdir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

/// Builds models/<model> into <dir>/<stem>.fmu with the runtime of this build.
pub fn build(dir: &Path, model: &str, subject: Option<&str>, experiment: Option<&str>) -> PathBuf {
    let c = compile(model, subject, experiment);
    let stem = model.trim_end_matches(".msk");
    let out = dir.join(format!(
        "{stem}{}.fmu",
        subject.map(|s| format!("_{s}")).unwrap_or_default()
    ));
    msk::fmi::package::build(&c.model, &runtime(), &out).expect("build fmu");
    out
}

pub const MODELS: [&str; 5] = [
    "pendulum.msk",
    "double_pendulum.msk",
    "elbow.msk",
    "hill_modified.msk",
    "hill_classical.msk",
];

/// The Python of the repository's venv with fmpy: MSK_PYTHON (set by
/// .ci/test), or .venv/bin/python. The tests that need it are ignored by
/// default (`#[ignore = "needs fmpy"]`); run with `--include-ignored`, they
/// fail when it is missing.
pub fn python() -> PathBuf {
    let p = std::env::var_os("MSK_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join(".venv/bin/python"));
    assert!(
        p.is_file(),
        "no Python at {} (set MSK_PYTHON, or run .ci/setup to make .venv)",
        p.display()
    );
    p
}
