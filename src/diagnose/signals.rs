//! Signals of a fit: the noise floor of the data, features of the
//! residual (envelope shape, correlations with the motion), and the torque
//! and speed scales that size new parameters' bounds.

use super::effects::Scales;
use crate::fit::{FitResult, Problem, stats};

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

pub fn features(pb: &Problem, res: &FitResult) -> Features {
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
pub fn scales(pb: &Problem, x: &[f64]) -> Scales {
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
