//! Embeds a prebuilt FMU runtime (the `msk-fmu` cdylib) in the library when
//! one is named at build time, so `msk build` needs neither cargo nor this
//! source tree at run time.
//!
//! - `MSK_EMBED_FMU_RUNTIME=/path/libmsk_fmu.so`: embed that file (the wheel
//!   build uses this with a runtime linked against an old glibc).
//! - feature `embed-fmu-runtime` without the variable: build the runtime
//!   from this source tree with a nested cargo into `OUT_DIR` (what
//!   `cargo install --path . --profile dist --features embed-fmu-runtime` does). The
//!   runtime depends on this crate, so it cannot be a normal dependency.
use std::path::{Path, PathBuf};
use std::process::Command;

const FILE: &str = "libmsk_fmu.so";

fn main() {
    println!("cargo::rustc-check-cfg=cfg(msk_embedded_runtime)");
    println!("cargo::rerun-if-env-changed=MSK_EMBED_FMU_RUNTIME");
    println!("cargo::rerun-if-changed=build.rs");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let runtime = match std::env::var_os("MSK_EMBED_FMU_RUNTIME") {
        Some(p) => {
            let p = PathBuf::from(p);
            println!("cargo::rerun-if-changed={}", p.display());
            Some(p)
        }
        None if std::env::var_os("CARGO_FEATURE_EMBED_FMU_RUNTIME").is_some() => {
            Some(build_runtime(&out))
        }
        None => None,
    };
    if let Some(p) = runtime {
        if let Err(e) = std::fs::copy(&p, out.join(FILE)) {
            panic!("cannot embed the FMU runtime {}: {e}", p.display());
        }
        println!("cargo::rustc-cfg=msk_embedded_runtime");
    }
}

/// Builds `msk-fmu` (release, stripped by the workspace profile) into
/// `OUT_DIR/runtime` with the cargo that runs this script.
fn build_runtime(out: &Path) -> PathBuf {
    let root = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    for dir in ["src", "fmu/src", "grammar"] {
        println!("cargo::rerun-if-changed={}", root.join(dir).display());
    }
    let manifest = root.join("fmu/Cargo.toml");
    if !manifest.is_file() {
        panic!(
            "feature embed-fmu-runtime: {} is missing; build from the source repository or set MSK_EMBED_FMU_RUNTIME",
            manifest.display()
        );
    }
    let target = out.join("runtime");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let status = Command::new(cargo)
        .args(["build", "--release", "-p", "msk-fmu", "--manifest-path"])
        .arg(root.join("Cargo.toml"))
        .arg("--target-dir")
        .arg(&target)
        // The nested build must not inherit this build script's features.
        .env_remove("CARGO_FEATURE_EMBED_FMU_RUNTIME")
        .status()
        .unwrap_or_else(|e| panic!("cannot run cargo to build the FMU runtime: {e}"));
    if !status.success() {
        panic!("building the FMU runtime (msk-fmu) failed");
    }
    target.join("release").join(FILE)
}
