//! The elbow's FMU is small enough to ship: the runtime in `binaries/` has
//! no debug info (the release profile strips msk-fmu), and `msk build`
//! reports the size it wrote.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The runtime cdylib of this build (cargo test --workspace builds it).
fn runtime() -> PathBuf {
    let dir = Path::new(env!("CARGO_BIN_EXE_msk")).parent().unwrap();
    [dir.join("libmsk_fmu.so"), dir.join("deps/libmsk_fmu.so")]
        .into_iter()
        .find(|p| p.is_file())
        .expect("the FMU runtime was not built: run the tests of the whole workspace")
}

#[test]
fn elbow_fmu_is_under_2_mb_and_its_size_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = dir.path().join("elbow.fmu");
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/elbow.msk");
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .env("MSK_FMU_RUNTIME", runtime())
        .arg("build")
        .arg(&model)
        .arg("-o")
        .arg(&fmu)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let bytes = std::fs::metadata(&fmu).unwrap().len();
    assert!(bytes < 2_000_000, "elbow FMU is {bytes} bytes");
    // The message gives the size as msk::fmi::package::human_size writes it.
    let shown = msk::fmi::package::human_size(bytes);
    assert!(
        stderr.contains(&format!("({shown};")),
        "size {shown} not in: {stderr}"
    );
    // The runtime inside has no DWARF sections left.
    let zip = std::fs::File::open(&fmu).unwrap();
    let mut archive = zip::ZipArchive::new(zip).unwrap();
    let name = archive
        .file_names()
        .find(|n| n.starts_with("binaries/linux64/"))
        .unwrap()
        .to_string();
    let mut so = Vec::new();
    std::io::Read::read_to_end(&mut archive.by_name(&name).unwrap(), &mut so).unwrap();
    assert!(
        !so.windows(12).any(|w| w == b".debug_info\0"),
        "{name} still carries .debug_info"
    );
}

#[test]
fn human_sizes() {
    use msk::fmi::package::human_size;
    assert_eq!(human_size(512), "512 B");
    assert_eq!(human_size(812_345), "812 kB");
    assert_eq!(human_size(1_449_999), "1.4 MB");
}
