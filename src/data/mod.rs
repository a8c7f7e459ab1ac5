//! Measured data in: msk CSV (docs/design.md), the Vicon Nexus trajectory export
//! (thesis marker set, Table 5.1, elbow angle Eqns 5.5-5.10), C3D point data
//! (through the `c3dio` crate) and the two third-party free-swing formats of
//! tests/data/real; release synchronisation (thesis 5.4) and averaging of
//! repeated trials.
//!
//! Every table is in SI units. Missing values (empty cells, `NaN`) are
//! reported with their rows: a run of at most [`MAX_FILL`] frames inside a
//! column is filled linearly and named in the table's notes, a longer run
//! (or one at either end) is an error. Time must increase strictly.

// `!(x > y)` is written on purpose: it is true for NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod c3d;
pub mod native;
pub mod vicon;

use crate::diag::{Error, Result};
use crate::units::{Dim, Unit};
use std::path::Path;

/// The longest run of missing frames that is filled (linearly) rather than
/// refused: "a few frames" (15 ms at the thesis's 200 Hz).
pub const MAX_FILL: usize = 3;

/// A measured record: times and named columns, all SI.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Where it came from, for messages.
    pub source: String,
    pub times: Vec<f64>,
    pub names: Vec<String>,
    /// One vector per name, as long as `times`.
    pub columns: Vec<Vec<f64>>,
    /// What was done to the data or what is known to be wrong with it
    /// (filled gaps, time gaps, instrument quirks), for the report.
    pub notes: Vec<String>,
    /// Resolution of the measurement (SI), when the instrument is known
    /// to quantise (an encoder): a floor under any fit's error.
    pub quantum: Option<f64>,
}

impl Table {
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| self.columns[i].as_slice())
    }

    pub fn len(&self) -> usize {
        self.times.len()
    }

    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Renames a column (native formats call their angle `angle`).
    pub fn rename(&mut self, from: &str, to: &str) {
        for n in &mut self.names {
            if n == from {
                *n = to.to_string();
            }
        }
    }

    /// The table without one column.
    pub fn without(mut self, name: &str) -> Table {
        if let Some(i) = self.names.iter().position(|n| n == name) {
            self.names.remove(i);
            self.columns.remove(i);
        }
        self
    }

    /// Keeps the rows with t0 <= t <= t1.
    pub fn window(&self, t0: f64, t1: f64) -> Table {
        let keep: Vec<usize> = (0..self.len())
            .filter(|&k| self.times[k] >= t0 - 1e-12 && self.times[k] <= t1 + 1e-12)
            .collect();
        Table {
            source: self.source.clone(),
            times: keep.iter().map(|&k| self.times[k]).collect(),
            names: self.names.clone(),
            columns: self
                .columns
                .iter()
                .map(|c| keep.iter().map(|&k| c[k]).collect())
                .collect(),
            notes: self.notes.clone(),
            quantum: self.quantum,
        }
    }

    /// Shifts the time axis so that `t0` becomes 0 and drops earlier rows.
    pub fn shift(&self, t0: f64) -> Table {
        let mut t = self.window(t0, f64::INFINITY);
        for x in &mut t.times {
            *x -= t0;
        }
        t
    }

    /// Median sample interval.
    pub fn median_dt(&self) -> Option<f64> {
        let mut d: Vec<f64> = self.times.windows(2).map(|w| w[1] - w[0]).collect();
        if d.is_empty() {
            return None;
        }
        d.sort_by(f64::total_cmp);
        Some(d[d.len() / 2])
    }

    /// Checks strictly increasing, finite times; `rows` holds the file
    /// line of each sample (see [`consecutive`]).
    pub fn check_times(&self, rows: &[usize]) -> Result<()> {
        let first_row = |k: usize| row_of(rows, k);
        for (k, t) in self.times.iter().enumerate() {
            if !t.is_finite() {
                return Err(Error::msg(format!(
                    "{}: row {}: time is not a number",
                    self.source,
                    first_row(k)
                )));
            }
            if k > 0 && *t <= self.times[k - 1] {
                return Err(Error::msg(format!(
                    "{}: row {}: time {} s is not after the previous row's {} s; time must increase (non-monotonic time)",
                    self.source,
                    first_row(k),
                    t,
                    self.times[k - 1]
                ))
                .with_help("sort the rows by time, or remove repeated samples"));
            }
        }
        Ok(())
    }

    /// Reports time gaps (an interval above 1.5 times the median) in the notes.
    pub fn note_gaps(&mut self, rows: &[usize]) {
        let Some(dt) = self.median_dt() else { return };
        let mut gaps = Vec::new();
        for k in 1..self.len() {
            let d = self.times[k] - self.times[k - 1];
            if d > 1.5 * dt {
                gaps.push(format!(
                    "rows {}-{} ({:.4} s, {:.1} frames missing)",
                    row_of(rows, k - 1),
                    row_of(rows, k),
                    d,
                    d / dt - 1.0
                ));
            }
        }
        if !gaps.is_empty() {
            let n = gaps.len();
            gaps.truncate(5);
            self.notes.push(format!(
                "time gaps (not interpolated; the simulation is compared at the samples only): {}{}",
                gaps.join(", "),
                if n > 5 {
                    format!(" and {} more", n - 5)
                } else {
                    String::new()
                }
            ));
        }
    }

    /// Fills runs of at most [`MAX_FILL`] missing values linearly (noted),
    /// refuses longer runs and runs at either end, naming their rows.
    pub fn fill_missing(&mut self, rows: &[usize]) -> Result<()> {
        let lines = rows;
        for (c, name) in self.names.clone().iter().enumerate() {
            let col = &mut self.columns[c];
            let n = col.len();
            let mut k = 0;
            let mut filled = Vec::new();
            while k < n {
                if col[k].is_finite() {
                    k += 1;
                    continue;
                }
                let start = k;
                while k < n && !col[k].is_finite() {
                    k += 1;
                }
                let len = k - start;
                let rows = if len == 1 {
                    format!("row {}", row_of(lines, start))
                } else {
                    format!("rows {}-{}", row_of(lines, start), row_of(lines, k - 1))
                };
                if start == 0 || k == n || len > MAX_FILL {
                    let why = if len > MAX_FILL {
                        format!("more than {MAX_FILL} frames are not interpolated")
                    } else {
                        "a gap at the start or end cannot be interpolated".to_string()
                    };
                    return Err(Error::msg(format!(
                        "{}: column `{name}`: {len} missing value(s) (NaN run) at {rows}; {why}",
                        self.source
                    ))
                    .with_help("cut the record before or after the gap, or remove the trial"));
                }
                let (t0, v0) = (self.times[start - 1], col[start - 1]);
                let (t1, v1) = (self.times[k], col[k]);
                for (c, t) in col[start..k].iter_mut().zip(&self.times[start..k]) {
                    *c = v0 + (t - t0) / (t1 - t0) * (v1 - v0);
                }
                filled.push(rows);
            }
            if !filled.is_empty() {
                self.notes.push(format!(
                    "column `{name}`: missing values filled linearly at {}",
                    filled.join(", ")
                ));
            }
        }
        Ok(())
    }

    /// Linear interpolation of a column at time t (clamped to the span).
    pub fn interp(&self, col: usize, t: f64) -> f64 {
        interp(&self.times, &self.columns[col], t)
    }
}

/// Linear interpolation in a sampled signal (clamped at the ends).
pub fn interp(times: &[f64], v: &[f64], t: f64) -> f64 {
    if times.is_empty() {
        return f64::NAN;
    }
    let k = times.partition_point(|&x| x <= t);
    if k == 0 {
        return v[0];
    }
    if k >= times.len() {
        return v[times.len() - 1];
    }
    let (t0, t1) = (times[k - 1], times[k]);
    let s = (t - t0) / (t1 - t0);
    v[k - 1] + s * (v[k] - v[k - 1])
}

/// Splits `name [unit]` into the name and its unit (SI when absent).
pub fn parse_header(cell: &str) -> std::result::Result<(String, Option<Unit>), String> {
    let cell = cell.trim();
    match cell.find('[') {
        None => {
            if cell.contains(']') {
                return Err(format!("`{cell}`: a `]` without `[`"));
            }
            Ok((cell.to_string(), None))
        }
        Some(i) => {
            let name = cell[..i].trim().to_string();
            let rest = &cell[i + 1..];
            let Some(j) = rest.find(']') else {
                return Err(format!("`{cell}`: the unit's `[` is not closed"));
            };
            if !rest[j + 1..].trim().is_empty() {
                return Err(format!("`{cell}`: text after the unit"));
            }
            let text = rest[..j].trim();
            if text.is_empty() || text == "1" || text == "-" {
                return Ok((name, None));
            }
            let u = crate::syntax::parse_unit(text)?;
            Ok((name, Some(u)))
        }
    }
}

/// A column's unit as read: the dimension it claims (None: no unit, SI).
#[derive(Clone, Debug)]
pub struct ColumnUnit {
    pub name: String,
    pub unit: Option<Unit>,
}

/// File lines of `n` samples on consecutive lines from `first`.
pub fn consecutive(first: usize, n: usize) -> Vec<usize> {
    (first..first + n).collect()
}

/// The 1-based line of byte `pos`, given the offsets of the newlines.
fn line_at(breaks: &[usize], pos: usize) -> usize {
    breaks.partition_point(|&b| b < pos) + 1
}

/// The file line of sample k (past the end: counted on from the last).
fn row_of(rows: &[usize], k: usize) -> usize {
    match rows.get(k) {
        Some(&r) => r,
        None => rows.last().map(|r| r + k + 1 - rows.len()).unwrap_or(k + 1),
    }
}

/// A measured value of larger magnitude is a corrupt cell, not a
/// measurement: its square overflows and a fit would stop at its start.
pub const OUT_OF_SCALE: f64 = 1e100;

/// A field spanning lines is a quote left open: it swallows the rows after
/// it into one cell, so it is refused rather than read as fewer rows.
pub fn unclosed_quote(rec: &::csv::StringRecord) -> std::result::Result<(), String> {
    match rec.iter().find(|c| c.contains('\n')) {
        Some(c) => Err(format!(
            "a quoted field runs over {} lines: is its closing quote `\"` missing?",
            c.lines().count()
        )),
        None => Ok(()),
    }
}

/// Reads an msk CSV file: a header row, `time` first, then one column per
/// model input or output; a unit in brackets is honoured, none means SI.
pub fn read_csv(path: &Path) -> Result<(Table, Vec<ColumnUnit>)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::msg(format!("{}: cannot read: {e}", path.display())))?;
    parse_csv(&path.display().to_string(), &text)
}

/// A reader of a small CSV table (cells trimmed, `#` lines comments) and
/// its header row, for the MVC and FES tables.
pub fn csv_with_header(text: &str) -> Result<(::csv::Reader<&[u8]>, ::csv::StringRecord)> {
    let mut rd = ::csv::ReaderBuilder::new()
        .trim(::csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(text.as_bytes());
    let headers = rd
        .headers()
        .map_err(|e| Error::msg(format!("CSV header: {e}")))?
        .clone();
    Ok((rd, headers))
}

/// Parses msk CSV text (see [`read_csv`]). Row numbers in messages are
/// file lines (the header is row 1).
pub fn parse_csv(source: &str, text: &str) -> Result<(Table, Vec<ColumnUnit>)> {
    let mut rdr = ::csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .comment(Some(b'#'))
        .trim(::csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut records = rdr.records();
    let header = loop {
        match records.next() {
            None => return Err(Error::msg(format!("{source}: empty file: no header row"))),
            Some(Err(e)) => return Err(Error::msg(format!("{source}: {e}"))),
            Some(Ok(r)) if r.iter().all(|c| c.is_empty()) => continue,
            Some(Ok(r)) => break r,
        }
    };
    let mut units = Vec::new();
    for (i, cell) in header.iter().enumerate() {
        let (name, unit) = parse_header(cell)
            .map_err(|e| Error::msg(format!("{source}: header, column {}: {e}", i + 1)))?;
        if name.is_empty() {
            return Err(Error::msg(format!(
                "{source}: header, column {}: no name",
                i + 1
            )));
        }
        if units.iter().any(|u: &ColumnUnit| u.name == name) {
            return Err(Error::msg(format!(
                "{source}: header: column `{name}` appears twice"
            )));
        }
        units.push(ColumnUnit { name, unit });
    }
    if units.first().map(|u| u.name.as_str()) != Some("time") {
        return Err(Error::msg(format!(
            "{source}: header: the first column must be `time` (found `{}`)",
            units.first().map(|u| u.name.as_str()).unwrap_or("")
        ))
        .with_help("write `time [s]` (or `time`, in seconds) as the first column"));
    }
    let t_scale = match &units[0].unit {
        None => 1.0,
        Some(u) if u.dim == Dim::TIME => u.scale,
        Some(u) => {
            return Err(Error::msg(format!(
                "{source}: column `time`: unit `{}` is not a time (wrong unit)",
                u.text
            )));
        }
    };
    if units.len() < 2 {
        return Err(Error::msg(format!(
            "{source}: header: no data column after `time`"
        )));
    }
    let nc = units.len();
    let mut times = Vec::new();
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); nc - 1];
    let breaks: Vec<usize> = text.match_indices('\n').map(|(i, _)| i).collect();
    let lines: Vec<&str> = text.lines().collect();
    let mut rows = Vec::new();
    for rec in records {
        let rec = rec.map_err(|e| Error::msg(format!("{source}: {e}")))?;
        // The csv crate's line count skips comment and blank lines, and its
        // position is where it started reading (before them): count lines
        // from that byte, then pass the skipped ones.
        let line = rec
            .position()
            .map(|p| {
                let mut l = line_at(&breaks, p.byte() as usize);
                while lines.get(l - 1).is_some_and(|s| {
                    let s = s.trim();
                    s.is_empty() || s.starts_with('#')
                }) {
                    l += 1;
                }
                l
            })
            .unwrap_or(0);
        if rec.iter().all(|c| c.is_empty()) {
            continue;
        }
        unclosed_quote(&rec).map_err(|m| Error::msg(format!("{source}: row {line}: {m}")))?;
        if rec.len() != nc {
            return Err(Error::msg(format!(
                "{source}: row {line}: {} fields, the header has {nc}",
                rec.len()
            )));
        }
        rows.push(line);
        for (i, cell) in rec.iter().enumerate() {
            let v = if cell.is_empty() || cell.eq_ignore_ascii_case("nan") {
                f64::NAN
            } else {
                cell.parse::<f64>().map_err(|_| {
                    Error::msg(format!(
                        "{source}: row {line}, column `{}`: `{cell}` is not a number",
                        units[i].name
                    ))
                })?
            };
            if v.abs() > OUT_OF_SCALE {
                return Err(Error::msg(format!(
                    "{source}: row {line}, column `{}`: `{cell}` is beyond any physical scale",
                    units[i].name
                )));
            }
            if i == 0 {
                if !v.is_finite() {
                    return Err(Error::msg(format!(
                        "{source}: row {line}, column `time`: missing or non-finite time"
                    )));
                }
                times.push(v * t_scale);
            } else {
                let s = units[i].unit.as_ref().map(|u| u.scale).unwrap_or(1.0);
                columns[i - 1].push(v * s);
            }
        }
    }
    if times.is_empty() {
        return Err(Error::msg(format!("{source}: no data rows")));
    }
    let mut t = Table {
        source: source.to_string(),
        times,
        names: units[1..].iter().map(|u| u.name.clone()).collect(),
        columns,
        notes: Vec::new(),
        quantum: None,
    };
    // Each sample keeps its own file line, comments and blank lines between.
    t.check_times(&rows)?;
    t.fill_missing(&rows)?;
    t.note_gaps(&rows);
    Ok((t, units))
}

/// How to read a data file whose format is not msk CSV.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Name given to the angle column of single-angle formats (the
    /// model's coordinate), default `theta`.
    pub angle_name: Option<String>,
    /// pendule_pi log: which packet.
    pub packet: Option<usize>,
    /// Vicon/C3D: synchronise to the release (thesis 5.4).
    pub sync: bool,
}

/// Reads a data file of any supported format (detected from its content).
pub fn load(path: &Path, opts: &LoadOptions) -> Result<(Table, Vec<ColumnUnit>)> {
    let angle = opts.angle_name.clone().unwrap_or_else(|| "theta".into());
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ext == "c3d" {
        let mut t = c3d::read(path)?;
        if opts.sync {
            t = sync_release(&t, "wrist_z", 0.1, 10)?;
        }
        t = t.without("wrist_z");
        t.rename("theta", &angle);
        let units = angle_units(&t);
        return Ok((t, units));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::msg(format!("{}: cannot read: {e}", path.display())))?;
    load_text(&path.display().to_string(), &text, opts)
}

/// [`load`] on the text of a file named `name` (any format but C3D).
pub fn load_text(name: &str, text: &str, opts: &LoadOptions) -> Result<(Table, Vec<ColumnUnit>)> {
    let angle = opts.angle_name.clone().unwrap_or_else(|| "theta".into());
    let first = text.lines().next().unwrap_or("").trim();
    if first.starts_with("Trajectories") {
        let mut t = vicon::parse(name, text)?;
        if opts.sync {
            t = sync_release(&t, "wrist_z", 0.1, 10)?;
        }
        t = t.without("wrist_z");
        t.rename("theta", &angle);
        let units = angle_units(&t);
        return Ok((t, units));
    }
    if first.replace(' ', "").starts_with("packet,time_us") {
        let packet = opts.packet.ok_or_else(|| {
            Error::msg(format!(
                "{name}: a pendule_pi log holds several packets; choose one (FILE#N, or `packet = N` in the trials file)"
            ))
        })?;
        let mut t = native::pendule_pi(name, text, packet)?;
        t.rename("angle", &angle);
        let units = angle_units(&t);
        return Ok((t, units));
    }
    if native::is_rotary(text) {
        let mut t = native::rotary(name, text)?;
        t.rename("angle", &angle);
        let units = angle_units(&t);
        return Ok((t, units));
    }
    parse_csv(name, text)
}

fn angle_units(t: &Table) -> Vec<ColumnUnit> {
    let mut u = vec![ColumnUnit {
        name: "time".into(),
        unit: None,
    }];
    for n in &t.names {
        u.push(ColumnUnit {
            name: n.clone(),
            unit: None,
        });
    }
    u
}

/// Release synchronisation (thesis 5.4): time 0 is the first frame at which
/// `column` (the vertical coordinate of the wrist marker WriA) has fallen
/// below its starting position by more than one standard deviation of the
/// start, and stays below for `hold` frames (so that one noisy frame does
/// not count). The start is the first `baseline` seconds. Rows before the
/// release are dropped.
pub fn sync_release(t: &Table, column: &str, baseline: f64, hold: usize) -> Result<Table> {
    let z = t.column(column).ok_or_else(|| {
        Error::msg(format!(
            "{}: no column `{column}` to synchronise on",
            t.source
        ))
    })?;
    let nb = t
        .times
        .partition_point(|&x| x < t.times[0] + baseline)
        .max(5);
    if nb + hold >= z.len() {
        return Err(Error::msg(format!(
            "{}: too short to find the release (needs {} s of rest first)",
            t.source, baseline
        )));
    }
    let mean = z[..nb].iter().sum::<f64>() / nb as f64;
    let sd = (z[..nb].iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (nb - 1) as f64).sqrt();
    let below = |k: usize| z[k] < mean - sd;
    let k0 = (nb..z.len() - hold)
        .find(|&k| (k..k + hold).all(below) && z[k + hold] < z[k])
        .ok_or_else(|| {
            Error::msg(format!(
                "{}: `{column}` never falls below its start by one standard deviation ({sd:.3e}): no release found",
                t.source
            ))
        })?;
    let t0 = t.times[k0];
    let mut out = t.shift(t0);
    out.notes.push(format!(
        "synchronised to the release at t = {t0:.3} s of the record (`{column}` fell below its start {mean:.4} minus one standard deviation {sd:.2e}, thesis 5.4)"
    ));
    Ok(out)
}

/// Averages repeated trials (thesis 5.4: each experiment's repeated trials
/// are averaged, after synchronisation, into one time history): on the
/// first trial's times within the span all trials cover, the others
/// interpolated linearly. The spread between trials is noted.
pub fn average(trials: &[Table]) -> Result<Table> {
    let first = trials
        .first()
        .ok_or_else(|| Error::msg("average: no trials"))?;
    for t in &trials[1..] {
        if t.names != first.names {
            return Err(Error::msg(format!(
                "average: {} has columns [{}], {} has [{}]",
                first.source,
                first.names.join(", "),
                t.source,
                t.names.join(", ")
            )));
        }
    }
    let lo = trials
        .iter()
        .map(|t| t.times[0])
        .fold(f64::NEG_INFINITY, f64::max);
    let hi = trials
        .iter()
        .map(|t| *t.times.last().unwrap_or(&f64::NAN))
        .fold(f64::INFINITY, f64::min);
    if !(hi > lo) {
        return Err(Error::msg("average: the trials do not overlap in time"));
    }
    let base = first.window(lo, hi);
    let n = base.len();
    let mut out = base.clone();
    out.source = format!("average of {} trials", trials.len());
    out.notes = vec![format!(
        "average of {} trials: {}",
        trials.len(),
        trials
            .iter()
            .map(|t| t.source.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    )];
    for c in 0..base.names.len() {
        let mut sum = vec![0.0; n];
        let mut sq = vec![0.0; n];
        for t in trials {
            for k in 0..n {
                let v = t.interp(c, base.times[k]);
                sum[k] += v;
                sq[k] += v * v;
            }
        }
        let m = trials.len() as f64;
        let mut spread = 0.0;
        for k in 0..n {
            let mean = sum[k] / m;
            out.columns[c][k] = mean;
            spread += (sq[k] / m - mean * mean).max(0.0);
        }
        if trials.len() > 1 {
            out.notes.push(format!(
                "column `{}`: RMS spread between trials {:.4e} (SI)",
                base.names[c],
                (spread / n as f64).sqrt()
            ));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_with_units() {
        let (t, u) = parse_csv("a.csv", "time [ms],theta [deg]\n0,90\n5,89\n").unwrap();
        assert_eq!(t.times, vec![0.0, 0.005]);
        assert!((t.columns[0][0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(u[1].unit.as_ref().map(|u| u.text.as_str()), Some("deg"));
    }

    #[test]
    fn short_nan_run_is_filled_long_one_refused() {
        let (t, _) = parse_csv("a.csv", "time,theta\n0,0\n1,\n2,NaN\n3,3\n").unwrap();
        assert_eq!(t.columns[0], vec![0.0, 1.0, 2.0, 3.0]);
        assert!(t.notes[0].contains("rows 3-4"), "{:?}", t.notes);
        let e = parse_csv("a.csv", "time,theta\n0,0\n1,\n2,\n3,\n4,\n5,1\n").unwrap_err();
        assert!(e.message().contains("rows 3-6"), "{}", e.message());
    }

    #[test]
    fn non_monotonic_time_names_row() {
        let e = parse_csv("a.csv", "time,theta\n0,0\n1,1\n0.5,2\n").unwrap_err();
        assert!(e.message().contains("row 4"), "{}", e.message());
    }

    #[test]
    fn bad_cell_names_row_and_column() {
        let e = parse_csv("a.csv", "time,theta\n0,0\n1,abc\n").unwrap_err();
        assert!(
            e.message().contains("row 3, column `theta`"),
            "{}",
            e.message()
        );
    }

    #[test]
    fn average_and_sync() {
        let mk = |d: f64| {
            let times: Vec<f64> = (0..200).map(|k| k as f64 * 0.01).collect();
            let z: Vec<f64> = times
                .iter()
                .map(|&t| {
                    if t < 0.5 + d {
                        1.0
                    } else {
                        1.0 - (t - 0.5 - d)
                    }
                })
                .collect();
            Table {
                source: format!("d{d}"),
                times,
                names: vec!["wrist_z".into()],
                columns: vec![z],
                ..Table::default()
            }
        };
        let a = sync_release(&mk(0.0), "wrist_z", 0.1, 5).unwrap();
        let b = sync_release(&mk(0.2), "wrist_z", 0.1, 5).unwrap();
        assert!(a.times[0] == 0.0 && (a.columns[0][0] - 1.0).abs() < 0.02);
        let m = average(&[a, b]).unwrap();
        assert!((m.columns[0][10] - m.columns[0][0] + 0.1).abs() < 0.02);
    }
}
