//! CSV output of a simulation: `time` first (s), then one column per output
//! by name, in SI units (the contract of docs/design.md: no unit means SI).

use crate::diag::{Error, Result};
use std::io::Write;

pub fn write(
    out: &mut dyn Write,
    names: &[String],
    times: &[f64],
    rows: &[Vec<f64>],
) -> Result<()> {
    let mut w = ::csv::Writer::from_writer(out);
    let mut header = vec!["time".to_string()];
    header.extend(names.iter().cloned());
    w.write_record(&header)
        .map_err(|e| Error::msg(format!("writing CSV: {e}")))?;
    for (t, row) in times.iter().zip(rows) {
        let mut rec = Vec::with_capacity(row.len() + 1);
        rec.push(format!("{t}"));
        rec.extend(row.iter().map(|v| format!("{v}")));
        w.write_record(&rec)
            .map_err(|e| Error::msg(format!("writing CSV: {e}")))?;
    }
    w.flush()
        .map_err(|e| Error::msg(format!("writing CSV: {e}")))?;
    Ok(())
}
