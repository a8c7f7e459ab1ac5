//! `msk diagnose`: fit the declared model, look at the residual, add the
//! effects of the library (as language constructs) that explain it, refit,
//! and report the error before and after.
//!
//! The selection rule (one rule for every model and data set; the README
//! states it):
//!
//! - every fit is a global search (earlier estimates, the thesis's seeds,
//!   a space-filling design, start states from the data) until two starts
//!   agree on the best objective; candidates are screened by a local
//!   refit, and the best two by the evidence below are refitted globally
//!   before anything is decided;
//! - the evidence for a candidate is a BIC difference judged with the
//!   candidate's own noise: n_eff ln(RSS_c / RSS_b) + dp ln(n_eff), n_eff
//!   the AR(1) effective sample size of the candidate's residual, so a
//!   wrong declared model (a large smooth residual) does not make every
//!   candidate look insignificant; adopted when below -`bic_margin`;
//! - an effect is adopted only if its own parameters are pinned down (95 %
//!   half-width below a tenth of their range, not in a flat direction) and
//!   their intervals exclude the value at which the effect vanishes;
//! - it must also predict held-out data (the last 30 % of each trial,
//!   fitted on the first 70 % from the candidate's own fit) better than the
//!   model without it, unless it already fits at the noise floor;
//! - after each addition the earlier effects are re-checked (refitted
//!   without each) and dropped when no longer needed;
//! - candidates as good as the chosen one (RMSE within 2 %, as strong
//!   evidence) are reported as its equivalents, with the reason when known;
//! - when the residual then stays well above the noise floor and is not
//!   white, the library is reported exhausted.

// `!(x > y)` is written on purpose: it is true for NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod effects;
mod refit;
mod report;
mod select;
pub mod signals;

use crate::compile::session::Session;
use crate::diag::Result;
use crate::fit::{FitOptions, FitResult, TrialSpec, stats};
use refit::{Ctx, Model};
pub use signals::{Features, noise_floor};

#[derive(Clone, Debug)]
pub struct DiagnoseOptions {
    pub fit: FitOptions,
    /// At most this many effects are added.
    pub max_effects: usize,
    /// BIC must drop by more than this to add an effect (6: "strong").
    pub bic_margin: f64,
    /// Share of each trial held out for the prediction check.
    pub holdout: f64,
    /// Starts a global refit may use.
    pub max_starts: usize,
    /// Shows the stage and the candidates refitted (its position counts them).
    pub progress: Option<crate::progress::Progress>,
}

impl Default for DiagnoseOptions {
    fn default() -> DiagnoseOptions {
        DiagnoseOptions {
            fit: FitOptions::default(),
            max_effects: 3,
            bic_margin: 6.0,
            holdout: 0.3,
            max_starts: 16,
            progress: None,
        }
    }
}

/// RMSE and MAE of a fit.
#[derive(Clone, Copy, Debug)]
pub struct Errors {
    pub rmse: f64,
    pub mae: f64,
}

#[derive(Clone, Debug)]
pub struct CandidateResult {
    pub effect: String,
    pub target: String,
    pub description: String,
    /// The stage (0 = added to the declared model, 1 = to that plus the
    /// first effect chosen, ...).
    pub stage: usize,
    pub rmse: f64,
    pub mae: f64,
    /// BIC of the refit, with the candidate's own effective sample size.
    pub bic: f64,
    /// BIC of the model before the stage with the same sample size.
    pub bic_before: f64,
    /// bic - bic_before (negative: better).
    pub dbic: f64,
    pub holdout_rmse: Option<f64>,
    /// Parameter names, fitted values and 95 % intervals of the effect.
    pub params: Vec<(String, f64, [f64; 2])>,
    /// Starts of its last refit and how many reached the best objective
    /// (a screening refit has at most two starts).
    pub starts: usize,
    pub reproduced: usize,
    /// Refitted by global search (the shortlist of its stage).
    pub global: bool,
    pub chosen: bool,
    pub note: Option<String>,
}

/// Two effects the data cannot tell apart.
#[derive(Clone, Debug)]
pub struct Equivalence {
    pub chosen: String,
    pub equivalent: String,
    pub reason: String,
}

#[derive(Clone, Debug)]
pub struct Diagnosis {
    pub effect: Option<String>,
    pub effects: Vec<String>,
    pub before: Errors,
    pub after: Errors,
    pub base: FitResult,
    pub fit: FitResult,
    pub candidates: Vec<CandidateResult>,
    pub equivalent: Vec<String>,
    pub equivalence_note: Option<String>,
    pub equivalences: Vec<Equivalence>,
    /// Effects adopted and later dropped (with why).
    pub dropped: Vec<String>,
    pub noise_floor: f64,
    pub exhausted: bool,
    pub features: Features,
    pub augmented: String,
    pub notes: Vec<String>,
    pub seconds: f64,
}

fn errors(r: &FitResult) -> Errors {
    Errors {
        rmse: r.rmse,
        mae: r.mae,
    }
}

/// What diagnose needs from the declared model's fit.
fn context<'a>(
    session: &Session,
    specs: &'a [TrialSpec],
    opts: &'a DiagnoseOptions,
) -> Result<(Ctx<'a>, crate::fit::Problem)> {
    let pb0 = crate::fit::Problem::new(session, specs, &opts.fit)?;
    let source = session.source();
    let spans = pb0
        .trials
        .iter()
        .map(|t| (t.times[0], *t.times.last().unwrap_or(&t.times[0])))
        .collect();
    let mut measured: Vec<effects::Measured> = Vec::new();
    for t in &pb0.trials {
        for c in &t.columns {
            if !measured.iter().any(|m| m.name == c.data) {
                let all: Vec<f64> = pb0
                    .trials
                    .iter()
                    .flat_map(|t| t.columns.iter().filter(|k| k.data == c.data))
                    .flat_map(|k| k.measured.iter().copied())
                    .collect();
                measured.push(effects::Measured::new(&c.data, c.dim, &all));
            }
        }
    }
    let driven = specs
        .iter()
        .flat_map(|s| s.table.names.iter().cloned())
        .filter(|n| pb0.trials[0].ev.model.input_index(n).is_some())
        .collect();
    let ctx = Ctx {
        name: source.name.clone(),
        original: source.text.clone(),
        specs,
        spans,
        opts,
        measured,
        driven,
        scales: effects::Scales {
            torque: 1.0,
            speed: 1.0,
        },
        floor: noise_floor(&pb0),
    };
    Ok((ctx, pb0))
}

/// Diagnoses the session's model against the trials.
pub fn diagnose(
    session: &Session,
    specs: &[TrialSpec],
    opts: &DiagnoseOptions,
) -> Result<Diagnosis> {
    let t0 = std::time::Instant::now();
    let say = |msg: String| {
        if let Some(b) = &opts.progress {
            b.set_message(msg);
        }
    };
    say("diagnose: fitting the declared model".into());
    let (mut ctx, pb0) = context(session, specs, opts)?;
    let source = session.source();
    let base = ctx.fit(&source.text, specs, &[], None, true)?;
    ctx.scales = signals::scales(&pb0, &base.x);
    let feats = signals::features(&pb0, &base);
    // The data's own notes (filled rows, unit scales, untimed samples)
    // first: they qualify every number below.
    let mut notes: Vec<String> = pb0
        .trials
        .iter()
        .flat_map(|t| {
            t.notes
                .iter()
                .map(move |n| format!("data {}: {n}", t.label))
        })
        .collect();
    let mut current = Model {
        text: source.text.clone(),
        effects: Vec::new(),
        params: Vec::new(),
        fit: base.clone(),
    };
    let mut all: Vec<CandidateResult> = Vec::new();
    let mut equivalences: Vec<Equivalence> = Vec::new();
    let mut dropped = Vec::new();
    for stage in 0..opts.max_effects {
        // At or below the noise floor nothing is left to explain. No
        // whiteness test here: the integrator's error on exact data is far
        // below the floor yet never white.
        if current.fit.rmse <= 1.05 * ctx.floor {
            break;
        }
        let out = select::stage(&ctx, &current, stage, &say)?;
        all.extend(out.results);
        let Some(next) = out.chosen else { break };
        equivalences.extend(out.equivalences);
        current = select::recheck(&ctx, next, &say, &mut dropped)?;
    }
    if let Some(b) = &opts.progress {
        b.finish_and_clear();
    }
    let floor = ctx.floor;
    let (_, p_white) = stats::ljung_box(&current.fit.residuals, 20);
    let exhausted = current.fit.rmse > 1.5 * floor && p_white < 0.01;
    let chosen: Vec<String> = current.effects.iter().map(|e| e.0.clone()).collect();
    if exhausted {
        notes.push(format!(
            "the library is exhausted: after {} the residual RMSE {:.3e} stays {:.1} times the noise floor {:.3e} and is not white (Ljung-Box p = {:.1e}); what remains is not one of the effects tried",
            if chosen.is_empty() {
                "the declared model".to_string()
            } else {
                chosen.join(" + ")
            },
            current.fit.rmse,
            current.fit.rmse / floor.max(1e-300),
            floor,
            p_white
        ));
    }
    for d in &dropped {
        notes.push(d.clone());
    }
    if let Some(q) = pb0.trials.iter().filter_map(|t| t.quantum).next() {
        notes.push(format!(
            "the instrument quantises at {q:.3e}: its RMS error q/sqrt(12) = {:.3e} is part of the noise floor",
            q / 12f64.sqrt()
        ));
    }
    // Equivalences of effects still adopted.
    equivalences.retain(|e| chosen.contains(&e.chosen));
    let mut equivalent: Vec<String> = Vec::new();
    for e in &equivalences {
        if !equivalent.contains(&e.equivalent) {
            equivalent.push(e.equivalent.clone());
        }
    }
    Ok(Diagnosis {
        effect: chosen.first().cloned(),
        effects: chosen,
        before: errors(&base),
        after: errors(&current.fit),
        base,
        fit: current.fit,
        candidates: all,
        equivalent,
        equivalence_note: equivalences.first().map(|e| e.reason.clone()),
        equivalences,
        dropped,
        noise_floor: floor,
        exhausted,
        features: feats,
        augmented: current.text,
        notes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}
