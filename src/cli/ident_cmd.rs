//! `msk ident FILE [--subject S] [--experiment E]... [--json]`: the
//! structural identifiability report (src/ident).

use super::{ModelArgs, stdout};
use crate::diag::{Error, Result};
use crate::ident::{self, Options};
use clap::Args;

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

pub fn run(a: &IdentArgs) -> Result<()> {
    let opts = Options {
        subject: a.model.subject.clone(),
        experiments: a.experiments.clone(),
        outputs: a.outputs.clone(),
        estimate: a.estimate.clone(),
        rest: a.rest.clone(),
        sets: a.sets.clone(),
        seed: a.seed.unwrap_or(ident::DEFAULT_SEED),
    };
    let report = ident::analyse_source(&super::inproc::read_model(&a.model.file)?, &opts)?;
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
