//! The demo's FMU step: the elbow of the exp3 trial as an FMI 2.0
//! Co-Simulation FMU, run by msk's own host and, where Python with fmpy is
//! present, by fmpy, each compared with the simulation of the step before.

use super::demo::{Ctx, Outcome};
use crate::diag::{Error, Result};
use crate::fmi::{host, package};
use crate::report::Section;
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

/// The trial the FMU is built for.
const TRIAL: &str = "exp3";

/// A Python interpreter that can import fmpy: $MSK_PYTHON, else `.venv`
/// of the working folder (.ci/setup makes it in the repository), else
/// `python3` on the PATH.
fn python_with_fmpy() -> Option<PathBuf> {
    let candidates = [
        std::env::var_os("MSK_PYTHON").map(PathBuf::from),
        Some(PathBuf::from(".venv/bin/python")),
        Some(PathBuf::from("python3")),
    ];
    candidates.into_iter().flatten().find(|p| {
        Command::new(p)
            .args(["-c", "import fmpy"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false)
    })
}

const FMPY_SCRIPT: &str = r#"
import sys, csv, fmpy
fmu, out, t_end, dt = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
r = fmpy.simulate_fmu(fmu, stop_time=t_end, output_interval=dt, output=['theta'])
with open(out, 'w', newline='') as f:
    w = csv.writer(f)
    w.writerow(['time', 'theta'])
    for row in r:
        w.writerow([repr(float(row['time'])), repr(float(row['theta']))])
"#;

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

pub fn fmu_step(cx: &mut Ctx) -> Result<Outcome> {
    let trial = cx
        .runs
        .iter()
        .find(|r| r.name == TRIAL)
        .ok_or_else(|| Error::msg(format!("fmu: the simulation step did not run `{TRIAL}`")))?;
    let reference = trial.column("theta")?;
    let times = trial.run.times.clone();
    let t_end = times.last().copied().unwrap_or(2.0);
    let dt = if times.len() > 1 {
        times[1] - times[0]
    } else {
        0.005
    };
    let path = cx.out.join(format!("elbow_{TRIAL}.fmu"));
    let built = package::build_with(&trial.compiled.model, &package::load_runtime()?, &path)?;
    let mut section = Section::new("");
    section.text(format!(
        "`msk build models/elbow.msk --experiment {TRIAL}` wrote `{}`: an FMI 2.0 Co-Simulation FMU \
         of {} with {} variables, GUID {}, its binary the prebuilt runtime (no C compiler involved). Run on the \
         simulation's {:.0} ms grid for {t_end} s, it is compared below with the simulation of the previous \
         step (one integration, no communication points).",
        path.file_name()
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_default(),
        package::human_size(built.bytes),
        built.n_variables,
        built.guid,
        dt * 1e3
    ));
    let mut rows = Vec::new();
    // msk's own FMI host.
    let t0 = Instant::now();
    let fmu = host::Fmu::open(&path)?;
    let r = host::run(&fmu, &[], Some(t_end), Some(dt), None)?;
    let host_ms = t0.elapsed().as_secs_f64() * 1e3;
    let col = r
        .names
        .iter()
        .position(|n| n == "theta")
        .ok_or_else(|| Error::msg("fmu: the FMU has no output `theta`"))?;
    let theta: Vec<f64> = r.rows.iter().map(|row| row[col]).collect();
    let d_host = max_diff(&theta, &reference);
    rows.push(vec![
        "msk run (libloading host)".to_string(),
        format!("{d_host:.2e}"),
        format!("{host_ms:.1} ms"),
    ]);
    let mut summary = format!("{TRIAL} FMU: host max |dtheta| {d_host:.1e} rad");
    // fmpy, when it is installed.
    match python_with_fmpy() {
        Some(py) => {
            let csv_out = cx.out.join(format!("sim/{TRIAL}_fmpy.csv"));
            let t0 = Instant::now();
            let o = Command::new(&py)
                .args(["-c", FMPY_SCRIPT])
                .arg(&path)
                .arg(&csv_out)
                .arg(format!("{t_end}"))
                .arg(format!("{dt}"))
                .output()
                .map_err(|e| Error::msg(format!("fmu: cannot run {}: {e}", py.display())))?;
            let py_ms = t0.elapsed().as_secs_f64() * 1e3;
            if !o.status.success() {
                return Err(Error::msg(format!(
                    "fmu: fmpy failed: {}",
                    String::from_utf8_lossy(&o.stderr)
                )));
            }
            let text = std::fs::read_to_string(&csv_out)
                .map_err(|e| Error::msg(format!("{}: {e}", csv_out.display())))?;
            let theta: Vec<f64> = text
                .lines()
                .skip(1)
                .filter_map(|l| l.split(',').nth(1)?.trim().parse().ok())
                .collect();
            if theta.len() != reference.len() {
                return Err(Error::msg(format!(
                    "fmu: fmpy returned {} samples, the simulation {}",
                    theta.len(),
                    reference.len()
                )));
            }
            let d_py = max_diff(&theta, &reference);
            rows.push(vec![
                "fmpy simulate_fmu".to_string(),
                format!("{d_py:.2e}"),
                format!("{py_ms:.0} ms (with interpreter start)"),
            ]);
            summary.push_str(&format!(", fmpy {d_py:.1e} rad"));
        }
        None => {
            section.text(
                "fmpy is not installed for any Python found (set MSK_PYTHON or run `bash .ci/setup`), \
                 so only msk's own host ran the FMU.",
            );
        }
    }
    section.table(
        vec![
            "FMI master".into(),
            "max |theta - theta_simulate| (rad)".into(),
            "wall time".into(),
        ],
        rows,
    );
    section.text(
        "The differences are of the integrator's tolerance (rtol 1e-8): the FMU restarts its integration \
         at every communication point, `msk simulate` integrates the whole trial at once.",
    );
    Ok(Outcome {
        section,
        summary,
        error: None,
    })
}
