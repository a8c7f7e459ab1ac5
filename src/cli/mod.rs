//! The `msk` command line (contracts in docs/design.md).

mod demo;
mod demo_files;
mod demo_fit;
mod demo_fmu;
mod demo_ident;
mod demo_mvc;
mod fit_cmd;
mod fmu_cmd;
mod ident_cmd;
pub mod inproc;
mod measured;
mod mvc_cmd;
mod mvc_plot;

use crate::compile::{self, Compiled, Options};
use crate::diag::{Error, Result};
use crate::outfile::{Output, refuse_overlap};
use crate::sim::{self, Method};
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

/// `msk simulate`'s arguments.
#[derive(Args, Debug, Clone)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    #[arg(long)]
    pub experiment: Option<String>,
    /// Override a parameter or start state: NAME=VALUE with a unit (theta=45deg).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// End time (default: the experiment's duration, else 10 s).
    #[arg(long = "t-end")]
    pub t_end: Option<String>,
    /// Output interval (default 5 ms, the thesis's 200 Hz).
    #[arg(long)]
    pub dt: Option<String>,
    /// Relative tolerance of Dopri5.
    #[arg(long, default_value_t = 1e-8)]
    pub rtol: f64,
    /// Absolute tolerance of Dopri5 (default rtol/100).
    #[arg(long)]
    pub atol: Option<f64>,
    /// Integrator: dopri5 (adaptive) or rk4 (fixed step).
    #[arg(long, default_value = "dopri5")]
    pub method: String,
    /// Step of rk4.
    #[arg(long, default_value = "1ms")]
    pub step: String,
    /// Measured inputs: a CSV with `time` and a column per model input
    /// (units in brackets), interpolated linearly, instead of the inputs'
    /// expressions; inputs without a column are zero.
    #[arg(long = "inputs", value_name = "FILE.csv")]
    pub inputs: Option<PathBuf>,
    /// Columns to write (default: the model's outputs).
    #[arg(long, value_delimiter = ',')]
    pub outputs: Vec<String>,
    /// Output file (default: standard output).
    #[arg(short = 'o', long = "output")]
    pub out: Option<PathBuf>,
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
    Simulate(SimulateArgs),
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
        Command::Simulate(a) => simulate_command(&a),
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

/// `msk simulate`: the output columns and the run, before writing.
pub fn simulate_table(a: &SimulateArgs) -> Result<(Vec<String>, sim::GridRun)> {
    if let Some(o) = &a.out {
        let out = [Output {
            flag: "-o",
            path: o,
        }];
        let mut inputs = vec![a.model.file.as_path()];
        inputs.extend(a.inputs.as_deref());
        refuse_overlap(&out, &inputs)?;
    }
    let opts = Options {
        subject: a.model.subject.clone(),
        experiment: a.experiment.clone(),
        sets: parse_sets("--set", &a.sets)?,
    };
    let c = compile_file(&a.model.file, &opts)?;
    let method = parse_method(&a.method, a.rtol, a.atol, &a.step)?;
    let t_end = match &a.t_end {
        Some(t) => parse_time("--t-end", t)?,
        None => c.model.duration.unwrap_or(10.0),
    };
    let dt = match &a.dt {
        Some(d) => parse_time("--dt", d)?,
        None => 0.005,
    };
    // The output grid is allocated up front: refuse one no machine holds.
    let rows = t_end / dt;
    if rows > MAX_ROWS {
        return Err(Error::msg(format!(
            "--t-end {} with --dt {}: {rows:.3e} output rows are more than {MAX_ROWS:e}; choose a larger --dt or a shorter --t-end",
            a.t_end.clone().unwrap_or_else(|| format!("{t_end} s")),
            a.dt.as_deref().unwrap_or("5ms")
        )));
    }
    let names = if a.outputs.is_empty() {
        c.model.outputs.clone()
    } else {
        a.outputs.clone()
    };
    let inputs = match &a.inputs {
        Some(p) => measured::inputs(&c.model, p, t_end)?,
        None => sim::Inputs::Model,
    };
    let run = sim::run_on_grid_with(&c.model, method, t_end, dt, &names, inputs)?;
    Ok((names, run))
}

fn simulate_command(a: &SimulateArgs) -> Result<()> {
    let (names, run) = simulate_table(a)?;
    for w in &run.warnings {
        eprintln!("warning: {w}");
    }
    match &a.out {
        Some(p) => {
            let mut f = crate::outfile::Pending::create(p)?;
            sim::csv::write(&mut f, &names, &run.times, &run.rows)?;
            f.commit()
        }
        None => {
            let mut csv = Vec::new();
            sim::csv::write(&mut csv, &names, &run.times, &run.rows)?;
            stdout(&String::from_utf8_lossy(&csv))
        }
    }
}

/// The most rows `simulate` writes (its grid of times is allocated up front).
const MAX_ROWS: f64 = 1e7;

/// Compiles and prints the checker's warnings to stderr.
pub fn compile_file(path: &Path, opts: &Options) -> Result<Compiled> {
    let c = compile::compile(&inproc::read_model(path)?, opts)?;
    if !c.warnings.is_empty() {
        eprint!("{}", c.render_warnings());
    }
    Ok(c)
}

/// `NAME=VALUE` arguments parsed once, here, into typed values (the
/// library takes only these); an error names the argument.
pub fn parse_sets(flag: &str, texts: &[String]) -> Result<Vec<crate::syntax::Assignment>> {
    texts
        .iter()
        .map(|t| {
            crate::syntax::parse_assignment(t).map_err(|e| Error::msg(format!("{flag} {t}: {e}")))
        })
        .collect()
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

fn check(m: &ModelArgs) -> Result<()> {
    let session = crate::session::Session::new(inproc::read_model(&m.file)?)?;
    // Which subjects and experiments to check: all, unless one is named.
    let first = session.variant(m.subject.as_deref(), None, &[])?;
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
            match session.variant(s.as_deref(), e.as_deref(), &[]) {
                Ok(c) => {
                    for w in c.warnings.iter().cloned() {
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
        eprint!(
            "{}",
            crate::diag::render_all(Some(session.source()), &warnings)
        );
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

/// A spinner on stderr drawing a library computation's progress updates
/// (`ticking`: it also turns while no update comes).
pub fn spinner(ticking: bool) -> crate::progress::Progress {
    use crate::progress::Update;
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    if let Ok(style) = indicatif::ProgressStyle::with_template("{spinner} {msg}") {
        pb.set_style(style);
    }
    if ticking {
        pb.enable_steady_tick(std::time::Duration::from_millis(120));
    }
    crate::progress::Progress::new(move |u| match u {
        Update::Message(m) => pb.set_message(m.to_string()),
        Update::Position(n) => pb.set_position(n),
        Update::Inc(n) => pb.inc(n),
        Update::Finished => pb.finish_and_clear(),
    })
}

/// Writes to standard output. A reader that closed the pipe early
/// (`msk ode FILE | head`) is no error, and no panic as `println!` has.
fn stdout(text: &str) -> Result<()> {
    if inproc::capture(text) {
        return Ok(());
    }
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(Error::msg(format!("writing to standard output: {e}")))
        }
        _ => Ok(()),
    }
}
