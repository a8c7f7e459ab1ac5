//! msk: subject-specific musculoskeletal models as checked, compiled,
//! simulated software. See docs/design.md in the repository for the pipeline.

pub mod compile;
pub mod data;
pub mod diag;
pub mod diagnose;
pub mod fit;
pub mod ir;
pub mod mvc;
pub mod outfile;
pub mod panics;
pub mod progress;
pub mod syntax;
pub mod units;

pub const VERSION: &str = env!("CARGO_PKG_VERSION");
pub mod cli;
pub mod eval;
pub mod fmi;
pub mod ident;
pub mod report;
pub mod sim;
/// The compiled-model session (`compile::session`), at the crate root.
pub use compile::session;
