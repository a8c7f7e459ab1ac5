//! The FMI 2.0 Co-Simulation runtime for compiled msk models: the cdylib
//! that every `.fmu` written by `msk build` carries as
//! `binaries/linux64/<modelIdentifier>.so`. It reads the compiled model
//! from the FMU's `resources/` and runs it with the same integrator and
//! event location as `msk simulate`.
//!
//! `unsafe` is denied in the crate (Cargo.toml) and allowed only in `abi`,
//! the C ABI, where pointers from the host are turned into references.

#![allow(non_camel_case_types, non_snake_case, non_upper_case_globals)]

// SAFETY: the C ABI dereferences the pointers the host passes, as FMI 2.0
// defines them (instance, arrays of the given length, C strings, FMU
// states); every such use checks the pointer against the instances and
// states this library created, and carries its own SAFETY comment.
#[allow(unsafe_code, clippy::missing_safety_doc)]
pub mod abi;
mod directional;
pub mod instance;
pub mod shared;

pub use abi::*;
pub use msk::VERSION;
