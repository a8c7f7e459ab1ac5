//! `msk demo`'s fit and diagnose steps on the bundled example data.

use std::process::Command;

#[test]
fn demo_fits_and_diagnoses_the_example_data() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(["demo", "-o"])
        .arg(dir.path())
        .output()
        .expect("msk runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fit = stdout
        .lines()
        .find(|l| l.contains("] fit:"))
        .expect("a fit step");
    assert!(fit.contains("7 parameters from 6 trials"), "{fit}");
    let diag = stdout
        .lines()
        .find(|l| l.contains("] diagnose:"))
        .expect("a diagnose step");
    assert!(diag.contains("coulomb_friction"), "{diag}");
    let md = std::fs::read_to_string(dir.path().join("index.md")).unwrap();
    assert!(md.contains("Fit to example data") && md.contains("95 % interval"));
    assert!(
        md.contains("friction mu_elbow"),
        "the added construct is shown"
    );
    for f in ["plots/fit.svg", "plots/error_surface.svg"] {
        let svg = std::fs::read_to_string(dir.path().join(f)).unwrap();
        assert!(svg.contains("<svg"), "{f}");
    }
    let aug = dir.path().join("elbow_augmented.msk");
    let check = Command::new(env!("CARGO_BIN_EXE_msk"))
        .arg("check")
        .arg(&aug)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
}
