//! `msk diagnose`: fit the declared model, look at the residual, add the
//! effects of the library (as language constructs) that explain it, refit,
//! and report the error before and after.
//!
//! Selection: every applicable effect is added in turn and refitted
//! (bounded LM from the current estimates); candidates are compared by BIC
//! with an effective sample size from the residual autocorrelation (so
//! coloured residuals of real data do not buy terms cheaply), and the best
//! must also predict held-out data (the last 30 % of each trial, fitted on
//! the first 70 %) better than the model without it. Effects are added
//! greedily while one passes; when the residual then stays well above the
//! noise floor, the library is reported exhausted. Candidates the data
//! cannot tell apart from the chosen one are reported with it.

// `!(x > y)` is written on purpose: it is true for NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod effects;

use crate::compile::session::Session;
use crate::diag::Result;
use crate::fit::{FitOptions, FitResult, Problem, Seeds, TrialSpec, stats};
use effects::{Candidate, Scales};
use rayon::prelude::*;
use serde_json::{Value, json};

#[derive(Clone, Debug)]
pub struct DiagnoseOptions {
    pub fit: FitOptions,
    /// At most this many effects are added.
    pub max_effects: usize,
    /// BIC must drop by more than this to add an effect (6: "strong").
    pub bic_margin: f64,
    /// Share of each trial held out for the prediction check.
    pub holdout: f64,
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
    /// BIC of the refit (with the stage's effective sample size).
    pub bic: f64,
    /// Its difference to the model before the stage (negative: better).
    pub dbic: f64,
    pub holdout_rmse: Option<f64>,
    /// Parameter names and fitted values of the effect.
    pub params: Vec<(String, f64, [f64; 2])>,
    pub chosen: bool,
    pub note: Option<String>,
}

/// Residual features of the declared model's fit.
#[derive(Clone, Debug, Default)]
pub struct Features {
    pub mean: f64,
    pub trend: f64,
    pub lag1: f64,
    pub ljung_box: f64,
    pub ljung_box_p: f64,
    pub corr_angle: f64,
    pub corr_velocity: f64,
    pub corr_sign_velocity: f64,
    pub corr_velocity_abs_velocity: f64,
    /// Shape of the measured amplitude envelope: linear (dry friction),
    /// exponential (viscous) or hyperbolic (quadratic drag), with the R^2 of each.
    pub envelope: Option<(String, [f64; 3])>,
    /// Change of the oscillation frequency per unit amplitude (Hz/rad).
    pub frequency_drift: Option<f64>,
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

/// BIC with an effective sample size: n_eff ln(RSS/n) + p ln(n_eff).
fn bic(r: &FitResult, n_eff: f64) -> f64 {
    let n = r.n as f64;
    let rss = r.rmse * r.rmse * n;
    n_eff * (rss / n).max(1e-300).ln() + r.params.len() as f64 * n_eff.ln()
}

/// Estimates of the noise level in the data: fourth differences, and the
/// quantisation of the instrument when it is known; weighted as the
/// residuals are, so it compares with the fit's RMSE.
pub fn noise_floor(pb: &Problem) -> f64 {
    let mut sum = 0.0;
    let mut n = 0.0;
    for t in &pb.trials {
        for c in &t.columns {
            let s = crate::fit::columns::noise(c, t.quantum) * c.weight;
            sum += s * s * c.measured.len() as f64;
            n += c.measured.len() as f64;
        }
    }
    (sum / n.max(1.0)).sqrt()
}

/// Peaks of |y - mean| (one per half period) and their times.
fn peaks(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    let m = y.iter().sum::<f64>() / y.len().max(1) as f64;
    let a: Vec<f64> = y.iter().map(|v| (v - m).abs()).collect();
    let mut out = Vec::new();
    // Between sign changes of y - m, the largest |y - m|.
    let mut start = 0;
    for k in 1..y.len() {
        if (y[k] - m).signum() != (y[k - 1] - m).signum() || k == y.len() - 1 {
            if k - start > 3 && start > 0 {
                let (kk, v) = (start..k)
                    .map(|i| (i, a[i]))
                    .fold((start, 0.0), |acc, x| if x.1 > acc.1 { x } else { acc });
                out.push((t[kk], v));
            }
            start = k;
        }
    }
    out
}

fn r2(x: &[f64], y: &[f64]) -> f64 {
    let c = stats::correlation(x, y);
    c * c
}

fn features(pb: &Problem, res: &FitResult) -> Features {
    let r = &res.residuals;
    let mut f = Features {
        mean: r.iter().sum::<f64>() / r.len().max(1) as f64,
        lag1: stats::autocorr(r, 1),
        ..Features::default()
    };
    let (q, p) = stats::ljung_box(r, 20);
    f.ljung_box = q;
    f.ljung_box_p = p;
    // Per-sample signals of the first column of every trial, concatenated.
    let mut times = Vec::new();
    let mut ang = Vec::new();
    let mut rr = Vec::new();
    let mut off = 0;
    for t in &pb.trials {
        let nt = t.times.len();
        let col = &t.columns[0];
        times.extend(&t.times);
        ang.extend(&col.measured);
        rr.extend(&r[off..off + nt]);
        off += t.n_residuals();
    }
    f.trend = stats::slope(&times, &rr);
    let mut vel = Vec::new();
    for t in &pb.trials {
        let y = &t.columns[0].measured;
        let n = y.len();
        for k in 0..n {
            let (a, b) = (k.saturating_sub(2), (k + 2).min(n - 1));
            vel.push(if b > a {
                (y[b] - y[a]) / (t.times[b] - t.times[a])
            } else {
                0.0
            });
        }
    }
    let sgn: Vec<f64> = vel.iter().map(|v| v.signum()).collect();
    let vav: Vec<f64> = vel.iter().map(|v| v * v.abs()).collect();
    f.corr_angle = stats::correlation(&rr, &ang);
    f.corr_velocity = stats::correlation(&rr, &vel);
    f.corr_sign_velocity = stats::correlation(&rr, &sgn);
    f.corr_velocity_abs_velocity = stats::correlation(&rr, &vav);
    // Envelope of the first trial's measurement.
    if let Some(t) = pb.trials.first() {
        let pk = peaks(&t.times, &t.columns[0].measured);
        if pk.len() >= 6 {
            let pt: Vec<f64> = pk.iter().map(|p| p.0).collect();
            let pa: Vec<f64> = pk.iter().map(|p| p.1).collect();
            let ln: Vec<f64> = pa.iter().map(|a| a.max(1e-12).ln()).collect();
            let inv: Vec<f64> = pa.iter().map(|a| 1.0 / a.max(1e-12)).collect();
            let s = [r2(&pt, &pa), r2(&pt, &ln), r2(&pt, &inv)];
            let names = ["linear", "exponential", "hyperbolic"];
            let best = (0..3).fold(0, |b, i| if s[i] > s[b] { i } else { b });
            f.envelope = Some((names[best].to_string(), s));
            // Frequency against amplitude: half periods between peaks.
            let hp: Vec<f64> = pt.windows(2).map(|w| 0.5 / (w[1] - w[0])).collect();
            let am: Vec<f64> = pa.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
            f.frequency_drift = Some(stats::slope(&am, &hp));
        }
    }
    f
}

/// The torque and speed of the motion, for the bounds of new parameters.
fn scales(pb: &Problem, x: &[f64]) -> Scales {
    let mut torque: f64 = 0.0;
    let mut speed: f64 = 0.0;
    if let Some(t) = pb.trials.first() {
        let m = &t.ev.model;
        let p = pb.trial_params(0, x);
        let names: Vec<String> = m
            .quantities
            .iter()
            .filter(|q| q.name.starts_with("gravity.torque") || q.name.ends_with("_dot"))
            .map(|q| q.name.clone())
            .collect();
        if let Ok(mut st) =
            crate::sim::Stepper::new(&t.ev, Some(&p), 0.0, None, t.inputs.clone(), pb.method)
        {
            let t_end = *t.times.last().unwrap_or(&1.0);
            if st.advance_to(t_end).is_ok()
                && let Ok(rows) = st.solution().sample(&t.times, &names)
            {
                for row in rows {
                    for (i, n) in names.iter().enumerate() {
                        if n.starts_with("gravity") {
                            torque = torque.max(row[i].abs());
                        } else {
                            speed = speed.max(row[i].abs());
                        }
                    }
                }
            }
        }
    }
    Scales {
        torque: if torque > 0.0 { torque } else { 1.0 },
        speed: if speed > 0.0 { speed } else { 1.0 },
    }
}

/// Splits each trial's fitted span [t0, t1] at `1 - holdout` of it:
/// (fit part, held-out part).
fn split(
    specs: &[TrialSpec],
    spans: &[(f64, f64)],
    holdout: f64,
) -> (Vec<TrialSpec>, Vec<TrialSpec>) {
    let mut a = Vec::new();
    let mut b = Vec::new();
    for (s, &(t0, t1)) in specs.iter().zip(spans) {
        let cut = t0 + (1.0 - holdout) * (t1 - t0);
        let mut sa = s.clone();
        sa.table = s.table.window(f64::NEG_INFINITY, cut);
        let mut sb = s.clone();
        sb.table = s.table.window(cut + 1e-9, t1);
        a.push(sa);
        b.push(sb);
    }
    (a, b)
}

/// Fits a model text with seeds from earlier estimates (by name).
fn fit_text(
    name: &str,
    text: &str,
    specs: &[TrialSpec],
    opts: &FitOptions,
    prior: Option<&FitResult>,
    extra: &[String],
) -> Result<(Problem, FitResult)> {
    let session = Session::from_text(name, text)?;
    let mut o = opts.clone();
    if let Some(list) = &mut o.estimate {
        list.extend(extra.iter().cloned());
    }
    o.progress = None;
    let pb = Problem::new(&session, specs, &o)?;
    if let Some(pr) = prior {
        // From the earlier estimates, the new parameters at their guess
        // and at a tenth of it (a large dry friction can stop the swing in
        // the wrong place and trap the optimiser).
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
        let (a, b) = (seed(1.0), seed(0.1));
        o.seeds = Seeds::List(if a == b { vec![a] } else { vec![a, b] });
    }
    let r = pb.fit(&o)?;
    Ok((pb, r))
}

/// Held-out RMSE of a model text: fitted on the first part of each trial
/// from `prior`, predicting the rest.
fn holdout_rmse(
    name: &str,
    text: &str,
    specs: &[TrialSpec],
    spans: &[(f64, f64)],
    opts: &DiagnoseOptions,
    prior: &FitResult,
    extra: &[String],
) -> Option<f64> {
    let (a, b) = split(specs, spans, opts.holdout);
    let mut fo = opts.fit.clone();
    fo.window = Some((0.0, f64::INFINITY));
    let (_, fa) = fit_text(name, text, &a, &fo, Some(prior), extra).ok()?;
    let session = Session::from_text(name, text).ok()?;
    let mut o = fo.clone();
    if let Some(list) = &mut o.estimate {
        list.extend(extra.iter().cloned());
    }
    let pb = Problem::new(&session, &b, &o).ok()?;
    let x: Vec<f64> = pb
        .vars
        .iter()
        .map(|v| fa.param(&v.name).map(|p| p.value).unwrap_or(v.guess))
        .collect();
    let r = pb.residuals(&x).ok()?;
    Some((r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64).sqrt())
}

/// Refits one candidate from the current estimates; a failure is kept as
/// its message.
fn fit_candidate(
    name: &str,
    c: Candidate,
    specs: &[TrialSpec],
    opts: &DiagnoseOptions,
    current: &FitResult,
    added_params: &[String],
) -> (Candidate, Option<FitResult>, Option<String>) {
    let extra: Vec<String> = added_params
        .iter()
        .cloned()
        .chain(c.params.iter().map(|p| p.name.clone()))
        .collect();
    match fit_text(name, &c.text, specs, &opts.fit, Some(current), &extra) {
        Ok((_, r)) => (c, Some(r), None),
        Err(e) => {
            let m = e.message().to_string();
            (c, None, Some(m))
        }
    }
}

/// Effects that one pendulum seen through its angle cannot tell apart.
const EQUIVALENT: &[(&str, &str, &str)] = &[(
    "sensor_offset",
    "gravity_tilt",
    "a gravity-direction offset and a sensor offset both shift the equilibrium the angle swings about; they differ only through the start state",
)];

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
    let name = session.source().name.clone();
    let pb0 = Problem::new(session, specs, &opts.fit)?;
    let base = pb0.fit(&opts.fit)?;
    let floor = noise_floor(&pb0);
    let spans: Vec<(f64, f64)> = pb0
        .trials
        .iter()
        .map(|t| (t.times[0], *t.times.last().unwrap_or(&t.times[0])))
        .collect();
    let feats = features(&pb0, &base);
    let sc = scales(&pb0, &base.x);
    let measured: Vec<effects::Measured> = {
        let mut v: Vec<effects::Measured> = Vec::new();
        for t in &pb0.trials {
            for c in &t.columns {
                if !v.iter().any(|m| m.name == c.data) {
                    let all: Vec<f64> = pb0
                        .trials
                        .iter()
                        .flat_map(|t| t.columns.iter().filter(|k| k.data == c.data))
                        .flat_map(|k| k.measured.iter().copied())
                        .collect();
                    v.push(effects::Measured::new(&c.data, c.dim, &all));
                }
            }
        }
        v
    };
    let driven: Vec<String> = specs
        .iter()
        .flat_map(|s| s.table.names.iter().cloned())
        .filter(|n| pb0.trials[0].ev.model.input_index(n).is_some())
        .collect();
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
    for (e, why) in effects::NOT_OFFERED {
        notes.push(format!("{e}: not tried ({why})"));
    }
    let mut text = session.source().text.clone();
    let mut current = base.clone();
    let mut chosen: Vec<String> = Vec::new();
    let mut added_params: Vec<String> = Vec::new();
    let mut all: Vec<CandidateResult> = Vec::new();
    let mut equivalent = Vec::new();
    let mut eq_note = None;
    for stage in 0..opts.max_effects {
        // At or below the noise floor nothing is left to explain. No
        // whiteness test here: the integrator's error on exact data is far
        // below the floor yet never white.
        if current.rmse <= 1.05 * floor {
            break;
        }
        // The model of this stage, parsed for the effects' edits of it.
        let staged;
        let stage_session = if text == session.source().text {
            session
        } else {
            staged = Session::from_text(name.clone(), text.clone())?;
            &staged
        };
        let file = stage_session.file();
        let cands: Vec<Candidate> = effects::candidates(&text, file, &measured, &driven, sc)
            .into_iter()
            .filter(|c| !chosen.iter().any(|e| e == c.effect))
            .collect();
        if cands.is_empty() {
            break;
        }
        let n_cands = cands.len();
        let done = std::sync::atomic::AtomicUsize::new(0);
        say(format!(
            "diagnose: stage {}: refitting {n_cands} candidates",
            stage + 1
        ));
        let fits: Vec<(Candidate, Option<FitResult>, Option<String>)> = cands
            .into_par_iter()
            .map(|c| {
                let r = fit_candidate(&name, c, specs, opts, &current, &added_params);
                let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                if let Some(b) = &opts.progress {
                    b.inc(1);
                }
                say(format!(
                    "diagnose: stage {}: {k}/{n_cands} candidates refitted",
                    stage + 1
                ));
                r
            })
            .collect();
        // Common effective sample size: that of the best-fitting candidate.
        let n_eff = fits
            .iter()
            .filter_map(|f| f.1.as_ref())
            .chain(std::iter::once(&current))
            .min_by(|a, b| a.rmse.total_cmp(&b.rmse))
            .map(|r| r.n_eff)
            .unwrap_or(current.n as f64);
        let bic_cur = bic(&current, n_eff);
        let mut results: Vec<(usize, CandidateResult, Option<FitResult>)> = Vec::new();
        for (i, (c, r, err)) in fits.into_iter().enumerate() {
            let (rmse, mae, b, params, note) = match &r {
                Some(r) => {
                    let ps: Vec<(String, f64, [f64; 2])> = c
                        .params
                        .iter()
                        .filter_map(|p| r.param(&p.name).map(|q| (p.name.clone(), q.value, q.ci95)))
                        .collect();
                    // A new parameter the data cannot pin down (it trades
                    // off against another) explains nothing by itself.
                    let loose = c.params.iter().find_map(|p| {
                        let q = r.param(&p.name)?;
                        if q.identifiable {
                            return None;
                        }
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
                        Some(match partner {
                            Some(pn) if !pn.is_empty() => format!("`{}` is not pinned down: it trades off against {pn}", p.name),
                            _ => format!("`{}` is not pinned down by the data (interval wider than its value)", p.name),
                        })
                    });
                    (r.rmse, r.mae, bic(r, n_eff), ps, loose)
                }
                None => (
                    f64::NAN,
                    f64::NAN,
                    f64::INFINITY,
                    vec![],
                    err.map(|e| format!("refit failed: {e}")),
                ),
            };
            results.push((
                i,
                CandidateResult {
                    effect: c.effect.to_string(),
                    target: c.target.clone(),
                    description: c.description.clone(),
                    stage,
                    rmse,
                    mae,
                    bic: b,
                    dbic: b - bic_cur,
                    holdout_rmse: None,
                    params,
                    chosen: false,
                    note,
                },
                r,
            ));
        }
        let cands_again = effects::candidates(&text, file, &measured, &driven, sc);
        // Best passing candidate by BIC.
        let mut order: Vec<usize> = (0..results.len()).collect();
        order.sort_by(|&a, &b| results[a].1.dbic.total_cmp(&results[b].1.dbic));
        let mut accepted = None;
        for &i in order.iter().take(3) {
            let cr = &results[i].1;
            if !(cr.dbic < -opts.bic_margin) || cr.note.is_some() {
                continue;
            }
            let Some(c) = cands_again
                .iter()
                .find(|c| c.effect == cr.effect && c.target == cr.target)
            else {
                continue;
            };
            let extra_new: Vec<String> = added_params
                .iter()
                .cloned()
                .chain(c.params.iter().map(|p| p.name.clone()))
                .collect();
            say(format!(
                "diagnose: stage {}: held-out check of {}",
                stage + 1,
                cr.effect
            ));
            let ho_c = holdout_rmse(
                &name,
                &c.text,
                specs,
                &spans,
                opts,
                results[i].2.as_ref().unwrap_or(&current),
                &extra_new,
            );
            let ho_b = holdout_rmse(&name, &text, specs, &spans, opts, &current, &added_params);
            results[i].1.holdout_rmse = ho_c;
            match (ho_c, ho_b) {
                (Some(a), Some(b)) if a < b => {
                    accepted = Some((i, c.clone()));
                    break;
                }
                (Some(a), Some(b)) => {
                    results[i].1.note = Some(format!(
                        "fits better but predicts held-out data worse ({a:.3e} vs {b:.3e} without it)"
                    ));
                }
                _ => {
                    results[i].1.note = Some("the held-out check could not be run".into());
                }
            }
        }
        let Some((i, c)) = accepted else {
            all.extend(results.into_iter().map(|r| r.1));
            break;
        };
        results[i].1.chosen = true;
        let best_bic = results[i].1.dbic;
        let best_rmse = results[i].1.rmse;
        {
            // Explanations the data cannot tell apart from the chosen one.
            for (k, (_, cr, _)) in results.iter().enumerate() {
                if k == i || cr.note.is_some() {
                    continue;
                }
                let close =
                    cr.dbic - best_bic < 2.0 && (cr.rmse - best_rmse).abs() <= 0.02 * best_rmse;
                let known = EQUIVALENT.iter().find(|(a, b, _)| {
                    (*a == c.effect && *b == cr.effect) || (*b == c.effect && *a == cr.effect)
                });
                if close && !equivalent.contains(&cr.effect) {
                    equivalent.push(cr.effect.clone());
                    if let Some((_, _, why)) = known
                        && !why.is_empty()
                    {
                        eq_note = Some(why.to_string());
                    }
                }
            }
        }
        chosen.push(c.effect.to_string());
        added_params.extend(c.params.iter().map(|p| p.name.clone()));
        text = c.text.clone();
        current = results[i].2.clone().unwrap_or(current);
        all.extend(results.into_iter().map(|r| r.1));
    }
    if let Some(b) = &opts.progress {
        b.finish_and_clear();
    }
    let (_, p_white) = stats::ljung_box(&current.residuals, 20);
    let exhausted = current.rmse > 1.5 * floor && p_white < 0.01;
    if exhausted {
        notes.push(format!(
            "the library is exhausted: after {} the residual RMSE {:.3e} stays {:.1} times the noise floor {:.3e} and is not white (Ljung-Box p = {:.1e}); what remains is not one of the effects tried",
            if chosen.is_empty() { "the declared model".to_string() } else { chosen.join(" + ") },
            current.rmse,
            current.rmse / floor.max(1e-300),
            floor,
            p_white
        ));
    }
    if let Some(q) = pb0.trials.iter().filter_map(|t| t.quantum).next() {
        notes.push(format!(
            "the instrument quantises at {q:.3e}: its RMS error q/sqrt(12) = {:.3e} is part of the noise floor",
            q / 12f64.sqrt()
        ));
    }
    Ok(Diagnosis {
        effect: chosen.first().cloned(),
        effects: chosen,
        before: errors(&base),
        after: errors(&current),
        base,
        fit: current,
        candidates: all,
        equivalent,
        equivalence_note: eq_note,
        noise_floor: floor,
        exhausted,
        features: feats,
        augmented: text,
        notes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

impl Diagnosis {
    /// JSON of `msk diagnose --json` (docs/design.md).
    pub fn to_json(&self) -> Value {
        let fitj = self.fit.to_json();
        let f = &self.features;
        json!({
            "effect": self.effect,
            "effects": self.effects,
            "parameters": fitj["parameters"],
            "before": {"rmse": self.before.rmse, "mae": self.before.mae},
            "after": {"rmse": self.after.rmse, "mae": self.after.mae},
            "candidates": self.candidates.iter().map(|c| json!({
                "effect": c.effect, "target": c.target, "stage": c.stage,
                "bic": num(c.bic), "dbic": num(c.dbic), "rmse": num(c.rmse), "mae": num(c.mae),
                "holdout_rmse": c.holdout_rmse, "chosen": c.chosen,
                "parameters": c.params.iter().map(|(n, v, ci)| json!({"name": n, "value": v, "ci95": [num(ci[0]), num(ci[1])]})).collect::<Vec<_>>(),
                "description": c.description, "note": c.note,
            })).collect::<Vec<_>>(),
            "equivalent": self.equivalent,
            "equivalence_note": self.equivalence_note,
            "noise_floor": self.noise_floor,
            "library_exhausted": self.exhausted,
            "features": {
                "mean": f.mean, "trend": f.trend, "lag1_autocorrelation": f.lag1,
                "ljung_box": f.ljung_box, "ljung_box_p": f.ljung_box_p,
                "corr_angle": f.corr_angle, "corr_velocity": f.corr_velocity,
                "corr_sign_velocity": f.corr_sign_velocity,
                "corr_velocity_abs_velocity": f.corr_velocity_abs_velocity,
                "envelope": f.envelope.as_ref().map(|(s, r)| json!({"shape": s, "r2_linear": r[0], "r2_exponential": r[1], "r2_hyperbolic": r[2]})),
                "frequency_drift_hz_per_rad": f.frequency_drift,
            },
            "notes": self.notes,
            "seconds": self.seconds,
        })
    }

    pub fn text(&self) -> String {
        let mut s = String::new();
        match &self.effect {
            Some(_) => s.push_str(&format!("effect: {}\n", self.effects.join(" + "))),
            None => s.push_str("effect: none (nothing explains the residual better than noise)\n"),
        }
        s.push_str(&format!(
            "before: RMSE {:.4e}  MAE {:.4e}\nafter:  RMSE {:.4e}  MAE {:.4e}\nnoise floor {:.3e}\n",
            self.before.rmse, self.before.mae, self.after.rmse, self.after.mae, self.noise_floor
        ));
        if !self.equivalent.is_empty() {
            s.push_str(&format!(
                "the data cannot tell it apart from: {}{}\n",
                self.equivalent.join(", "),
                self.equivalence_note
                    .as_ref()
                    .map(|n| format!(" ({n})"))
                    .unwrap_or_default()
            ));
        }
        s.push_str("candidates (BIC relative to the model before each stage):\n");
        for c in &self.candidates {
            s.push_str(&format!(
                "  [{}] {:<22} {:<10} dBIC {:>10.1}  RMSE {:.4e}{}{}\n",
                c.stage,
                c.effect,
                c.target,
                c.dbic,
                c.rmse,
                if c.chosen { "  CHOSEN" } else { "" },
                c.note
                    .as_ref()
                    .map(|n| format!("  ({n})"))
                    .unwrap_or_default()
            ));
        }
        s.push_str(&self.fit.text());
        for n in &self.notes {
            s.push_str(&format!("note: {n}\n"));
        }
        s
    }
}
