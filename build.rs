//! Embeds the FMU runtime (the `msk-fmu` cdylib) in the library with the
//! feature `embed-fmu-runtime`, so that `msk build` needs neither cargo nor
//! this source tree at run time: `cargo install --path . --profile dist
//! --features embed-fmu-runtime` builds the runtime from this tree with a
//! nested cargo into `OUT_DIR` (the runtime depends on this crate, so it
//! cannot be a normal dependency). With `MSK_EMBED_FMU_RUNTIME=FILE` as
//! well, that prebuilt runtime is embedded instead of building one (CI
//! reuses the wheel's). The Python extension embeds its runtime itself
//! (python/build.rs), so that the wheel's library is built only once.
use std::path::{Path, PathBuf};
use std::process::Command;

const FILE: &str = "libmsk_fmu.so";

fn main() {
    println!("cargo::rustc-check-cfg=cfg(msk_embedded_runtime)");
    println!("cargo::rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_EMBED_FMU_RUNTIME").is_none() {
        return;
    }
    println!("cargo::rerun-if-env-changed=MSK_EMBED_FMU_RUNTIME");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let runtime = match std::env::var_os("MSK_EMBED_FMU_RUNTIME") {
        Some(p) => {
            let p = PathBuf::from(p);
            println!("cargo::rerun-if-changed={}", p.display());
            p
        }
        None => build_runtime(&out),
    };
    if let Err(e) = std::fs::copy(&runtime, out.join(FILE)) {
        panic!("cannot embed the FMU runtime {}: {e}", runtime.display());
    }
    println!("cargo::rustc-cfg=msk_embedded_runtime");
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
            "feature embed-fmu-runtime: {} is missing; build from the source repository",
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
