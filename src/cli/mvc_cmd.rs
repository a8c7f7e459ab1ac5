//! `msk mvc` (isometric MVC force-length, thesis chapter 6) and `msk fes`
//! (FES movement prediction and force scale, thesis chapter 7).

use super::{compile_file, stdout};
use crate::compile::Options;
use crate::compile::session::Session;
use crate::diag::{Error, Result};
use crate::mvc::{self, CurveKind, Direction, Rig, fes};
use crate::outfile::{Output, refuse_overlap};
use crate::units::Dim;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct MvcArgs {
    /// CSV with `angle [deg]`, `force [N]` (reading minus relaxed reference), optionally `force_sd [N]`, `angle_sd [deg]` and `note` (a reason to doubt the row: it is flagged `noted` and left out of the fits).
    pub data: PathBuf,
    /// The .msk model whose geometry gives moment arms and muscle lengths.
    #[arg(long)]
    pub model: PathBuf,
    #[arg(long)]
    pub subject: Option<String>,
    /// flexion (the muscle that decreases the coordinate) or extension.
    #[arg(long)]
    pub direction: String,
    /// Joint centre to where the hand presses the handle (e.g. 255mm).
    #[arg(long = "d-load")]
    pub d_load: String,
    /// Rig: axle to handle on cross arm A.
    #[arg(long = "d-cross-a")]
    pub d_cross_a: String,
    /// Rig: axle to down tube on cross arm B.
    #[arg(long = "d-cross-b", default_value = "495mm")]
    pub d_cross_b: String,
    /// The muscle (default: the one acting in the direction).
    #[arg(long)]
    pub muscle: Option<String>,
    /// The coordinate (default: the model's only one).
    #[arg(long)]
    pub coordinate: Option<String>,
    /// Angle standard deviation for rows without an `angle_sd` column (e.g. 1.87deg).
    #[arg(long = "angle-sd")]
    pub angle_sd: Option<String>,
    /// Flag rows whose moment arm is below this fraction of the largest.
    #[arg(long = "min-arm", default_value_t = 0.2)]
    pub min_arm: f64,
    /// Flag rows further than this many standard deviations from a curve through the others.
    #[arg(long = "outlier-z", default_value_t = 3.0)]
    pub outlier_z: f64,
    /// Override a model parameter: NAME=VALUE with a unit.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// A model parameter's SD, NAME=VALUE with a unit (repeatable), e.g. d11=3.2mm (thesis Tables 5.2, 6.2; tests/data/mvc/geometry.csv): propagated into length and force SDs reported apart from the measurement's.
    #[arg(long = "param-sd", value_name = "NAME=VALUE")]
    pub param_sd: Vec<String>,
    /// Fit a force-length curve to the unflagged rows: gaussian or sarcomere.
    #[arg(long)]
    pub fit: Option<String>,
    /// With --fit: write the model with the fitted curve declared on the muscle.
    #[arg(long = "write", value_name = "OUT.msk")]
    pub write: Option<PathBuf>,
    /// Plot force against length, raw and normalised (SVG).
    #[arg(long = "plot", value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Print the table as CSV.
    #[arg(long)]
    pub csv: bool,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct FesArgs {
    /// The .msk model with the FES experiment.
    #[arg(long)]
    pub model: PathBuf,
    #[arg(long)]
    pub subject: Option<String>,
    /// The FES movement experiment (e.g. fes_p1).
    #[arg(long)]
    pub experiment: String,
    /// Override a parameter: NAME=VALUE with a unit.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// Isometric FES: joint angle of the measurement.
    #[arg(long = "iso-angle")]
    pub iso_angle: Option<String>,
    /// Isometric FES: force-plate reading minus reference (e.g. -8.03N).
    #[arg(long = "iso-force", allow_hyphen_values = true)]
    pub iso_force: Option<String>,
    #[arg(long = "iso-force-sd")]
    pub iso_force_sd: Option<String>,
    #[arg(long = "d-load")]
    pub d_load: Option<String>,
    #[arg(long = "d-cross-a")]
    pub d_cross_a: Option<String>,
    #[arg(long = "d-cross-b", default_value = "495mm")]
    pub d_cross_b: String,
    /// Measured start angle and its standard deviation (Table 7.5).
    #[arg(long = "measured-start")]
    pub measured_start: Option<String>,
    #[arg(long = "measured-start-sd", default_value = "0deg")]
    pub measured_start_sd: String,
    /// Measured angle under stimulation and its standard deviation: fits the scale.
    #[arg(long = "measured-angle")]
    pub measured_angle: Option<String>,
    #[arg(long = "measured-angle-sd")]
    pub measured_angle_sd: Option<String>,
    /// Measured trajectory CSV (`time`, coordinate column): fits the scale.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Also simulate with this scale factor (repeatable), e.g. the thesis's 0.066.
    #[arg(long = "compare-scale")]
    pub compare: Vec<f64>,
    /// The thesis's own simulated steady angle at a force scale, SCALE=ANGLE (repeatable), e.g. 1=7.15deg: shown beside msk's.
    #[arg(long = "thesis-sim", value_name = "SCALE=ANGLE")]
    pub thesis_sim: Vec<String>,
    /// Simulated span (default: the experiment's duration).
    #[arg(long = "t-end")]
    pub t_end: Option<String>,
    /// Plot the time courses (SVG).
    #[arg(long = "plot", value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// A value with a unit of dimension `dim` (a bare number is SI).
pub fn quantity(flag: &str, text: &str, dim: Dim) -> Result<f64> {
    let (v, u) = crate::syntax::parse_quantity(text)
        .map_err(|e| Error::msg(format!("{flag} {text}: {e}")))?;
    if let Some(u) = u
        && !u.dim.compatible(dim)
    {
        return Err(Error::msg(format!(
            "{flag} {text}: expected a value in {}, found {}",
            crate::units::si_name(dim),
            u.text
        )));
    }
    if !v.is_finite() {
        return Err(Error::msg(format!("{flag} {text}: not a finite number")));
    }
    Ok(v)
}

/// A standard deviation: a quantity that must not be negative.
pub fn sd_quantity(flag: &str, text: &str, dim: Dim) -> Result<f64> {
    let v = quantity(flag, text, dim)?;
    if v < 0.0 {
        return Err(Error::msg(format!(
            "{flag} {text}: a standard deviation must not be negative"
        )));
    }
    Ok(v)
}

pub fn mvc(a: &MvcArgs) -> Result<()> {
    let direction = Direction::parse(&a.direction)?;
    let rig = Rig {
        d_load: quantity("--d-load", &a.d_load, Dim::LENGTH)?,
        d_cross_a: quantity("--d-cross-a", &a.d_cross_a, Dim::LENGTH)?,
        d_cross_b: quantity("--d-cross-b", &a.d_cross_b, Dim::LENGTH)?,
    };
    let mut outputs = Vec::new();
    if let Some(p) = &a.write {
        outputs.push(Output {
            flag: "--write",
            path: p,
        });
    }
    if let Some(p) = &a.plot {
        outputs.push(Output {
            flag: "--plot",
            path: p,
        });
    }
    refuse_overlap(&outputs, &[&a.data, &a.model])?;
    if a.write.is_some() && a.fit.is_none() {
        return Err(Error::msg("--write needs --fit gaussian|sarcomere"));
    }
    if !((0.0..1.0).contains(&a.min_arm) && a.outlier_z > 0.0) {
        return Err(Error::msg(
            "--min-arm must lie in [0, 1) and --outlier-z be positive",
        ));
    }
    let data = mvc::read_csv(&a.data)?;
    // Only the geometry is used: the checker's warnings about dynamics
    // (inertia tables, start states) are not this command's business.
    let session = Session::from_path(&a.model)?;
    let c = session.variant(
        a.subject.as_deref(),
        None,
        &super::parse_sets("--set", &a.sets)?,
    )?;
    let mut opts = mvc::Options::new(direction, rig);
    opts.muscle = a.muscle.clone();
    opts.coordinate = a.coordinate.clone();
    opts.min_arm_fraction = a.min_arm;
    opts.outlier_z = a.outlier_z;
    if let Some(s) = &a.angle_sd {
        opts.angle_sd = sd_quantity("--angle-sd", s, Dim::ANGLE)?;
    }
    opts.fit = a.fit.as_deref().map(CurveKind::parse).transpose()?;
    opts.source = Some(a.data.display().to_string());
    for t in &a.param_sd {
        let (name, v) = crate::syntax::split_assignment(t).ok_or_else(|| {
            Error::msg(format!(
                "--param-sd {t}: expected NAME=VALUE, e.g. d11=3.2mm"
            ))
        })?;
        let name = name.trim();
        let i = c.model.param_index(name).ok_or_else(|| {
            Error::msg(format!(
                "--param-sd {t}: no parameter `{name}` in the model"
            ))
        })?;
        let sd = sd_quantity(
            &format!("--param-sd {name}"),
            v.trim(),
            c.model.params[i].unit.dim,
        )?;
        opts.param_sd.push((name.to_string(), sd));
    }
    let an = mvc::analyse(&c, &data, &opts)?;
    if let Some(p) = &a.plot {
        let label = an.subject.clone().unwrap_or_default();
        crate::report::plot::write_svg(p, &super::mvc_plot::analysis_panels(&an, &label))?;
    }
    if let (Some(path), Some(fit)) = (&a.write, &an.fit) {
        let what = format!(
            "{} {} MVC of {}",
            an.subject.as_deref().unwrap_or("the subject"),
            direction.name(),
            a.data.display()
        );
        let text = mvc::write_fitted(&session, &an.muscle, fit, &what)?;
        crate::report::write_file(path, &text)?;
    }
    if a.json {
        let s = serde_json::to_string(&an).map_err(|e| Error::msg(format!("JSON: {e}")))?;
        stdout(&format!("{s}\n"))
    } else if a.csv {
        stdout(&an.csv())
    } else {
        stdout(&an.text())
    }
}

/// The SD that weighs the scale fit: zero would make it a division by 0.
fn positive_sd(flag: &str, text: &str) -> Result<f64> {
    let v = sd_quantity(flag, text, Dim::ANGLE)?;
    if v == 0.0 {
        return Err(Error::msg(format!(
            "{flag} {text}: must be positive (it weighs the fit)"
        )));
    }
    Ok(v)
}

pub fn fes(a: &FesArgs) -> Result<()> {
    if let Some(p) = &a.plot {
        let mut inputs = vec![a.model.as_path()];
        inputs.extend(a.data.as_deref());
        let out = [Output {
            flag: "--plot",
            path: p,
        }];
        refuse_overlap(&out, &inputs)?;
    }
    let c = compile_file(
        &a.model,
        &Options {
            subject: a.subject.clone(),
            experiment: Some(a.experiment.clone()),
            sets: super::parse_sets("--set", &a.sets)?,
        },
    )?;
    let mut opts = fes::Options::default();
    if let Some(t) = &a.t_end {
        opts.t_end = Some(super::parse_time("--t-end", t)?);
    }
    opts.isometric = match (&a.iso_angle, &a.iso_force) {
        (Some(ang), Some(f)) => {
            let need = |flag: &str, v: &Option<String>| -> Result<f64> {
                let v = v
                    .as_ref()
                    .ok_or_else(|| Error::msg(format!("--iso-force needs {flag}")))?;
                quantity(flag, v, Dim::LENGTH)
            };
            Some(fes::Isometric {
                angle: quantity("--iso-angle", ang, Dim::ANGLE)?,
                measured: quantity("--iso-force", f, Dim::FORCE)?,
                measured_sd: match &a.iso_force_sd {
                    Some(s) => sd_quantity("--iso-force-sd", s, Dim::FORCE)?,
                    None => 0.0,
                },
                rig: Rig {
                    d_load: need("--d-load", &a.d_load)?,
                    d_cross_a: need("--d-cross-a", &a.d_cross_a)?,
                    d_cross_b: quantity("--d-cross-b", &a.d_cross_b, Dim::LENGTH)?,
                },
            })
        }
        (None, None) => None,
        _ => {
            return Err(Error::msg(
                "--iso-angle and --iso-force go together (with --d-load and --d-cross-a)",
            ));
        }
    };
    opts.measured = match &a.measured_angle {
        Some(m) => {
            let sd = a.measured_angle_sd.as_ref().ok_or_else(|| {
                Error::msg("--measured-angle needs --measured-angle-sd (it weighs the fit)")
            })?;
            let start = match &a.measured_start {
                Some(s) => quantity("--measured-start", s, Dim::ANGLE)?,
                None => f64::NAN,
            };
            Some(fes::Measured {
                start,
                start_sd: sd_quantity("--measured-start-sd", &a.measured_start_sd, Dim::ANGLE)?,
                steady: quantity("--measured-angle", m, Dim::ANGLE)?,
                steady_sd: positive_sd("--measured-angle-sd", sd)?,
            })
        }
        None => None,
    };
    if let Some(p) = &a.data {
        let text = std::fs::read_to_string(p)
            .map_err(|e| Error::msg(format!("{}: cannot read: {e}", p.display())))?;
        let coord = c
            .model
            .states
            .first()
            .map(|s| s.name.clone())
            .unwrap_or_default();
        opts.trajectory = Some(
            fes::parse_trajectory(&text, &coord)
                .map_err(|e| Error::msg(format!("{}: {}", p.display(), e.message())))?,
        );
    }
    opts.compare = a
        .compare
        .iter()
        .map(|s| (format!("compared scale {s}"), *s))
        .collect();
    for t in &a.thesis_sim {
        let (sc, ang) = crate::syntax::split_assignment(t).ok_or_else(|| {
            Error::msg(format!(
                "--thesis-sim {t}: expected SCALE=ANGLE, e.g. 1=7.15deg"
            ))
        })?;
        let scale: f64 = sc
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite() && *v >= 0.0)
            .ok_or_else(|| {
                Error::msg(format!(
                    "--thesis-sim {t}: the scale `{sc}` is not a non-negative number"
                ))
            })?;
        opts.thesis
            .push((scale, quantity("--thesis-sim", ang.trim(), Dim::ANGLE)?));
    }
    let r = fes::run(&c, &opts)?;
    if let Some(p) = &a.plot {
        crate::report::plot::write_svg(p, &[super::mvc_plot::fes_panel(&r)])?;
    }
    if a.json {
        let s = serde_json::to_string(&r).map_err(|e| Error::msg(format!("JSON: {e}")))?;
        stdout(&format!("{s}\n"))
    } else {
        stdout(&r.text())
    }
}
