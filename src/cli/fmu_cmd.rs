//! `msk build` (a .msk model to an FMI 2.0 Co-Simulation FMU) and `msk run`
//! (any FMI 2.0 CS FMU, with the host in `crate::fmi::host`).

use super::ModelArgs;
use crate::compile::Options;
use crate::diag::{Error, Result};
use crate::fmi::{host, package};
use crate::outfile::{Output, refuse_overlap};
use crate::sim;
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct BuildArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    #[arg(long)]
    pub experiment: Option<String>,
    /// The .fmu to write.
    #[arg(short = 'o', long = "output")]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// The .fmu to run.
    pub fmu: PathBuf,
    /// Start value of a parameter or input: NAME=VALUE, with a unit (theta.start=45deg).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// End time (default: DefaultExperiment stopTime).
    #[arg(long = "t-end")]
    pub t_end: Option<String>,
    /// Communication step (default: DefaultExperiment stepSize).
    #[arg(long)]
    pub dt: Option<String>,
    /// Measured inputs: a CSV with `time` and a column per FMU input
    /// (units in brackets, converted to SI), each value held to the next row.
    #[arg(long = "inputs", value_name = "FILE.csv")]
    pub inputs: Option<PathBuf>,
    /// Output CSV (default: standard output).
    #[arg(short = 'o', long = "output")]
    pub out: Option<PathBuf>,
}

pub fn build(a: &BuildArgs) -> Result<()> {
    let opts = Options {
        subject: a.model.subject.clone(),
        experiment: a.experiment.clone(),
        sets: vec![],
    };
    let out = [Output {
        flag: "-o",
        path: &a.out,
    }];
    refuse_overlap(&out, &[&a.model.file])?;
    let c = super::compile_file(&a.model.file, &opts)?;
    let built = package::build_with(&c.model, &package::load_runtime()?, &a.out)?;
    for w in &built.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!(
        "wrote {} ({}; model identifier {}, {} variables, GUID {})",
        a.out.display(),
        package::human_size(built.bytes),
        built.model_identifier,
        built.n_variables,
        built.guid
    );
    for line in host_notes(&c.model) {
        eprintln!("note: {line}");
    }
    Ok(())
}

/// What a host must know to drive the FMU as `msk simulate` runs the model.
fn host_notes(model: &crate::ir::Model) -> Vec<String> {
    use crate::ir::StateKind;
    let mut notes = Vec::new();
    let inputs: Vec<&str> = model.inputs.iter().map(|u| u.name.as_str()).collect();
    if !inputs.is_empty() {
        notes.push(format!(
            "inputs {} play the experiment's signals until the host sets them, then hold the host's values",
            inputs.join(", ")
        ));
    }
    let coords: Vec<&str> = model
        .states
        .iter()
        .filter(|s| matches!(s.kind, StateKind::Position(_) | StateKind::Velocity(_)))
        .map(|s| s.name.as_str())
        .collect();
    if !coords.is_empty() {
        notes.push(format!(
            "states are not settable: a host sets where {} start{} with {}",
            coords.join(", "),
            if coords.len() == 1 { "s" } else { "" },
            coords
                .iter()
                .map(|c| format!("`{c}.start`"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    notes
}

/// A `--set` value in SI: `NAME=VALUE[unit]`; a coordinate name means its
/// start value (`theta=45deg` is `theta.start`).
fn parse_set(md: &host::ModelDescription, s: &str) -> Result<(String, f64)> {
    let a =
        crate::syntax::parse_assignment(s).map_err(|e| Error::msg(format!("--set {s}: {e}")))?;
    let (name, si, unit) = (a.name.as_str(), a.value, a.unit);
    let target = match md.variable(name) {
        Some(var) if var.causality == "parameter" || var.causality == "input" => name.to_string(),
        _ if md.variable(&format!("{name}.start")).is_some() => format!("{name}.start"),
        _ => name.to_string(),
    };
    // A unit must have the dimension of the variable's (FMI unit names as msk writes them).
    if let (Some(u), Some(var)) = (unit, md.variable(&target))
        && let Some(declared) = &var.unit
        && crate::fmi::xml::unit_name(u.dim).as_deref() != Some(declared.as_str())
    {
        return Err(Error::msg(format!(
            "--set {s}: `{}` does not fit `{target}`, whose unit is {declared}",
            u.text
        )));
    }
    Ok((target, si))
}

fn time_arg(flag: &str, t: &Option<String>) -> Result<Option<f64>> {
    t.as_ref().map(|t| super::parse_time(flag, t)).transpose()
}

pub fn run(a: &RunArgs) -> Result<()> {
    if let Some(o) = &a.out {
        let out = [Output {
            flag: "-o",
            path: o,
        }];
        let mut inputs = vec![a.fmu.as_path()];
        inputs.extend(a.inputs.as_deref());
        refuse_overlap(&out, &inputs)?;
    }
    let fmu = host::Fmu::open(&a.fmu)?;
    let sets: Vec<(String, f64)> = a
        .sets
        .iter()
        .map(|s| parse_set(&fmu.md, s))
        .collect::<Result<_>>()?;
    let table = a
        .inputs
        .as_deref()
        .map(|p| super::measured::fmu_inputs(&fmu, p))
        .transpose()?;
    let r = host::run(
        &fmu,
        &sets,
        time_arg("--t-end", &a.t_end)?,
        time_arg("--dt", &a.dt)?,
        table.as_ref(),
    )?;
    write_csv(a.out.as_deref(), &r)
}

fn write_csv(out: Option<&Path>, r: &host::RunResult) -> Result<()> {
    match out {
        Some(p) => {
            let mut f = crate::outfile::Pending::create(p)?;
            sim::csv::write(&mut f, &r.names, &r.times, &r.rows)?;
            f.commit()
        }
        None => {
            let stdout = std::io::stdout();
            let mut lock = stdout.lock();
            sim::csv::write(&mut lock, &r.names, &r.times, &r.rows)?;
            let _ = lock.flush();
            Ok(())
        }
    }
}
