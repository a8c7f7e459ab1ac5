//! `msk ode` of every bundled model, pinned as snapshot files
//! (tests/snapshots/*.ode; `UPDATE_EXPECT=1 cargo test --test ode_snapshots`
//! rewrites them after an intended change, for review in the diff), and the
//! equations the README quotes found in them.

use expect_test::{ExpectFile, expect_file};
use std::process::Command;

fn ode(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .arg("ode")
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run msk");
    assert!(
        out.status.success(),
        "msk ode {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8")
}

fn check(args: &[&str], snapshot: ExpectFile) -> String {
    let text = ode(args);
    snapshot.assert_eq(&text);
    text
}

#[test]
fn pendulum() {
    check(
        &["models/pendulum.msk"],
        expect_file!["snapshots/pendulum.ode"],
    );
}

#[test]
fn double_pendulum() {
    let text = check(
        &["models/double_pendulum.msk"],
        expect_file!["snapshots/double_pendulum.ode"],
    );
    // README: the corrected coupling term of the mass matrix,
    // L_a m_b b cos(theta_a - theta_b), printed through shared terms.
    for line in [
        "v3 = theta_a - theta_b",
        "v4 = L_a * m_b",
        "v5 = v4 * b",
        "M[0,1] = v5 * cos(v3)",
    ] {
        assert!(text.contains(line), "`{line}` missing:\n{text}");
    }
}

#[test]
fn elbow_default_subject() {
    check(&["models/elbow.msk"], expect_file!["snapshots/elbow.ode"]);
}

#[test]
fn elbow_p1_as_the_readme_shows() {
    let text = check(
        &["models/elbow.msk", "--subject", "P1"],
        expect_file!["snapshots/elbow_P1.ode"],
    );
    // README: the biceps path by the law of cosines.
    assert!(
        text.contains("v4 = sqrt(d12^2 + d11^2 - 2 * v3 * cos(theta))"),
        "{text}"
    );
}

#[test]
fn elbow_exp3_with_a_load() {
    check(
        &["models/elbow.msk", "--experiment", "exp3_2kg"],
        expect_file!["snapshots/elbow_exp3_2kg.ode"],
    );
}

#[test]
fn hill_modified() {
    check(
        &["models/hill_modified.msk"],
        expect_file!["snapshots/hill_modified.ode"],
    );
}

#[test]
fn hill_classical() {
    check(
        &["models/hill_classical.msk"],
        expect_file!["snapshots/hill_classical.ode"],
    );
}

#[test]
fn real_pendule_pi() {
    check(
        &["models/real/pendule_pi.msk"],
        expect_file!["snapshots/pendule_pi.ode"],
    );
}

#[test]
fn real_rotary_pendulum() {
    check(
        &["models/real/rotary_pendulum.msk"],
        expect_file!["snapshots/rotary_pendulum.ode"],
    );
}
