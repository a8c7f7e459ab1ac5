//! C3D motion-capture files, read with the `c3dio` crate (pure Rust, the
//! maintained C3D reader on crates.io), reduced to the elbow angle with the
//! thesis marker set as for the Vicon CSV export.

use super::Table;
use super::vicon::{MARKERS, V3, elbow_angle};
use crate::diag::{Error, Result};
use std::path::Path;

/// Checks the fixed structure of a C3D file (header block, parameter
/// section, data start, frame range) before `c3dio` parses it: c3dio 0.8
/// trusts these words and, on a file that is not a C3D, subtracts past zero
/// or sizes its point grid from garbage (a panic or an abort on allocation)
/// instead of returning an error.
fn check_structure(name: &str, bytes: &[u8]) -> Result<()> {
    let not = |why: &str| Err(Error::msg(format!("{name}: not a C3D file ({why})")));
    if bytes.len() < 1024 {
        return not("shorter than the header and parameter blocks");
    }
    if bytes[1] != 0x50 {
        return not("the header's second byte is not the C3D key 0x50");
    }
    let param_block = usize::from(bytes[0]);
    if param_block < 2 || bytes.len() < 512 * param_block {
        return not("the parameter section does not start after the header");
    }
    let p0 = 512 * (param_block - 1);
    let big_endian = match bytes[p0 + 3] {
        0x54 | 0x55 => false,
        0x56 => true,
        _ => return not("unknown processor type in the parameter section"),
    };
    let word = |k: usize| {
        let b = [bytes[2 * k], bytes[2 * k + 1]];
        usize::from(if big_endian {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        })
    };
    let (markers, first, last, data_block) = (word(1), word(3), word(4), word(8));
    if data_block <= param_block || bytes.len() < 512 * (data_block - 1) {
        return not("the data section does not start after the parameters, inside the file");
    }
    if last < first {
        return not("the last frame is before the first");
    }
    // c3dio allocates frames x markers points from these header words.
    let data_bytes = bytes.len() - 512 * (data_block - 1);
    if markers.saturating_mul(last - first + 1) > data_bytes {
        return not("the header's point count and frame range do not fit in the file");
    }
    // Each frame holds four values per point and the analog samples, as
    // 4-byte floats when the scale factor is negative, else 2-byte integers.
    let sign_byte = match bytes[p0 + 3] {
        0x54 => 15,
        0x55 => 13,
        _ => 12,
    };
    let value_bytes = if bytes[sign_byte] & 0x80 != 0 { 4 } else { 2 };
    let frames = last - first + 1;
    let need = frames
        .saturating_mul(4 * markers + word(2))
        .saturating_mul(value_bytes);
    if need > data_bytes {
        let per_frame = ((4 * markers + word(2)) * value_bytes).max(1);
        return Err(Error::msg(format!(
            "{name}: truncated C3D file: the header promises {frames} frames ({need} bytes of data), the file holds {data_bytes} bytes ({} whole frames)",
            data_bytes / per_frame
        )));
    }
    Ok(())
}

/// Reads the points of a C3D file into `theta` (rad) and `wrist_z` (m).
/// A marker with a negative residual (the C3D mark of an invalid point)
/// is missing in that frame; short runs of missing frames are filled
/// (noted), longer ones refused naming the frames (see `Table::fill_missing`).
///
/// c3dio 0.8 reports the residual from the low byte of the residual word,
/// scaled: in integer files as signed only when the word's sign bit (the
/// C3D invalid flag) is set, in floating-point files always as signed. The
/// usual invalid word, -1, so reads back negative in both; but a valid
/// floating-point point whose residual byte is 128-255 also reads negative
/// and is treated as missing here (c3dio keeps no raw word to tell them
/// apart). Its writer stores `MarkerPoint::residual / scale_factor` in that
/// byte, so a negative residual written with it reads back negative; note
/// that its `Points::scale_factor` is the magnitude (the writer itself
/// negates it in the header for floating point), a negative one there
/// flips the file's format flag and the frames are then misread.
pub fn read(path: &Path) -> Result<Table> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::msg(format!("{name}: cannot read: {e}")))?;
    read_bytes(&name, &bytes)
}

/// [`read`] on the bytes of a file named `name`.
pub fn read_bytes(name: &str, bytes: &[u8]) -> Result<Table> {
    let name = name.to_string();
    check_structure(&name, bytes)?;
    // c3dio 0.8 still indexes and unwraps inside parameter parsing; a panic
    // there on a malformed file becomes an error (with no panic text on
    // stderr) rather than taking msk down.
    let parsed =
        crate::panics::quietly(|| c3dio::C3d::from_bytes(bytes).map_err(|e| format!("{e:?}")));
    let c3d = match parsed {
        Ok(Ok(c)) => c,
        Ok(Err(e)) => {
            return Err(Error::msg(format!("{name}: not a readable C3D file: {e}")));
        }
        Err(panic) => {
            return Err(Error::msg(format!(
                "{name}: not a readable C3D file (its parameter or data section is malformed: {panic})"
            )));
        }
    };
    let pts = &c3d.points;
    let labels: Vec<String> = pts
        .labels
        .iter()
        .map(|l| {
            let l = l.trim();
            l.rsplit(':').next().unwrap_or(l).to_string()
        })
        .collect();
    let mut cols = [0usize; 7];
    for (k, m) in MARKERS.iter().enumerate() {
        cols[k] = labels.iter().position(|l| l == m).ok_or_else(|| {
            Error::msg(format!(
                "{name}: point `{m}` is missing (the thesis marker set needs {}; the file has {})",
                MARKERS.join(", "),
                labels.join(", ")
            ))
        })?;
    }
    let unit: String = pts.units.iter().collect::<String>().trim().to_string();
    let scale = match unit.as_str() {
        "mm" | "" => 1e-3,
        "m" => 1.0,
        "cm" => 1e-2,
        u => {
            return Err(Error::msg(format!(
                "{name}: POINT:UNITS `{u}` is not a length (wrong unit)"
            )));
        }
    };
    let rate = f64::from(pts.frame_rate);
    if !(rate > 0.0 && rate.is_finite()) {
        return Err(Error::msg(format!(
            "{name}: frame rate {rate} is not positive"
        )));
    }
    let frames = pts.points.rows();
    let mut times = Vec::with_capacity(frames);
    let mut theta = Vec::with_capacity(frames);
    let mut wz = Vec::with_capacity(frames);
    for f in 0..frames {
        times.push(f as f64 / rate);
        let mut m: [V3; 7] = [[0.0; 3]; 7];
        let mut missing = false;
        for (k, &c) in cols.iter().enumerate() {
            let Some(p) = pts.points.get(f, c) else {
                missing = true;
                continue;
            };
            if p.residual < 0.0 {
                missing = true;
            }
            for (mj, pj) in m[k].iter_mut().zip(p.point) {
                *mj = f64::from(pj) * scale;
            }
        }
        if missing {
            theta.push(f64::NAN);
            wz.push(f64::NAN);
        } else {
            theta.push(elbow_angle(&m));
            wz.push(m[5][2]);
        }
    }
    if times.is_empty() {
        return Err(Error::msg(format!("{name}: no frames")));
    }
    let mut t = Table {
        source: name,
        times,
        names: vec!["theta".into(), "wrist_z".into()],
        columns: vec![theta, wz],
        notes: vec![format!(
            "C3D at {rate} Hz; elbow angle from the thesis marker set (Eqns 5.5-5.10); rows are frames from 1"
        )],
        quantum: None,
    };
    // Frames, numbered from 1.
    t.fill_missing(&super::consecutive(1, t.len()))?;
    Ok(t)
}
