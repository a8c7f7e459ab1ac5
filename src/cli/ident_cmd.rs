//! `msk ident FILE [--subject S] [--experiment E]... [--json]`: the
//! structural identifiability report (src/ident), and with `--data` (or
//! `--trials`) the practical intervals of the same parameters on measured
//! trials beside it.

use super::fit_cmd::{self, FitArgs};
use super::{ModelArgs, stdout};
use crate::diag::{Error, Result};
use crate::ident::{self, Options};
use clap::{Args, Parser};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct IdentArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Experiments analysed together (repeat; default: every experiment of the model).
    #[arg(long = "experiment")]
    pub experiments: Vec<String>,
    /// Measured outputs (default: the model's coordinates, their rates and sensors).
    #[arg(long, value_delimiter = ',')]
    pub outputs: Vec<String>,
    /// Known parameters to treat as unknown too (P1,P2,...).
    #[arg(long, value_delimiter = ',')]
    pub estimate: Vec<String>,
    /// The observed rest state, NAME=VALUE with a unit (theta=126deg); default: the
    /// equilibrium at the nominal parameter values.
    #[arg(long, value_name = "NAME=VALUE")]
    pub rest: Vec<String>,
    /// Override a parameter: NAME=VALUE with a unit.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub sets: Vec<String>,
    /// Measured trials, as for `msk fit` (FILE[@EXPERIMENT], repeat): the
    /// practical 95 % interval of each parameter on them, beside its verdict.
    #[arg(long = "data", value_name = "FILE[@EXPERIMENT]")]
    pub data: Vec<String>,
    /// Trials listed in a TOML file, as for `msk fit --trials`.
    #[arg(long)]
    pub trials: Option<PathBuf>,
    /// Seed of the random points (the verdicts are deterministic for a seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Print the report as Markdown.
    #[arg(long, conflicts_with = "json")]
    pub markdown: bool,
}

/// `msk fit`'s own arguments, so that the trials are read exactly as it
/// reads them.
#[derive(Parser)]
struct FitLine {
    #[command(flatten)]
    fit: FitArgs,
}

fn practical(a: &IdentArgs, report: &ident::Report) -> Result<ident::practical::Practical> {
    let mut argv: Vec<String> = vec!["fit".into(), a.model.file.display().to_string()];
    let mut push = |k: &str, v: String| {
        argv.push(k.into());
        argv.push(v);
    };
    for d in &a.data {
        push("--data", d.clone());
    }
    if let Some(t) = &a.trials {
        push("--trials", t.display().to_string());
    }
    if let Some(s) = &a.model.subject {
        push("--subject", s.clone());
    }
    for s in &a.sets {
        push("--set", s.clone());
    }
    let fa = FitLine::try_parse_from(&argv)
        .map_err(|e| Error::msg(format!("ident --data: {e}")))?
        .fit;
    let session = crate::session::Session::new(super::inproc::read_model(&a.model.file)?)?;
    let specs = fit_cmd::trial_specs(&fa, &session)?;
    let opts = fit_cmd::fit_options(&fa)?;
    let names: Vec<String> = report.params.iter().map(|p| p.name.clone()).collect();
    ident::practical::analyse(&session, &specs, &opts, &names)
}

pub fn run(a: &IdentArgs) -> Result<()> {
    let opts = Options {
        subject: a.model.subject.clone(),
        experiments: a.experiments.clone(),
        outputs: a.outputs.clone(),
        estimate: a.estimate.clone(),
        rest: super::parse_sets("ident: --rest", &a.rest)?,
        sets: super::parse_sets("--set", &a.sets)?,
        seed: a.seed.unwrap_or(ident::DEFAULT_SEED),
    };
    let mut report = ident::analyse(
        &crate::session::Session::new(super::inproc::read_model(&a.model.file)?)?,
        &opts,
    )?;
    if !a.data.is_empty() || a.trials.is_some() {
        report.practical = Some(practical(a, &report)?);
    }
    if a.json {
        let s =
            serde_json::to_string(&report.json()).map_err(|e| Error::msg(format!("JSON: {e}")))?;
        stdout(&format!("{s}\n"))
    } else if a.markdown {
        stdout(&report.markdown())
    } else {
        stdout(&report.text())
    }
}
