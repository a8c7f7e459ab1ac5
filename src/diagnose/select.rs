//! The selection rule of one stage (see the module documentation of
//! `diagnose`): screening, global refits of the shortlist, evidence judged
//! with the candidate's own noise, pinned-down parameters, the held-out
//! check; and the re-check of earlier effects after an addition.

// `!(x > y)` is written on purpose: it is true for NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::effects::{Candidate, num_text};
use super::refit::{Ctx, Model};
use super::{CandidateResult, Equivalence};
use crate::diag::Result;
use crate::fit::FitResult;
use rayon::prelude::*;

/// Candidates of a stage refitted by global search (best by screening).
const SHORTLIST: usize = 2;

/// A candidate fitting within this factor of the noise floor is at it:
/// the held-out check cannot reject it.
const AT_FLOOR: f64 = 1.1;

/// Effects that one pendulum seen through its angle cannot tell apart.
const EQUIVALENT: &[(&str, &str, &str)] = &[(
    "sensor_offset",
    "gravity_tilt",
    "a gravity-direction offset and a sensor offset both shift the equilibrium the angle swings about; they differ only through the start state",
)];

fn rss(r: &FitResult) -> f64 {
    (r.rmse * r.rmse * r.n as f64).max(1e-300)
}

/// BIC with an effective sample size: n_eff ln(RSS/n) + p ln(n_eff).
fn bic(r: &FitResult, n_eff: f64) -> f64 {
    n_eff * (rss(r) / r.n.max(1) as f64).ln() + r.params.len() as f64 * n_eff.ln()
}

/// (BIC of `big`, BIC of `small`) both with `big`'s effective sample size:
/// the evidence is judged with the noise of the model being judged.
fn bic_pair(big: &FitResult, small: &FitResult) -> (f64, f64) {
    let ne = big.n_eff.max(1.0);
    (bic(big, ne), bic(small, ne))
}

/// Why the effect's own parameters do not count, if they do not: not
/// pinned down against their range, or an interval containing the value
/// at which the effect vanishes.
fn unpinned(c: &Candidate, r: &FitResult) -> Option<String> {
    for p in &c.params {
        let Some(q) = r.param(&p.name) else {
            return Some(format!("`{}` is missing from the refit", p.name));
        };
        let ci = format!(
            "[{}, {}]",
            num_text(q.ci95[0] / p.factor),
            num_text(q.ci95[1] / p.factor)
        );
        if !q.identifiable {
            let partner = r
                .singular
                .iter()
                .find(|d| d.direction.iter().any(|(n, _)| n == &p.name))
                .map(|d| {
                    d.direction
                        .iter()
                        .filter(|(n, _)| n != &p.name)
                        .map(|(n, _)| n.clone())
                        .collect::<Vec<_>>()
                        .join(", ")
                });
            return Some(match partner {
                Some(pn) if !pn.is_empty() => {
                    format!(
                        "`{}` is not pinned down: it trades off against {pn}",
                        p.name
                    )
                }
                // Within a tenth of its range, a magnitude is loose because
                // its interval is wider than its value (fit's rule).
                _ if (q.ci95[1] - q.ci95[0]) / 2.0
                    < crate::fit::PINNED_SHARE * (p.upper - p.lower) =>
                {
                    format!(
                        "`{}` is not pinned down: its 95 % interval {ci} {} is wider than its value",
                        p.name, p.unit
                    )
                }
                _ => format!(
                    "`{}` is not pinned down: its 95 % interval {ci} {} is wider than a tenth of its range [{}, {}]",
                    p.name,
                    p.unit,
                    num_text(p.lower / p.factor),
                    num_text(p.upper / p.factor)
                ),
            });
        }
        if let Some(z) = p.null
            && q.ci95[0] <= z
            && z <= q.ci95[1]
        {
            return Some(format!(
                "`{}`'s 95 % interval {ci} {} contains {} (no effect)",
                p.name,
                p.unit,
                num_text(z / p.factor)
            ));
        }
    }
    None
}

/// A candidate's row from its refit (or the refit's failure).
fn result_of(
    c: &Candidate,
    stage: usize,
    fit: &std::result::Result<FitResult, String>,
    before: &FitResult,
    global: bool,
) -> CandidateResult {
    let mut cr = CandidateResult {
        effect: c.effect.to_string(),
        target: c.target.clone(),
        description: c.description.clone(),
        stage,
        rmse: f64::NAN,
        mae: f64::NAN,
        bic: f64::INFINITY,
        bic_before: f64::NAN,
        dbic: f64::INFINITY,
        holdout_rmse: None,
        params: Vec::new(),
        starts: 0,
        reproduced: 0,
        global,
        chosen: false,
        note: None,
    };
    match fit {
        Ok(r) => {
            let (b, b0) = bic_pair(r, before);
            cr.rmse = r.rmse;
            cr.mae = r.mae;
            cr.bic = b;
            cr.bic_before = b0;
            cr.dbic = b - b0;
            cr.starts = r.starts.len();
            cr.reproduced = r.reproduced;
            cr.params = c
                .params
                .iter()
                .filter_map(|p| r.param(&p.name).map(|q| (p.name.clone(), q.value, q.ci95)))
                .collect();
            cr.note = unpinned(c, r);
        }
        Err(e) => cr.note = Some(format!("refit failed: {e}")),
    }
    cr
}

/// What a stage found.
pub struct Stage {
    pub results: Vec<CandidateResult>,
    pub chosen: Option<Model>,
    pub equivalences: Vec<Equivalence>,
}

type Refit = std::result::Result<FitResult, String>;

/// One stage: every candidate added to `cur` in turn.
pub fn stage(ctx: &Ctx, cur: &Model, stage: usize, say: &(dyn Fn(String) + Sync)) -> Result<Stage> {
    let cands: Vec<Candidate> = ctx
        .candidates(&cur.text)?
        .into_iter()
        .filter(|c| !cur.effects.iter().any(|(e, _)| e == c.effect))
        .collect();
    let n = cands.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    say(format!(
        "diagnose: stage {}: refitting {n} candidates",
        stage + 1
    ));
    let extra = |c: &Candidate| -> Vec<String> {
        cur.params
            .iter()
            .cloned()
            .chain(c.params.iter().map(|p| p.name.clone()))
            .collect()
    };
    // Screening: a local refit of each from the current estimates.
    let mut fits: Vec<Refit> = cands
        .par_iter()
        .map(|c| {
            let r = ctx
                .fit(&c.text, ctx.specs, &extra(c), Some(&cur.fit), false)
                .map_err(|e| e.message().to_string());
            let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            if let Some(b) = &ctx.opts.progress {
                b.inc(1);
            }
            say(format!(
                "diagnose: stage {}: {k}/{n} candidates refitted",
                stage + 1
            ));
            r
        })
        .collect();
    let mut results: Vec<CandidateResult> = cands
        .iter()
        .zip(&fits)
        .map(|(c, f)| result_of(c, stage, f, &cur.fit, false))
        .collect();
    // The shortlist, refitted globally.
    let mut order: Vec<usize> = (0..n).filter(|&i| results[i].dbic.is_finite()).collect();
    order.sort_by(|&a, &b| results[a].dbic.total_cmp(&results[b].dbic));
    order.truncate(SHORTLIST);
    for &i in &order {
        say(format!(
            "diagnose: stage {}: global refit of {}",
            stage + 1,
            cands[i].effect
        ));
        let g = ctx
            .fit(
                &cands[i].text,
                ctx.specs,
                &extra(&cands[i]),
                fits[i].as_ref().ok(),
                true,
            )
            .map_err(|e| e.message().to_string());
        // Keep the better of the screening and the global refit.
        let better = match (&g, &fits[i]) {
            (Ok(a), Ok(b)) => a.cost <= b.cost,
            (Ok(_), Err(_)) => true,
            _ => false,
        };
        if better {
            fits[i] = g;
        }
        results[i] = result_of(&cands[i], stage, &fits[i], &cur.fit, true);
    }
    order.sort_by(|&a, &b| results[a].dbic.total_cmp(&results[b].dbic));
    let margin = ctx.opts.bic_margin;
    let mut accepted = None;
    for &i in &order {
        if !(results[i].dbic < -margin) || results[i].note.is_some() {
            continue;
        }
        let Ok(fit) = &fits[i] else { continue };
        if fit.rmse <= AT_FLOOR * ctx.floor {
            accepted = Some(i);
            break;
        }
        say(format!(
            "diagnose: stage {}: held-out check of {}",
            stage + 1,
            cands[i].effect
        ));
        let ho_c = ctx.holdout_rmse(&cands[i].text, &extra(&cands[i]), fit);
        let ho_b = ctx.holdout_rmse(&cur.text, &cur.params, &cur.fit);
        results[i].holdout_rmse = ho_c;
        match (ho_c, ho_b) {
            (Some(a), Some(b)) if a < b => {
                accepted = Some(i);
                break;
            }
            (Some(a), Some(b)) => {
                results[i].note = Some(format!(
                    "fits better but predicts held-out data worse ({a:.3e} vs {b:.3e} without it)"
                ));
            }
            _ => results[i].note = Some("the held-out check could not be run".into()),
        }
    }
    let Some(i) = accepted else {
        return Ok(Stage {
            results,
            chosen: None,
            equivalences: Vec::new(),
        });
    };
    results[i].chosen = true;
    let equivalences = equivalents(&results, i, &order, margin);
    let c = &cands[i];
    let mut effects = cur.effects.clone();
    effects.push((c.effect.to_string(), c.target.clone()));
    let chosen = Model {
        text: c.text.clone(),
        effects,
        params: extra(c),
        fit: fits[i].clone().map_err(crate::diag::Error::msg)?,
    };
    Ok(Stage {
        results,
        chosen: Some(chosen),
        equivalences,
    })
}

/// Shortlisted candidates that fit as well as the chosen one (RMSE within
/// 2 %, evidence as strong, parameters pinned down).
fn equivalents(
    results: &[CandidateResult],
    i: usize,
    order: &[usize],
    margin: f64,
) -> Vec<Equivalence> {
    let best = &results[i];
    order
        .iter()
        .filter(|&&k| k != i)
        .map(|&k| &results[k])
        .filter(|cr| {
            cr.note.is_none()
                && cr.dbic < -margin
                && (cr.rmse - best.rmse).abs() <= 0.02 * best.rmse
                && cr.effect != best.effect
        })
        .map(|cr| {
            let known = EQUIVALENT.iter().find(|(a, b, _)| {
                (*a == best.effect && *b == cr.effect) || (*b == best.effect && *a == cr.effect)
            });
            Equivalence {
                chosen: best.effect.clone(),
                equivalent: cr.effect.clone(),
                reason: match known {
                    Some((_, _, why)) => why.to_string(),
                    None => format!(
                        "{} on {} fits as well (RMSE {:.4e} vs {:.4e}) with as strong evidence",
                        cr.effect, cr.target, cr.rmse, best.rmse
                    ),
                },
            }
        })
        .collect()
}

/// After an addition, each earlier effect is refitted away; one the
/// bigger model no longer needs (judged with the bigger model's noise, as
/// its addition was) is dropped.
pub fn recheck(
    ctx: &Ctx,
    mut m: Model,
    say: &(dyn Fn(String) + Sync),
    dropped: &mut Vec<String>,
) -> Result<Model> {
    let mut k = 0;
    while m.effects.len() >= 2 && k + 1 < m.effects.len() {
        let mut without = m.effects.clone();
        let (gone, target) = without.remove(k);
        say(format!("diagnose: re-checking {gone}"));
        let (text, params) = ctx.compose(&without)?;
        let Ok(fit) = ctx.fit(&text, ctx.specs, &params, Some(&m.fit), true) else {
            k += 1;
            continue;
        };
        let (b, b0) = bic_pair(&m.fit, &fit);
        if b - b0 < -ctx.opts.bic_margin {
            k += 1;
            continue;
        }
        dropped.push(format!(
            "{gone} on {target} dropped after {} was added: without it the RMSE is {:.4e} (with it {:.4e}, dBIC {:.1})",
            m.effects.last().map(|e| e.0.as_str()).unwrap_or(""),
            fit.rmse,
            m.fit.rmse,
            b - b0
        ));
        m = Model {
            text,
            effects: without,
            params,
            fit,
        };
    }
    Ok(m)
}
