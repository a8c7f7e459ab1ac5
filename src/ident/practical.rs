//! The practical companion of the structural verdicts (`msk ident
//! --data`): the same parameters fitted to measured trials with `fit`
//! (one Levenberg-Marquardt start from the model's values) and each one's
//! 95 % interval from the Fisher matrix at the fit, so that a user sees
//! what the data pin down beside what the model structure allows.

use crate::diag::Result;
use crate::fit::{FitOptions, Problem, Seeds, TrialSpec};
use crate::session::Session;
use serde::Serialize;

/// One parameter on the data.
#[derive(Clone, Debug, Serialize)]
pub struct PracticalParam {
    pub name: String,
    pub value: f64,
    pub ci95: [f64; 2],
    /// The data pin it down (fit's criterion: not in a near-singular
    /// direction of J^T J and an interval narrower than its value).
    pub identifiable: bool,
    pub at_bound: bool,
}

/// The fit behind the intervals.
#[derive(Clone, Debug, Serialize)]
pub struct Practical {
    pub params: Vec<PracticalParam>,
    pub trials: Vec<String>,
    pub rmse: f64,
    pub converged: bool,
}

/// Fits `estimate` (the structural analysis's parameters) to the trials.
pub fn analyse(
    session: &Session,
    specs: &[TrialSpec],
    opts: &FitOptions,
    estimate: &[String],
) -> Result<Practical> {
    let opts = FitOptions {
        estimate: Some(estimate.to_vec()),
        ..opts.clone()
    };
    let pb = Problem::new(session, specs, &opts)?;
    // The model's values first (the thesis's "earlier results").
    let start = pb.seeds(&Seeds::Thesis).swap_remove(0);
    let res = pb.fit(&FitOptions {
        seeds: Seeds::List(vec![start]),
        ..opts
    })?;
    Ok(Practical {
        params: res
            .params
            .iter()
            .map(|p| PracticalParam {
                name: p.name.clone(),
                value: p.value,
                ci95: p.ci95,
                identifiable: p.identifiable,
                at_bound: p.at_bound,
            })
            .collect(),
        trials: res.trials.iter().map(|t| t.label.clone()).collect(),
        rmse: res.rmse,
        converged: res.converged,
    })
}
