#!/usr/bin/env bash
# Builds the msk wheel into target/wheels: manylinux2014 (glibc >= 2.17),
# one abi3 wheel for CPython >= 3.9, with the `msk` command, the Python
# module and the FMU runtime inside. zig (the ziglang package) links both
# the runtime and the extension against glibc 2.17, so the FMUs the wheel
# writes load on the same systems as the wheel itself.
#
# Needs maturin, ziglang and cargo-zigbuild (python/requirements-build.txt)
# in $MSK_PY_TOOLS (default: the repository's .venv).
set -euo pipefail
cd "$(dirname "$0")/.."
tools="${MSK_PY_TOOLS:-$PWD/.venv}"
export PATH="$tools/bin:$PATH"
target=x86_64-unknown-linux-gnu
glibc=2.17
# Source paths in panic locations name no folder of this machine.
export RUSTFLAGS="--remap-path-prefix=$PWD=/msk --remap-path-prefix=${CARGO_HOME:-$HOME/.cargo}=/cargo"
# 1. The FMU runtime (the dist profile: stripped, no debug info). The
#    extension is built along so that the shared crates get the features of
#    the extension's build (cargo unifies them over the packages built) and
#    step 2 reuses them instead of compiling the library again.
cargo zigbuild --profile dist --quiet -p msk-fmu -p msk-python --target "$target.$glibc"
runtime="$PWD/target/$target/dist/libmsk_fmu.so"
# 2. The wheel, with that runtime embedded in the extension (python/build.rs).
MSK_EMBED_FMU_RUNTIME="$runtime" maturin build --profile dist --quiet \
  --manifest-path python/Cargo.toml --target "$target" \
  --zig --compatibility "manylinux_2_17" --out target/wheels
ls -l target/wheels/msk-*.whl
