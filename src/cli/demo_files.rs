//! The demo's inputs, compiled into the binary so `msk demo` runs anywhere
//! (an installed `msk` has no source tree): the bundled elbow model, its
//! example trials and the thesis's MVC data, written into the report
//! folder's `inputs/` with the repository's layout.

use crate::diag::{Error, Result};
use std::path::{Path, PathBuf};

/// Embeds files by their path in the repository.
macro_rules! files {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_str!(concat!("../../", $path)))),*]
    };
}

/// (path in the repository, contents).
const FILES: &[(&str, &str)] = files![
    "models/elbow.msk",
    "models/data/elbow_P2_exp2.csv",
    "models/data/elbow_P2_exp2_1kg.csv",
    "models/data/elbow_P2_exp2_2kg.csv",
    "models/data/elbow_P2_exp3.csv",
    "models/data/elbow_P2_exp3_1kg.csv",
    "models/data/elbow_P2_exp3_2kg.csv",
    "models/data/elbow_P2_exp3_dry_friction.csv",
    "tests/data/mvc/rig.csv",
    "tests/data/mvc/fes.csv",
    "tests/data/mvc/geometry.csv",
    "tests/data/mvc/ce_force_length.csv",
    "tests/data/mvc/p1_flexion.csv",
    "tests/data/mvc/p1_extension.csv",
    "tests/data/mvc/p2_flexion.csv",
    "tests/data/mvc/p2_extension.csv",
    "tests/data/mvc/p3_flexion.csv",
    "tests/data/mvc/p3_extension.csv",
    "tests/data/mvc/p6_flexion.csv",
    "tests/data/mvc/p6_extension.csv",
    "tests/data/mvc/p7_flexion.csv",
    "tests/data/mvc/p7_extension.csv",
];

/// The bundled elbow model's path inside the folder `write` fills.
pub const MODEL: &str = "models/elbow.msk";

/// Writes the inputs under `dir` and returns the model's path there.
pub fn write(dir: &Path) -> Result<PathBuf> {
    for (rel, text) in FILES {
        let path = dir.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| {
                Error::msg(format!("{}: cannot create folder: {e}", parent.display()))
            })?;
        }
        crate::outfile::write(&path, text)?;
    }
    Ok(dir.join(MODEL))
}
