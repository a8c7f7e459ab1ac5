//! The `msk` command line (contracts in design.md).

mod demo;
mod demo_fit;
mod demo_fmu;
mod demo_ident;
mod demo_mvc;
mod fit_cmd;
mod fmu_cmd;
mod ident_cmd;
mod mvc_cmd;

use crate::compile::{self, Compiled, Options};
use crate::diag::{Error, Result};
use crate::eval::Evaluator;
use crate::sim::{self, Inputs, Method, Stepper};
use crate::units::Dim;
use clap::{Args, Parser, Subcommand};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(
    name = "msk",
    version,
    about = "Subject-specific musculoskeletal models: check, compile, simulate"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    /// The .msk model file.
    pub file: PathBuf,
    /// Subject parameter set (default: the one marked `default`, or the first).
    #[arg(long)]
    pub subject: Option<String>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Check a model: names, units, physical sanity (every subject and experiment unless --subject is given).
    Check(ModelArgs),
    /// Print the compiled state-space equations.
    Ode {
        #[command(flatten)]
        model: ModelArgs,
        #[arg(long)]
        experiment: Option<String>,
        /// Print the compiled IR as one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Simulate and write a CSV of the outputs (time first, SI units).
    Simulate {
        #[command(flatten)]
        model: ModelArgs,
        #[arg(long)]
        experiment: Option<String>,
        /// Override a parameter or start state: NAME=VALUE with a unit (theta=45deg).
        #[arg(long = "set", value_name = "NAME=VALUE")]
        sets: Vec<String>,
        /// End time (default: the experiment's duration, else 10 s).
        #[arg(long = "t-end")]
        t_end: Option<String>,
        /// Output interval (default 5 ms, the thesis's 200 Hz).
        #[arg(long)]
        dt: Option<String>,
        /// Relative tolerance of Dopri5.
        #[arg(long, default_value_t = 1e-8)]
        rtol: f64,
        /// Absolute tolerance of Dopri5 (default rtol/100).
        #[arg(long)]
        atol: Option<f64>,
        /// Integrator: dopri5 (adaptive) or rk4 (fixed step).
        #[arg(long, default_value = "dopri5")]
        method: String,
        /// Step of rk4.
        #[arg(long, default_value = "1ms")]
        step: String,
        /// Columns to write (default: the model's outputs).
        #[arg(long, value_delimiter = ',')]
        outputs: Vec<String>,
        /// Output file (default: standard output).
        #[arg(short = 'o', long = "output")]
        out: Option<PathBuf>,
    },
    /// Export an FMI 2.0 Co-Simulation FMU.
    Build(fmu_cmd::BuildArgs),
    /// Run an FMI 2.0 Co-Simulation FMU and write a CSV of its outputs.
    Run(fmu_cmd::RunArgs),
    /// Fit estimated parameters to measured trials (CSV, Vicon Nexus CSV, C3D).
    Fit(fit_cmd::FitArgs),
    /// Find what the model lacks: fit, add effects from the library, refit, compare.
    Diagnose(fit_cmd::DiagnoseArgs),
    /// Structural identifiability of the estimated parameters from the planned experiments.
    Ident(ident_cmd::IdentArgs),
    /// Isometric MVC: contractile-element force against muscle length from rig readings.
    Mvc(mvc_cmd::MvcArgs),
    /// FES: predicted elbow movement under a contractile force step, and the force scale that fits.
    Fes(mvc_cmd::FesArgs),
    /// Run the whole pipeline on the bundled elbow model into a report folder.
    Demo {
        #[arg(short = 'o', long = "output", default_value = "msk-demo")]
        out: PathBuf,
    },
}

/// Runs a command; errors are returned for the caller to print.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Check(m) => check(&m),
        Command::Ode {
            model,
            experiment,
            json,
        } => ode(&model, experiment, json),
        Command::Simulate {
            model,
            experiment,
            sets,
            t_end,
            dt,
            rtol,
            atol,
            method,
            step,
            outputs,
            out,
        } => {
            let opts = Options {
                subject: model.subject.clone(),
                experiment,
                sets,
            };
            let c = compile_file(&model.file, &opts)?;
            let method = parse_method(&method, rtol, atol, &step)?;
            let t_end_text = t_end.clone();
            let t_end = match t_end {
                Some(t) => parse_time("--t-end", &t)?,
                None => c.model.duration.unwrap_or(10.0),
            };
            let dt_value = match &dt {
                Some(d) => parse_time("--dt", d)?,
                None => 0.005,
            };
            // The output grid is allocated up front: refuse one no machine holds.
            let rows = t_end / dt_value;
            if rows > MAX_ROWS {
                return Err(Error::msg(format!(
                    "--t-end {} with --dt {}: {rows:.3e} output rows are more than {MAX_ROWS:e}; choose a larger --dt or a shorter --t-end",
                    t_end_text.unwrap_or_else(|| format!("{t_end} s")),
                    dt.as_deref().unwrap_or("5ms")
                )));
            }
            let dt = dt_value;
            let names = if outputs.is_empty() {
                c.model.outputs.clone()
            } else {
                outputs
            };
            let run = simulate(&c, method, t_end, dt, &names)?;
            for w in &run.warnings {
                eprintln!("warning: {w}");
            }
            match out {
                Some(p) => {
                    let mut f = std::fs::File::create(&p)
                        .map_err(|e| Error::msg(format!("{}: cannot write: {e}", p.display())))?;
                    sim::csv::write(&mut f, &names, &run.times, &run.rows)?;
                }
                None => {
                    let mut csv = Vec::new();
                    sim::csv::write(&mut csv, &names, &run.times, &run.rows)?;
                    stdout(&String::from_utf8_lossy(&csv))?;
                }
            }
            Ok(())
        }
        Command::Build(a) => fmu_cmd::build(&a),
        Command::Run(a) => fmu_cmd::run(&a),
        Command::Fit(a) => fit_cmd::fit(&a),
        Command::Diagnose(a) => fit_cmd::diagnose(&a),
        Command::Ident(a) => ident_cmd::run(&a),
        Command::Mvc(a) => mvc_cmd::mvc(&a),
        Command::Fes(a) => mvc_cmd::fes(&a),
        Command::Demo { out } => demo::run(&out),
    }
}

/// The most rows `simulate` writes (its grid of times is allocated up front).
const MAX_ROWS: f64 = 1e7;

/// Compiles and prints the checker's warnings to stderr.
pub fn compile_file(path: &Path, opts: &Options) -> Result<Compiled> {
    let c = compile::compile_path(path, opts)?;
    if !c.warnings.is_empty() {
        eprint!("{}", c.render_warnings());
    }
    Ok(c)
}

fn parse_time(flag: &str, text: &str) -> Result<f64> {
    let (v, u) = crate::syntax::parse_quantity(text)
        .map_err(|e| Error::msg(format!("{flag} {text}: {e}")))?;
    if let Some(u) = u
        && !u.dim.compatible(Dim::TIME)
    {
        return Err(Error::msg(format!(
            "{flag} {text}: expected a time (s, ms), found a value in {}",
            u.text
        )));
    }
    if !(v > 0.0 && v.is_finite()) {
        return Err(Error::msg(format!(
            "{flag} {text}: must be a positive time"
        )));
    }
    Ok(v)
}

fn parse_method(name: &str, rtol: f64, atol: Option<f64>, step: &str) -> Result<Method> {
    match name {
        "dopri5" => {
            let atol = atol.unwrap_or(rtol * 1e-2);
            if !(rtol > 0.0 && rtol < 1.0 && atol > 0.0) {
                return Err(Error::msg(format!(
                    "--rtol {rtol}: tolerances must lie in (0, 1)"
                )));
            }
            Ok(Method::Dopri5 { rtol, atol })
        }
        "rk4" => Ok(Method::Rk4 {
            step: parse_time("--step", step)?,
        }),
        other => Err(Error::msg(format!(
            "--method {other}: unknown integrator (use dopri5 or rk4)"
        ))),
    }
}

/// A finished simulation sampled on a grid.
pub struct Run {
    pub times: Vec<f64>,
    pub rows: Vec<Vec<f64>>,
    pub warnings: Vec<String>,
    pub stats: sim::Stats,
}

/// Where a coordinate went relative to its declared range.
#[derive(Clone, Debug)]
struct Excursion {
    first: Option<f64>,
    min: f64,
    max: f64,
}

impl Default for Excursion {
    fn default() -> Excursion {
        Excursion {
            first: None,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
        }
    }
}

impl Excursion {
    fn see(&mut self, t: f64, q: f64, lo: f64, hi: f64) {
        self.min = self.min.min(q);
        self.max = self.max.max(q);
        if self.first.is_none_or(|f| t < f) && (q < lo - 1e-9 || q > hi + 1e-9) {
            self.first = Some(t);
        }
    }
}

/// Simulates a compiled model from its start state over [0, t_end].
pub fn simulate(
    c: &Compiled,
    method: Method,
    t_end: f64,
    dt: f64,
    names: &[String],
) -> Result<Run> {
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, method)?;
    let times = sim::grid(0.0, t_end, dt);
    // Geometry was checked over the declared ranges only: scan the dense
    // solution (not just the output grid) for an excursion, piece by piece
    // as the simulator drops them, at 1 ms or finer (at most a million
    // points in all, so that a long run stays fast).
    let ranged: Vec<(usize, (f64, f64))> = c
        .model
        .ranges
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.map(|r| (i, r)))
        .collect();
    let scan_dt = dt.min(1e-3).max(t_end / 1e6);
    let mut excursions: Vec<Excursion> = vec![Excursion::default(); ranged.len()];
    let mut x = Vec::new();
    let mut observe = |seg: &sim::dense::Segment| {
        let k0 = (seg.t_start / scan_dt).ceil() as u64;
        let k1 = (seg.t_end / scan_dt).floor() as u64;
        for k in k0..=k1 {
            let t = k as f64 * scan_dt;
            seg.dense.at(t, &mut x);
            for (e, &(i, (lo, hi))) in excursions.iter_mut().zip(&ranged) {
                e.see(t, x[i], lo, hi);
            }
        }
    };
    let rows = st.run_sampled_observing(&times, names, &mut observe)?;
    let mut warnings = Vec::new();
    for (e, &(i, (lo, hi))) in excursions.iter().zip(&ranged) {
        let angle = c.model.states[i].unit.dim == Dim::ANGLE;
        let show = |v: f64| {
            if angle {
                format!("{:.1} deg", v.to_degrees())
            } else {
                format!("{v:.4} m")
            }
        };
        if let Some(t) = e.first {
            warnings.push(format!(
                "`{}` left its declared range [{}, {}] at t = {t:.3} s (it spans {} to {}); the geometry was only checked inside the range",
                c.model.states[i].name,
                show(lo),
                show(hi),
                show(e.min),
                show(e.max)
            ));
        }
    }
    Ok(Run {
        times,
        rows,
        warnings,
        stats: st.stats,
    })
}

fn check(m: &ModelArgs) -> Result<()> {
    let text = std::fs::read_to_string(&m.file)
        .map_err(|e| Error::msg(format!("{}: cannot read: {e}", m.file.display())))?;
    let source = crate::diag::Source::new(m.file.display().to_string(), text);
    // Which subjects and experiments to check: all, unless one is named.
    let first = compile::compile(
        &source,
        &Options {
            subject: m.subject.clone(),
            ..Options::default()
        },
    )?;
    let subjects: Vec<Option<String>> = match &m.subject {
        Some(s) => vec![Some(s.clone())],
        None if first.subjects.is_empty() => vec![None],
        None => first.subjects.iter().cloned().map(Some).collect(),
    };
    let mut experiments: Vec<Option<String>> = vec![None];
    experiments.extend(first.experiments.iter().cloned().map(Some));
    // Each warning with the subjects it occurs for.
    let mut warnings: Vec<(crate::diag::Diagnostic, Vec<String>)> = Vec::new();
    let mut errors: Option<Error> = None;
    for s in &subjects {
        for e in &experiments {
            match compile::compile(
                &source,
                &Options {
                    subject: s.clone(),
                    experiment: e.clone(),
                    sets: vec![],
                },
            ) {
                Ok(c) => {
                    for w in c.warnings {
                        let who = s.clone().unwrap_or_default();
                        match warnings.iter_mut().find(|(d, _)| *d == w) {
                            Some((_, list)) => {
                                if !list.contains(&who) {
                                    list.push(who);
                                }
                            }
                            None => warnings.push((w, vec![who])),
                        }
                    }
                }
                Err(err) => {
                    if errors.is_none() {
                        let mut err = err;
                        let ctx = match (s, e) {
                            (Some(s), Some(e)) => format!(" (subject {s}, experiment {e})"),
                            (Some(s), None) => format!(" (subject {s})"),
                            (None, Some(e)) => format!(" (experiment {e})"),
                            (None, None) => String::new(),
                        };
                        for d in &mut err.diagnostics {
                            if d.is_error() {
                                d.message.push_str(&ctx);
                            }
                        }
                        errors = Some(err);
                    }
                }
            }
        }
    }
    // Name the subjects a warning concerns when it is not all of them.
    let warnings: Vec<crate::diag::Diagnostic> = warnings
        .into_iter()
        .map(|(mut d, who)| {
            if subjects.len() > 1 && who.len() < subjects.len() {
                let s = if who.len() == 1 {
                    "subject"
                } else {
                    "subjects"
                };
                d.message.push_str(&format!(" ({s} {})", who.join(", ")));
            }
            d
        })
        .collect();
    if let Some(e) = errors {
        return Err(e);
    }
    if !warnings.is_empty() {
        eprint!("{}", crate::diag::render_all(Some(&source), &warnings));
    }
    let md = &first.model;
    let n_est = md
        .params
        .iter()
        .filter(|p| matches!(p.role, crate::ir::Role::Estimated { .. }))
        .count();
    stdout(&format!(
        "ok: model `{}`: {} subject(s), {} experiment(s); {} coordinate(s), {} state(s), {} input(s), {} parameter(s) ({} to estimate), {} switch(es), {} warning(s)\n",
        md.name,
        first.subjects.len(),
        first.experiments.len(),
        md.dynamics.dof,
        md.states.len(),
        md.inputs.len(),
        md.params.len(),
        n_est,
        md.switches.len(),
        warnings.len()
    ))
}

fn ode(m: &ModelArgs, experiment: Option<String>, json: bool) -> Result<()> {
    let c = compile_file(
        &m.file,
        &Options {
            subject: m.subject.clone(),
            experiment,
            sets: vec![],
        },
    )?;
    if json {
        let s = serde_json::to_string(&c.model).map_err(|e| Error::msg(format!("JSON: {e}")))?;
        stdout(&format!("{s}\n"))
    } else {
        stdout(&crate::ir::print::model_text(&c.model))
    }
}

/// Writes to standard output. A reader that closed the pipe early
/// (`msk ode FILE | head`) is no error, and no panic as `println!` has.
fn stdout(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::msg(format!("writing to standard output: {e}")))
        }
        _ => Ok(()),
    }
}
