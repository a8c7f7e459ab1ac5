//! `msk fit` and `msk diagnose` (contracts in docs/design.md).

use crate::compile::session::Session;
use crate::data::{self, LoadOptions};
use crate::diag::{Error, Result};
use crate::diagnose::{self, DiagnoseOptions};
use crate::fit::{FitOptions, FitResult, Objective, Optimizer, Problem, Seeds, TrialSpec};
use crate::outfile::{Output, refuse_overlap};
use crate::report::plot::{self, Panel, Series};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Debug, Clone)]
pub struct FitArgs {
    /// The .msk model file.
    pub file: PathBuf,
    /// Measured data: FILE, FILE@EXPERIMENT, FILE#PACKET@EXPERIMENT (repeatable).
    #[arg(long = "data", value_name = "FILE[@EXPERIMENT]")]
    pub data: Vec<String>,
    /// A TOML file listing trials ([[trial]] data, experiment, set, label, packet, sync, average).
    #[arg(long)]
    pub trials: Option<PathBuf>,
    #[arg(long)]
    pub subject: Option<String>,
    /// The experiment of --data files given without @EXPERIMENT.
    #[arg(long)]
    pub experiment: Option<String>,
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// Parameters to estimate (default: the model's `estimate` declarations).
    #[arg(long, value_delimiter = ',')]
    pub estimate: Vec<String>,
    /// Estimated parameters that take a value per trial (e.g. start states).
    #[arg(long = "per-trial", value_delimiter = ',')]
    pub per_trial: Vec<String>,
    /// Time window after the release, `T` or `T0..T1` (default: the experiment's duration).
    #[arg(long)]
    pub window: Option<String>,
    /// lsq (least squares, Levenberg-Marquardt) or mae (thesis, Nelder-Mead).
    #[arg(long, default_value = "lsq")]
    pub objective: String,
    /// lm or nelder-mead (default: lm for lsq, nelder-mead for mae).
    #[arg(long)]
    pub method: Option<String>,
    /// global (earlier values, the thesis seeds and a space-filling design until two starts
    /// agree on the best objective), guess, thesis (three seeds, then restarts to 3 s.f.)
    /// or a number of spread starts.
    #[arg(long, default_value = "global")]
    pub seeds: String,
    /// Synchronise motion-capture data to the release (thesis 5.4).
    #[arg(long)]
    pub sync: bool,
    #[arg(long, default_value_t = 1e-9)]
    pub rtol: f64,
    /// Write an SVG of measured vs simulated and the residual.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Error surface over two estimated parameters, P1,P2 (needs --plot: written beside it as error_surface.svg).
    #[arg(long, value_delimiter = ',')]
    pub surface: Vec<String>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug, Clone)]
pub struct DiagnoseArgs {
    #[command(flatten)]
    pub fit: FitArgs,
    /// Write the augmented model here.
    #[arg(short = 'o', long = "output")]
    pub out: Option<PathBuf>,
    /// At most this many effects are added.
    #[arg(long = "max-effects", default_value_t = 3)]
    pub max_effects: usize,
}

#[derive(serde::Deserialize)]
struct TrialsFile {
    #[serde(default)]
    trial: Vec<TrialEntry>,
}

#[derive(serde::Deserialize)]
struct TrialEntry {
    data: Option<String>,
    #[serde(default)]
    average: Vec<String>,
    experiment: Option<String>,
    #[serde(default)]
    set: Vec<String>,
    label: Option<String>,
    packet: Option<usize>,
    #[serde(default)]
    sync: bool,
}

fn parse_window(w: &str) -> Result<(f64, f64)> {
    let time = |s: &str| -> Result<f64> {
        let (v, u) = crate::syntax::parse_quantity(s)
            .map_err(|e| Error::msg(format!("--window {w}: {e}")))?;
        if let Some(u) = u
            && !u.dim.compatible(crate::units::Dim::TIME)
        {
            return Err(Error::msg(format!("--window {w}: `{s}` is not a time")));
        }
        Ok(v)
    };
    match w.split_once("..") {
        Some((a, b)) => Ok((time(a)?, time(b)?)),
        None => Ok((0.0, time(w)?)),
    }
}

/// Splits `FILE#PACKET@EXPERIMENT`.
fn parse_data_arg(s: &str) -> (String, Option<usize>, Option<String>) {
    let (file, exp) = match s.rsplit_once('@') {
        Some((f, e)) if !e.contains('/') => (f.to_string(), Some(e.to_string())),
        _ => (s.to_string(), None),
    };
    match file.rsplit_once('#') {
        Some((f, p)) if p.parse::<usize>().is_ok() => (f.to_string(), p.parse().ok(), exp),
        _ => (file, None, exp),
    }
}

fn angle_name(session: &Session, subject: &Option<String>) -> Option<String> {
    let c = session.variant(subject.as_deref(), None, &[]).ok()?;
    c.model.states.first().map(|s| s.name.clone())
}

/// The trials of the command line.
pub fn trial_specs(a: &FitArgs, session: &Session) -> Result<Vec<TrialSpec>> {
    let angle = angle_name(session, &a.subject);
    let mut specs = Vec::new();
    let load = |path: &Path, packet: Option<usize>, sync: bool| {
        data::load(
            path,
            &LoadOptions {
                angle_name: angle.clone(),
                packet,
                sync,
            },
        )
    };
    for d in &a.data {
        let (file, packet, exp) = parse_data_arg(d);
        let (table, units) = load(Path::new(&file), packet, a.sync)?;
        let experiment = exp.or(a.experiment.clone());
        specs.push(TrialSpec {
            label: match (&experiment, packet) {
                (Some(e), Some(p)) => format!("{e}#{p}"),
                (Some(e), None) if a.data.len() > 1 => format!("{e}:{}", specs.len() + 1),
                (Some(e), None) => e.clone(),
                (None, Some(p)) => format!("packet{p}"),
                (None, None) => format!("trial{}", specs.len() + 1),
            },
            table,
            units,
            experiment,
            sets: vec![],
        });
    }
    if let Some(t) = &a.trials {
        let text = std::fs::read_to_string(t)
            .map_err(|e| Error::msg(format!("{}: cannot read: {e}", t.display())))?;
        let tf: TrialsFile =
            toml::from_str(&text).map_err(|e| Error::msg(format!("{}: {e}", t.display())))?;
        let dir = t.parent().unwrap_or(Path::new("."));
        for (i, e) in tf.trial.iter().enumerate() {
            let mut files: Vec<String> = e.average.clone();
            if let Some(d) = &e.data {
                files.insert(0, d.clone());
            }
            if files.is_empty() {
                return Err(Error::msg(format!(
                    "{}: trial {}: no `data` (or `average`) file",
                    t.display(),
                    i + 1
                )));
            }
            let mut tables = Vec::new();
            let mut units = Vec::new();
            for f in &files {
                let (tb, u) = load(&dir.join(f), e.packet, e.sync || a.sync)?;
                tables.push(tb);
                units = u;
            }
            let table = if tables.len() == 1 {
                tables.remove(0)
            } else {
                data::average(&tables)?
            };
            let label = e
                .label
                .clone()
                .or(e.experiment.clone())
                .unwrap_or_else(|| format!("trial{}", i + 1));
            let sets = super::parse_sets(&format!("trial {label}: set"), &e.set)?;
            specs.push(TrialSpec {
                label,
                table,
                units,
                experiment: e.experiment.clone().or(a.experiment.clone()),
                sets,
            });
        }
    }
    if specs.is_empty() {
        return Err(Error::msg(
            "no data: give --data FILE[@EXPERIMENT] or --trials T.toml",
        ));
    }
    require_experiments(&specs, session)?;
    // Labels must be unique (per-trial parameters are named after them).
    for i in 0..specs.len() {
        if specs[..i].iter().any(|s| s.label == specs[i].label) {
            specs[i].label = format!("{}:{}", specs[i].label, i + 1);
        }
    }
    Ok(specs)
}

/// With several experiments in the model, every trial must name one:
/// falling back to the default would fit against the wrong settings.
fn require_experiments(specs: &[TrialSpec], session: &Session) -> Result<()> {
    let Some(unbound) = specs.iter().find(|s| s.experiment.is_none()) else {
        return Ok(());
    };
    let names = session.experiments();
    if names.len() <= 1 {
        return Ok(());
    }
    Err(Error::msg(format!(
        "trial `{}` ({}) names no experiment, and `{}` has {}: {}",
        unbound.label,
        unbound.table.source,
        session.source().name,
        names.len(),
        names.join(", ")
    ))
    .with_help(
        "bind each data file to its experiment: --data FILE@EXPERIMENT, --experiment E, or `experiment = ...` in the trials file",
    ))
}

pub fn fit_options(a: &FitArgs) -> Result<FitOptions> {
    let objective = match a.objective.as_str() {
        "lsq" | "least-squares" => Objective::LeastSquares,
        "mae" => Objective::Mae,
        o => return Err(Error::msg(format!("--objective {o}: use lsq or mae"))),
    };
    let optimizer = match a.method.as_deref() {
        Some("lm") => Optimizer::LevenbergMarquardt,
        Some("nelder-mead" | "nm") => Optimizer::NelderMead,
        Some(m) => return Err(Error::msg(format!("--method {m}: use lm or nelder-mead"))),
        None if objective == Objective::Mae => Optimizer::NelderMead,
        None => Optimizer::LevenbergMarquardt,
    };
    if optimizer == Optimizer::LevenbergMarquardt && objective == Objective::Mae {
        return Err(Error::msg(
            "--objective mae with --method lm: LM minimises squares; use --method nelder-mead for the MAE",
        ));
    }
    let seeds = match a.seeds.as_str() {
        "global" => Seeds::Global {
            first: Vec::new(),
            max_starts: crate::fit::GLOBAL_MAX_STARTS,
        },
        "guess" => Seeds::Guess,
        "thesis" => Seeds::Thesis,
        n => match n.parse::<usize>() {
            Ok(k) if k >= 1 => Seeds::Spread(k),
            _ => {
                return Err(Error::msg(format!(
                    "--seeds {n}: use global, guess, thesis or a number of starts"
                )));
            }
        },
    };
    for (flag, list) in [
        ("--estimate", &a.estimate),
        ("--surface", &a.surface),
        ("--per-trial", &a.per_trial),
    ] {
        if let Some((_, n)) = list
            .iter()
            .enumerate()
            .find(|(i, n)| list[..*i].contains(n))
        {
            return Err(Error::msg(format!(
                "{flag} {}: `{n}` is named twice",
                list.join(",")
            )));
        }
    }
    if !a.surface.is_empty() && a.surface.len() != 2 {
        return Err(Error::msg(format!(
            "--surface {}: takes two parameter names, P1,P2",
            a.surface.join(",")
        )));
    }
    if let Some(p) = &a.plot {
        check_svg(p)?;
    }
    if !(a.rtol > 0.0 && a.rtol < 1e-3) {
        return Err(Error::msg(format!(
            "--rtol {}: must lie in (0, 1e-3)",
            a.rtol
        )));
    }
    Ok(FitOptions {
        subject: a.subject.clone(),
        sets: super::parse_sets("--set", &a.sets)?,
        estimate: if a.estimate.is_empty() {
            None
        } else {
            Some(a.estimate.clone())
        },
        per_trial: a.per_trial.clone(),
        window: a.window.as_deref().map(parse_window).transpose()?,
        rtol: a.rtol,
        objective,
        optimizer,
        seeds,
        progress: progress_display(a, false),
        max_iter: 100,
    })
}

/// The plots are SVG only: any other extension would get SVG content.
fn check_svg(p: &Path) -> Result<()> {
    let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
    if ext.eq_ignore_ascii_case("svg") {
        return Ok(());
    }
    Err(Error::msg(format!(
        "--plot {}: plots are written as SVG; name the file `.svg`",
        p.display()
    )))
}

/// Progress only on a terminal's stderr, and never next to JSON output.
/// Where progress goes: to the receiver of the program running the command
/// (inproc), else to a spinner on a terminal's stderr.
fn progress_display(a: &FitArgs, ticking: bool) -> Option<crate::progress::Progress> {
    super::inproc::progress().or_else(|| show_progress(a).then(|| super::spinner(ticking)))
}

fn show_progress(a: &FitArgs) -> bool {
    use std::io::IsTerminal;
    !a.json && std::io::stderr().is_terminal()
}

fn read_source(p: &Path) -> Result<std::sync::Arc<crate::diag::Source>> {
    super::inproc::read_model(p)
}

/// Measured vs simulated and the residual, one pair of panels per trial.
pub fn plot_fit(path: &Path, pb: &Problem, x: &[f64]) -> Result<()> {
    plot_fits(path, &[("simulated", pb, x)])
}

/// Measured vs each labelled fit (`diagnose`: before and after) and each
/// fit's residual, one pair of panels per trial and column. The problems
/// share their trials; only their models and estimates differ.
pub fn plot_fits(path: &Path, fits: &[(&str, &Problem, &[f64])]) -> Result<()> {
    let Some((_, first, _)) = fits.first() else {
        return Ok(());
    };
    let mut preds = Vec::new();
    for (_, pb, x) in fits {
        let per_trial: Vec<Vec<Vec<f64>>> = (0..pb.trials.len())
            .map(|k| pb.predict(k, x))
            .collect::<Result<_>>()?;
        preds.push(per_trial);
    }
    let mut panels = Vec::new();
    for (k, t) in first.trials.iter().enumerate() {
        for (c, col) in t.columns.iter().enumerate() {
            let pts = |v: &[f64]| t.times.iter().copied().zip(v.iter().copied()).collect();
            let unit = crate::units::si_name(col.dim);
            let mut series = vec![Series {
                label: "measured".into(),
                points: pts(&col.measured),
            }];
            let mut residuals = Vec::new();
            for ((label, _, _), pred) in fits.iter().zip(&preds) {
                let Some(p) = pred.get(k).and_then(|p| p.get(c)) else {
                    continue;
                };
                series.push(Series {
                    label: (*label).into(),
                    points: pts(p),
                });
                let resid: Vec<f64> = p.iter().zip(&col.measured).map(|(s, m)| s - m).collect();
                residuals.push(Series {
                    label: format!("residual {label}"),
                    points: pts(&resid),
                });
            }
            panels.push(Panel {
                title: format!("{}: {}", t.label, col.data),
                x_label: "time (s)".into(),
                y_label: format!("{} ({unit})", col.data),
                series,
                refs: vec![],
            });
            panels.push(Panel {
                title: format!("{}: residual (simulated - measured)", t.label),
                x_label: "time (s)".into(),
                y_label: format!("residual ({unit})"),
                series: residuals,
                refs: vec![(0.0, String::new())],
            });
        }
    }
    plot::write_svg(path, &panels)
}

/// The error surface over two parameters (thesis Fig 5.12), as SVG.
pub fn plot_surface(path: &Path, pb: &Problem, res: &FitResult, names: &[String]) -> Result<()> {
    if names.len() != 2 {
        return Err(Error::msg("--surface takes two parameter names, P1,P2"));
    }
    let idx = |n: &str| {
        pb.vars.iter().position(|v| v.name == n).ok_or_else(|| {
            Error::msg(format!(
                "--surface {n}: `{n}` is not an estimated parameter"
            ))
        })
    };
    let (a, b) = (idx(&names[0])?, idx(&names[1])?);
    let range = |i: usize| {
        let v = &pb.vars[i];
        let x = res.x[i];
        let lo = if v.lower.is_finite() {
            v.lower
        } else {
            x - v.scale
        };
        let hi = if v.upper.is_finite() {
            v.upper.min(lo + 4.0 * (x - lo).abs().max(v.scale * 0.05))
        } else {
            x + v.scale
        };
        (lo, hi)
    };
    let s = pb.surface(&res.x, a, b, range(a), range(b), 21);
    plot::write_heatmap(
        path,
        &format!(
            "error surface ({}), other parameters at the fit",
            match pb.objective {
                Objective::Mae => "MAE",
                Objective::LeastSquares => "0.5 sum of squares",
            }
        ),
        &s.x_name,
        &s.y_name,
        &s.xs,
        &s.ys,
        &s.z,
        Some((res.x[a], res.x[b])),
    )
}

/// Where `--surface` writes: beside `--plot`, which it needs (a file the
/// user did not name is never written).
fn surface_path(a: &FitArgs) -> Result<Option<PathBuf>> {
    if a.surface.is_empty() {
        return Ok(None);
    }
    match &a.plot {
        Some(p) => Ok(Some(p.with_file_name("error_surface.svg"))),
        None => Err(Error::msg(format!(
            "--surface {}: needs --plot FILE.svg (the surface is written beside it, as error_surface.svg)",
            a.surface.join(",")
        ))),
    }
}

/// The files a fit reads: the model, the trials file and every data file.
fn input_paths(a: &FitArgs) -> Vec<PathBuf> {
    let mut v = vec![a.file.clone()];
    v.extend(a.data.iter().map(|d| PathBuf::from(parse_data_arg(d).0)));
    if let Some(t) = &a.trials {
        v.push(t.clone());
        let dir = t.parent().unwrap_or(Path::new("."));
        let listed = std::fs::read_to_string(t)
            .ok()
            .and_then(|text| toml::from_str::<TrialsFile>(&text).ok());
        for e in listed.map(|f| f.trial).unwrap_or_default() {
            v.extend(e.data.iter().chain(&e.average).map(|f| dir.join(f)));
        }
    }
    v
}

/// Refuses, before any work, outputs that are inputs or one another.
fn refuse_overwrites(a: &FitArgs, out: Option<&Path>) -> Result<()> {
    let surface = surface_path(a)?;
    let mut outputs = Vec::new();
    if let Some(o) = out {
        outputs.push(Output {
            flag: "-o",
            path: o,
        });
    }
    if let Some(p) = &a.plot {
        outputs.push(Output {
            flag: "--plot",
            path: p,
        });
    }
    if let Some(s) = &surface {
        outputs.push(Output {
            flag: "--surface",
            path: s,
        });
    }
    let inputs = input_paths(a);
    let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    refuse_overlap(&outputs, &inputs)
}

pub fn fit(a: &FitArgs) -> Result<()> {
    let session = Session::new(read_source(&a.file)?)?;
    let specs = trial_specs(a, &session)?;
    let opts = fit_options(a)?;
    refuse_overwrites(a, None)?;
    let pb = Problem::new(&session, &specs, &opts)?;
    let res = pb.fit(&opts)?;
    if let Some(p) = &a.plot {
        plot_fit(p, &pb, &res.x)?;
    }
    if let Some(path) = surface_path(a)? {
        plot_surface(&path, &pb, &res, &a.surface)?;
    }
    if a.json {
        super::stdout(&format!("{}\n", res.to_json()))
    } else {
        let mut s = res.text();
        for t in &specs {
            for n in &t.table.notes {
                s.push_str(&format!("  data {}: {n}\n", t.label));
            }
        }
        super::stdout(&s)
    }
}

pub fn diagnose(a: &DiagnoseArgs) -> Result<()> {
    let session = Session::new(read_source(&a.fit.file)?)?;
    let specs = trial_specs(&a.fit, &session)?;
    let mut fo = fit_options(&a.fit)?;
    refuse_overwrites(&a.fit, a.out.as_deref())?;
    // One indicator for the whole diagnosis rather than one per refit.
    fo.progress = None;
    let progress = progress_display(&a.fit, true);
    let opts = DiagnoseOptions {
        fit: fo,
        max_effects: a.max_effects,
        progress,
        ..DiagnoseOptions::default()
    };
    let d = diagnose::diagnose(&session, &specs, &opts);
    if let Some(b) = &opts.progress {
        b.finish_and_clear();
    }
    let d = d?;
    if let Some(o) = &a.out {
        crate::outfile::write(o, &d.augmented)?;
    }
    if let Some(p) = &a.fit.plot {
        let augmented = Session::from_text(a.fit.file.display().to_string(), d.augmented.clone())?;
        let mut fo = opts.fit.clone();
        if let Some(list) = &mut fo.estimate {
            for p in &d.fit.params {
                if !list.contains(&p.param) {
                    list.push(p.param.clone());
                }
            }
        }
        let pb = Problem::new(&augmented, &specs, &fo)?;
        let x: Vec<f64> = pb
            .vars
            .iter()
            .map(|v| d.fit.param(&v.name).map(|p| p.value).unwrap_or(v.guess))
            .collect();
        // Before: the declared model at its own fit.
        let pb0 = Problem::new(&session, &specs, &opts.fit)?;
        plot_fits(p, &[("before", &pb0, &d.base.x), ("after", &pb, &x)])?;
    }
    if a.fit.json {
        super::stdout(&format!("{}\n", d.to_json()))
    } else {
        super::stdout(&d.text())
    }
}
