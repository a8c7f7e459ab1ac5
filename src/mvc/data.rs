//! The MVC measurement CSV: `angle [deg]`, `force [N]`, optionally
//! `force_sd [N]`, `angle_sd [deg]` and `note` (units in brackets are
//! honoured, none is SI). Every error names the file line and the column.

use crate::diag::{Error, Result};
use crate::units::Dim;
use std::path::Path;

/// One measured angle: SI units (rad, N).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Measurement {
    pub angle: f64,
    /// Force-plate reading during MVC minus the relaxed reference.
    pub force: f64,
    pub force_sd: Option<f64>,
    pub angle_sd: Option<f64>,
    /// A reason to doubt the row (e.g. the thesis's own): the row is
    /// reported, flagged `noted`, and left out of the curve fits.
    pub note: Option<String>,
    /// Line of the row in its file (1-based), for error messages.
    pub line: Option<u64>,
}

impl Measurement {
    /// `row K (line L)`: where the row came from (K counts data rows).
    pub fn place(&self, index: usize) -> String {
        match self.line {
            Some(l) => format!("row {} (line {l})", index + 1),
            None => format!("row {}", index + 1),
        }
    }
}

/// Reads a measurement CSV; errors carry the path.
pub fn read_csv(path: &Path) -> Result<Vec<Measurement>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::msg(format!("{}: cannot read: {e}", path.display())))?;
    parse_csv(&text).map_err(|e| Error::msg(format!("{}: {}", path.display(), e.message())))
}

const NAMES: [&str; 4] = ["angle", "force", "force_sd", "angle_sd"];
const DIMS: [Dim; 4] = [Dim::ANGLE, Dim::FORCE, Dim::FORCE, Dim::ANGLE];

/// A numeric column: index, scale to SI, header as written.
#[derive(Clone)]
struct Col {
    index: usize,
    scale: f64,
    header: String,
}

/// [`read_csv`] on text.
pub fn parse_csv(text: &str) -> Result<Vec<Measurement>> {
    let (mut rd, headers) = crate::data::csv_with_header(text)?;
    let mut cols: [Option<Col>; 4] = Default::default();
    let mut note_col = None;
    for (i, h) in headers.iter().enumerate() {
        let (name, unit) = crate::data::parse_header(h)
            .map_err(|e| Error::msg(format!("CSV header `{h}`: {e}")))?;
        let name = name.as_str();
        if name == "note" {
            if unit.is_some() {
                return Err(Error::msg(format!(
                    "CSV header `{h}`: the note column is text and takes no unit"
                )));
            }
            note_col = Some(i);
            continue;
        }
        let Some(k) = NAMES.iter().position(|n| *n == name) else {
            continue;
        };
        let scale = match unit {
            Some(u) => {
                if !u.dim.compatible(DIMS[k]) {
                    return Err(Error::msg(format!(
                        "CSV header `{h}`: `{name}` needs a unit of {}",
                        crate::units::si_name(DIMS[k])
                    )));
                }
                u.scale
            }
            None => 1.0,
        };
        cols[k] = Some(Col {
            index: i,
            scale,
            header: h.to_string(),
        });
    }
    let (Some(ca), Some(cf)) = (cols[0].clone(), cols[1].clone()) else {
        return Err(Error::msg(
            "CSV needs the columns `angle [deg]` and `force [N]` (optionally `force_sd [N]`, `angle_sd [deg]`, `note`)",
        ));
    };
    let mut out = Vec::new();
    for (k, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| Error::msg(format!("CSV row {}: {e}", k + 1)))?;
        let line = rec.position().map(|p| p.line());
        let place = Measurement {
            line,
            ..Measurement::default()
        }
        .place(k);
        crate::data::unclosed_quote(&rec).map_err(|m| Error::msg(format!("{place}: {m}")))?;
        let get = |c: &Option<Col>| -> Result<Option<f64>> {
            let Some(c) = c else { return Ok(None) };
            let s = rec.get(c.index).unwrap_or("").trim();
            if s.is_empty() {
                return Ok(None);
            }
            let v: f64 = s.parse().map_err(|_| {
                Error::msg(format!(
                    "{place}, column `{}`: `{s}` is not a number",
                    c.header
                ))
            })?;
            if !v.is_finite() {
                return Err(Error::msg(format!(
                    "{place}, column `{}`: `{s}` is not finite",
                    c.header
                )));
            }
            Ok(Some(v * c.scale))
        };
        let required = |c: &Col| -> Result<f64> {
            get(&Some(c.clone()))?.ok_or_else(|| {
                Error::msg(format!(
                    "{place}, column `{}`: empty; the angle and the force are required",
                    c.header
                ))
            })
        };
        let angle = required(&ca)?;
        let force = required(&cf)?;
        // An SD column with an empty cell: 0 would give the row all the
        // weight, and any default would be a guess.
        let sd = |c: &Option<Col>| -> Result<Option<f64>> {
            match (get(c)?, c) {
                (None, Some(c)) => Err(Error::msg(format!(
                    "{place}, column `{}`: empty; give this row's standard deviation (or drop the column for all rows)",
                    c.header
                ))),
                (v, _) => Ok(v),
            }
        };
        let force_sd = sd(&cols[2])?;
        let angle_sd = sd(&cols[3])?;
        for (v, c) in [(force_sd, &cols[2]), (angle_sd, &cols[3])] {
            if let (Some(v), Some(c)) = (v, c)
                && v < 0.0
            {
                return Err(Error::msg(format!(
                    "{place}, column `{}`: a standard deviation must not be negative ({v})",
                    c.header
                )));
            }
        }
        let note = note_col
            .and_then(|i| rec.get(i))
            .map(str::trim)
            .filter(|s| !s.is_empty())
            .map(str::to_string);
        out.push(Measurement {
            angle,
            force,
            force_sd,
            angle_sd,
            note,
            line,
        });
    }
    if out.is_empty() {
        return Err(Error::msg("CSV has no rows"));
    }
    Ok(out)
}
