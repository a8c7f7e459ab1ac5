//! Embeds the FMU runtime named by `MSK_EMBED_FMU_RUNTIME` (a
//! `libmsk_fmu.so` built for the wheel's glibc floor, python/build-wheel.sh)
//! in the extension, which hands it to the library when the module loads:
//! FMUs written from Python need no file beside the package. Without the
//! variable (`cargo build --workspace`) nothing is embedded and `build_fmu`
//! looks for a runtime as the `msk` command does.
use std::path::PathBuf;

fn main() {
    println!("cargo::rustc-check-cfg=cfg(msk_wheel_runtime)");
    println!("cargo::rerun-if-env-changed=MSK_EMBED_FMU_RUNTIME");
    println!("cargo::rerun-if-changed=build.rs");
    let Some(runtime) = std::env::var_os("MSK_EMBED_FMU_RUNTIME").map(PathBuf::from) else {
        return;
    };
    println!("cargo::rerun-if-changed={}", runtime.display());
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    if let Err(e) = std::fs::copy(&runtime, out.join("libmsk_fmu.so")) {
        panic!("cannot embed the FMU runtime {}: {e}", runtime.display());
    }
    println!("cargo::rustc-cfg=msk_wheel_runtime");
}
