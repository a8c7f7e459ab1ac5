//! `--inputs FILE`: measured input signals (an EMG envelope, an FES force
//! record) for `msk simulate` and `msk run`, instead of the expressions of
//! time the model or the FMU's defaults give.

use crate::diag::{Error, Result};
use crate::fmi::host;
use crate::ir::Model;
use crate::sim::Inputs;
use std::path::Path;

/// The file's columns as the model's inputs, linearly interpolated. Every
/// column must name an input and have its kind of unit; the file must
/// cover the run from 0 to `t_end`; inputs it lacks are zero (said once).
pub fn inputs(model: &Model, path: &Path, t_end: f64) -> Result<Inputs> {
    let (table, units) = crate::data::read_csv(path)?;
    let src = path.display();
    let mut cols = Vec::new();
    for (ci, name) in table.names.iter().enumerate() {
        let Some(i) = model.input_index(name) else {
            let names: Vec<&str> = model.inputs.iter().map(|u| u.name.as_str()).collect();
            return Err(Error::msg(format!(
                "{src}: column `{name}` is not an input of `{}` (its inputs: {})",
                model.name,
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            )));
        };
        let want = model.inputs[i].unit.dim;
        if let Some(u) = units
            .iter()
            .find(|u| &u.name == name)
            .and_then(|u| u.unit.as_ref())
            && !u.dim.compatible(want)
        {
            return Err(Error::msg(format!(
                "{src}: column `{name}`: unit `{}` is not of the input's kind ({})",
                u.text,
                crate::compile::lower::show_dim(want)
            )));
        }
        cols.push((i, ci));
    }
    let (first, last) = (table.times[0], table.times[table.len() - 1]);
    if first > 1e-12 || last < t_end - 1e-9 * t_end.max(1.0) {
        return Err(Error::msg(format!(
            "{src}: the inputs span {first} to {last} s; the run needs 0 to {t_end} s (choose --t-end within the record)"
        )));
    }
    let missing: Vec<&str> = model
        .inputs
        .iter()
        .enumerate()
        .filter(|(i, _)| !cols.iter().any(|(j, _)| j == i))
        .map(|(_, u)| u.name.as_str())
        .collect();
    if !missing.is_empty() {
        eprintln!(
            "warning: {src} has no column for {}: zero during the run",
            missing.join(", ")
        );
    }
    let rows = (0..table.len())
        .map(|k| {
            let mut row = vec![0.0; model.inputs.len()];
            for &(i, ci) in &cols {
                row[i] = table.columns[ci][k];
            }
            row
        })
        .collect();
    Ok(Inputs::Table {
        times: table.times.clone(),
        rows,
        hold: false,
    })
}

/// The file's columns as an FMU's inputs (each must be a Real input).
pub fn fmu_inputs(fmu: &host::Fmu, path: &Path) -> Result<host::InputTable> {
    let (table, _) = crate::data::read_csv(path)?;
    for name in &table.names {
        let ok = fmu
            .md
            .variable(name)
            .is_some_and(|v| v.causality == "input" && v.kind == "Real");
        if !ok {
            let inputs: Vec<&str> = fmu
                .md
                .variables
                .iter()
                .filter(|v| v.causality == "input")
                .map(|v| v.name.as_str())
                .collect();
            return Err(Error::msg(format!(
                "{}: column `{name}` is not a Real input of the FMU (its inputs: {})",
                path.display(),
                inputs.join(", ")
            )));
        }
    }
    let rows = (0..table.len())
        .map(|k| table.columns.iter().map(|c| c[k]).collect())
        .collect();
    Ok(host::InputTable {
        names: table.names.clone(),
        times: table.times.clone(),
        rows,
    })
}
