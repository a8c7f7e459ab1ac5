//! Refits of model texts: the declared model, each candidate and the
//! models without an earlier effect, each by global search seeded from the
//! fit it grows out of; the held-out prediction check.

use super::DiagnoseOptions;
use super::effects::{self, Candidate, Measured, Scales};
use crate::compile::session::Session;
use crate::diag::{Error, Result};
use crate::fit::{FitOptions, FitResult, Problem, Seeds, TrialSpec};

/// What every refit of one diagnosis shares.
pub struct Ctx<'a> {
    pub name: String,
    /// The declared model's text.
    pub original: String,
    pub specs: &'a [TrialSpec],
    pub spans: Vec<(f64, f64)>,
    pub opts: &'a DiagnoseOptions,
    pub measured: Vec<Measured>,
    pub driven: Vec<String>,
    pub scales: Scales,
    pub floor: f64,
}

/// A model of the search: its text, the effects added to the declared
/// model (effect, target) and their parameters, and its fit.
#[derive(Clone)]
pub struct Model {
    pub text: String,
    pub effects: Vec<(String, String)>,
    pub params: Vec<String>,
    pub fit: FitResult,
}

impl Ctx<'_> {
    fn options(&self, extra: &[String]) -> FitOptions {
        let mut o = self.opts.fit.clone();
        if let Some(list) = &mut o.estimate {
            list.extend(extra.iter().cloned());
        }
        o.progress = None;
        o
    }

    pub fn problem(&self, text: &str, specs: &[TrialSpec], extra: &[String]) -> Result<Problem> {
        let session = Session::from_text(self.name.clone(), text.to_string())?;
        Problem::new(&session, specs, &self.options(extra))
    }

    /// Every effect that can be added to `text`.
    pub fn candidates(&self, text: &str) -> Result<Vec<Candidate>> {
        let session = Session::from_text(self.name.clone(), text.to_string())?;
        Ok(effects::candidates(
            text,
            session.file(),
            &self.measured,
            &self.driven,
            self.scales,
            self.opts.fit.estimate.as_deref(),
        ))
    }

    /// The declared model with `list` (effect, target) added in order.
    pub fn compose(&self, list: &[(String, String)]) -> Result<(String, Vec<String>)> {
        let mut text = self.original.clone();
        let mut params = Vec::new();
        for (e, t) in list {
            let c = self
                .candidates(&text)?
                .into_iter()
                .find(|c| c.effect == e && &c.target == t)
                .ok_or_else(|| Error::msg(format!("diagnose: {e} on {t} cannot be added again")))?;
            params.extend(c.params.iter().map(|p| p.name.clone()));
            text = c.text;
        }
        Ok((text, params))
    }

    /// Fits `text` (estimating `extra` besides the declared estimates).
    /// With a prior fit, the starts are its estimates with each new
    /// magnitude at its guess, at a tenth of it (a large dry friction can
    /// stop the swing in the wrong place) and switched off (the prior fit
    /// itself, from which LM grows the effect along its gradient: an effect
    /// that changes the motion qualitatively, as a passive torque that
    /// holds the limb tens of degrees from where gravity would, is reached
    /// that way when a guess overshoots into another basin), then the
    /// global search;
    /// `global` false keeps to those two starts (a screening refit).
    pub fn fit(
        &self,
        text: &str,
        specs: &[TrialSpec],
        extra: &[String],
        prior: Option<&FitResult>,
        global: bool,
    ) -> Result<FitResult> {
        let pb = self.problem(text, specs, extra)?;
        let mut o = self.options(extra);
        let first: Vec<Vec<f64>> = match prior {
            Some(pr) => {
                let seed = |f: f64| -> Vec<f64> {
                    pb.vars
                        .iter()
                        .map(|v| match pr.param(&v.name) {
                            Some(p) => p.value,
                            None if v.lower <= 0.0 && v.guess > 0.0 => (v.guess * f).max(v.lower),
                            None => v.guess,
                        })
                        .collect()
                };
                let mut out: Vec<Vec<f64>> = Vec::new();
                for s in [seed(1.0), seed(0.1), seed(0.0)] {
                    if !out.contains(&s) {
                        out.push(s);
                    }
                }
                out
            }
            None => match &self.opts.fit.seeds {
                Seeds::List(l) => l.clone(),
                _ => Vec::new(),
            },
        };
        o.seeds = if global {
            Seeds::Global {
                first,
                max_starts: self.opts.max_starts,
            }
        } else {
            Seeds::List(first)
        };
        pb.fit(&o)
    }

    /// Splits each trial's fitted span [t0, t1] at `1 - holdout` of it:
    /// (fit part, held-out part).
    fn split(&self) -> (Vec<TrialSpec>, Vec<TrialSpec>) {
        let mut a = Vec::new();
        let mut b = Vec::new();
        for (s, &(t0, t1)) in self.specs.iter().zip(&self.spans) {
            let cut = t0 + (1.0 - self.opts.holdout) * (t1 - t0);
            let mut sa = s.clone();
            sa.table = s.table.window(f64::NEG_INFINITY, cut);
            let mut sb = s.clone();
            sb.table = s.table.window(cut + 1e-9, t1);
            a.push(sa);
            b.push(sb);
        }
        (a, b)
    }

    /// Held-out RMSE of a model text: fitted on the first part of each
    /// trial from its own full fit `prior` (local refit), predicting the
    /// rest.
    pub fn holdout_rmse(&self, text: &str, extra: &[String], prior: &FitResult) -> Option<f64> {
        let (a, b) = self.split();
        let mut ctx_opts = self.opts.clone();
        ctx_opts.fit.window = Some((0.0, f64::INFINITY));
        let sub = Ctx {
            name: self.name.clone(),
            original: self.original.clone(),
            specs: self.specs,
            spans: self.spans.clone(),
            opts: &ctx_opts,
            measured: self.measured.clone(),
            driven: self.driven.clone(),
            scales: self.scales,
            floor: self.floor,
        };
        let fa = sub.fit(text, &a, extra, Some(prior), false).ok()?;
        let pb = sub.problem(text, &b, extra).ok()?;
        let x: Vec<f64> = pb
            .vars
            .iter()
            .map(|v| fa.param(&v.name).map(|p| p.value).unwrap_or(v.guess))
            .collect();
        let r = pb.residuals(&x).ok()?;
        Some((r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64).sqrt())
    }
}
