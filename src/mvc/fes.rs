//! FES prediction (thesis chapter 7): the elbow movement that a step of
//! biceps contractile force causes, simulated with the model's FES
//! experiment (posture, re-measured arm mass, start angle), and the force
//! scale factor that makes the simulation agree with what was measured.
//!
//! The experiment drives the contractile input with `scale * F` where F
//! and the scale are model parameters (`F_fes`, `fes_scale` in
//! models/elbow.msk), so every prediction is an ordinary simulation of the
//! compiled model with two parameter values changed.

use super::{Direction, Geometry, Rig, lsq};
use crate::compile::Compiled;
use crate::diag::{Error, Result};
use crate::eval::Evaluator;
use crate::ir::expr::Node;
use crate::sim::{self, Inputs, Method, Stepper};
use serde::Serialize;

/// The isometric FES measurement (thesis 7.3.2, Table 7.4).
#[derive(Clone, Copy, Debug)]
pub struct Isometric {
    /// Joint angle during the isometric contraction (rad).
    pub angle: f64,
    /// Force-plate reading minus reference (N, negative on the rig).
    pub measured: f64,
    pub measured_sd: f64,
    pub rig: Rig,
}

/// What was measured in the movement experiment (Table 7.5), rad.
#[derive(Clone, Copy, Debug)]
pub struct Measured {
    pub start: f64,
    pub start_sd: f64,
    pub steady: f64,
    pub steady_sd: f64,
}

#[derive(Clone, Debug)]
pub struct Options {
    /// Parameter holding the force step (N) and its factor.
    pub force_param: String,
    pub scale_param: String,
    /// Simulated span (default: the experiment's duration, else 10 s).
    pub t_end: Option<f64>,
    pub dt: f64,
    pub isometric: Option<Isometric>,
    pub measured: Option<Measured>,
    /// A measured trajectory (time s, angle rad) to fit the scale to.
    pub trajectory: Option<Vec<(f64, f64)>>,
    /// Further scale factors to show (e.g. the thesis's fitted ones).
    pub compare: Vec<(String, f64)>,
    /// The thesis's own simulated steady angles (scale, rad), shown beside
    /// msk's at the same scale.
    pub thesis: Vec<(f64, f64)>,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            force_param: "F_fes".into(),
            scale_param: "fes_scale".into(),
            t_end: None,
            dt: 0.01,
            isometric: None,
            measured: None,
            trajectory: None,
            compare: Vec::new(),
            thesis: Vec::new(),
        }
    }
}

/// The CE force derived from the isometric measurement (Eqns 6.8-6.10).
#[derive(Clone, Debug, Serialize)]
pub struct IsometricForce {
    pub angle_deg: f64,
    pub measured_n: f64,
    pub load_n: f64,
    pub moment_nm: f64,
    pub moment_arm_m: f64,
    pub force_n: f64,
    pub force_sd_n: f64,
}

/// One simulated FES movement.
#[derive(Clone, Debug, Serialize)]
pub struct Prediction {
    pub label: String,
    /// Contractile force applied (scale x F).
    pub force_n: f64,
    pub scale: f64,
    /// Angle at the end of the simulation.
    pub steady_deg: f64,
    /// |change| over the last second is below 0.2 deg.
    pub settled: bool,
    /// Time to 90 % of the change from the start angle (s).
    pub t90_s: Option<f64>,
    /// The time course, on `FesReport::time_s`.
    #[serde(skip)]
    pub theta_deg: Vec<f64>,
}

/// A fitted force scale factor.
#[derive(Clone, Debug, Serialize)]
pub struct ScaleFit {
    pub scale: f64,
    pub ci95: [f64; 2],
    pub force_n: f64,
    pub steady_deg: f64,
    /// Residual RMS (deg) for a trajectory fit.
    pub rmse_deg: Option<f64>,
    pub points: usize,
}

/// A steady angle the thesis simulated (Figs 7.8-7.9) and msk's at the
/// same force scale.
#[derive(Clone, Debug, Serialize)]
pub struct ThesisSimulation {
    pub scale: f64,
    pub force_n: f64,
    pub thesis_deg: f64,
    pub msk_deg: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct FesReport {
    pub subject: Option<String>,
    pub experiment: Option<String>,
    pub muscle: String,
    pub alpha_deg: Option<f64>,
    pub m_arm_kg: Option<f64>,
    pub start_deg: f64,
    /// The experiment's force step F (thesis Table 7.4's value).
    pub experiment_force_n: f64,
    pub isometric: Option<IsometricForce>,
    pub predictions: Vec<Prediction>,
    pub measured_start_deg: Option<[f64; 2]>,
    pub measured_steady_deg: Option<[f64; 2]>,
    /// Scale that brings the steady angle to the measured one.
    pub fit_steady: Option<ScaleFit>,
    /// Scale that flexes the arm from the model's passive rest angle by
    /// the measured FES-induced flexion (start minus stimulated angle).
    pub fit_flexion: Option<ScaleFit>,
    /// Scale fitted to the measured trajectory.
    pub fit_trajectory: Option<ScaleFit>,
    pub thesis_simulated: Vec<ThesisSimulation>,
    pub time_s: Vec<f64>,
}

/// Simulates the compiled FES experiment with scale s and force f.
pub struct Simulator<'c> {
    ev: Evaluator,
    params: Vec<f64>,
    i_force: usize,
    i_scale: usize,
    t_end: f64,
    c: &'c Compiled,
}

impl<'c> Simulator<'c> {
    pub fn new(c: &'c Compiled, opts: &Options) -> Result<Simulator<'c>> {
        let m = &c.model;
        let find = |name: &str| {
            m.param_index(name).ok_or_else(|| {
                Error::msg(format!(
                    "the model has no parameter `{name}` (the FES force step and its scale are parameters: F_ce1 = {} * {} in the experiment)",
                    opts.scale_param, opts.force_param
                ))
            })
        };
        let i_force = find(&opts.force_param)?;
        let i_scale = find(&opts.scale_param)?;
        // The experiment must drive a contractile input with scale * F;
        // otherwise every "prediction" would be the passive motion.
        let driven = m.inputs.iter().any(|u| {
            matches!(u.kind, crate::ir::InputKind::Contractile(_)) && {
                let reach = m.dag.reachable(&[u.signal]);
                [i_force, i_scale].iter().all(|&p| {
                    reach
                        .iter()
                        .any(|&id| matches!(m.dag.node(id), Node::Param(q) if q as usize == p))
                })
            }
        });
        if !driven {
            return Err(Error::msg(format!(
                "experiment `{}` has no contractile force step: an FES experiment sets a contractile input to `{} * {}` (as fes_p1 and fes_p3 in models/elbow.msk do)",
                m.experiment.as_deref().unwrap_or("(none)"),
                opts.scale_param,
                opts.force_param
            )));
        }
        let t_end = opts.t_end.or(m.duration).unwrap_or(10.0);
        // The settled angle is read at the end: a span of no time would
        // report the start angle as settled.
        if !(t_end > 0.0 && t_end.is_finite()) {
            return Err(Error::msg(format!(
                "simulated span {t_end} s: must be a positive time"
            )));
        }
        Ok(Simulator {
            ev: Evaluator::new(m.clone()),
            params: m.param_values(),
            i_force,
            i_scale,
            t_end,
            c,
        })
    }

    /// The experiment's force step F.
    pub fn force(&self) -> f64 {
        self.params[self.i_force]
    }

    pub fn t_end(&self) -> f64 {
        self.t_end
    }

    /// theta (rad) at `times` with the force scale s (and F when given).
    pub fn theta(&self, scale: f64, force: Option<f64>, times: &[f64]) -> Result<Vec<f64>> {
        let mut p = self.params.clone();
        p[self.i_scale] = scale;
        if let Some(f) = force {
            p[self.i_force] = f;
        }
        let mut st = Stepper::new(
            &self.ev,
            Some(&p),
            0.0,
            None,
            Inputs::Model,
            Method::Dopri5 {
                rtol: 1e-8,
                atol: 1e-10,
            },
        )?;
        let t_last = times.iter().copied().fold(0.0, f64::max);
        st.advance_to(t_last.max(1e-9))?;
        let coord = self
            .c
            .model
            .states
            .first()
            .map(|s| s.name.clone())
            .ok_or_else(|| Error::msg("the model has no coordinate"))?;
        let rows = st.solution().sample(times, std::slice::from_ref(&coord))?;
        Ok(rows.into_iter().map(|r| r[0]).collect())
    }

    /// The angle at the end of the simulation.
    pub fn steady(&self, scale: f64, force: Option<f64>) -> Result<f64> {
        Ok(*self
            .theta(scale, force, &[self.t_end])?
            .last()
            .ok_or_else(|| Error::msg("empty simulation"))?)
    }
}

/// Fits the scale s (> 0) so that `resid(s)` is least squares; returns
/// (s, 95 % interval, the fit). `per_sd`: residuals are already divided
/// by their standard deviations.
fn fit_scale(
    resid: &(dyn Fn(f64) -> Option<Vec<f64>> + Sync),
    start: f64,
    per_sd: bool,
    what: &str,
) -> Result<(f64, [f64; 2], lsq::Fit)> {
    let f = |p: &[f64]| resid(p[0].exp());
    let fit = lsq::minimize(&f, &[start.ln()], !per_sd)
        .map_err(|e| Error::msg(format!("{what}: fit failed: {}", e.message())))?;
    let s = fit.x[0].exp();
    let sd = fit.sd(0);
    // A scale the data do not determine (no interval) or one that ran off
    // to zero or beyond any force the muscle has is a failed fit, not a
    // result: typically the data are in another unit than their header says.
    if !sd.is_finite() || sd <= 0.0 {
        return Err(Error::msg(format!(
            "{what}: fit failed: the data do not determine the scale (no interval at {s:.3e}); check the units of the data"
        )));
    }
    if !(1e-6..=1e3).contains(&s) {
        return Err(Error::msg(format!(
            "{what}: fit failed: the scale ran off to {s:.3e}, outside 1e-6 .. 1e3 of the experiment's force; check the units of the data"
        )));
    }
    let ci = [(fit.x[0] - 1.96 * sd).exp(), (fit.x[0] + 1.96 * sd).exp()];
    Ok((s, ci, fit))
}

/// A measured angle outside the coordinate's declared range is not a
/// posture the model has: most often degrees read as radians (a header
/// without `[deg]`).
fn check_in_range(m: &crate::ir::Model, tr: &[(f64, f64)]) -> Result<()> {
    let Some(Some((lo, hi))) = m.ranges.first().copied() else {
        return Ok(());
    };
    let name = m.states.first().map(|s| s.name.as_str()).unwrap_or("");
    match tr.iter().position(|p| p.1 < lo || p.1 > hi) {
        Some(k) => Err(Error::msg(format!(
            "trajectory row {}: `{name}` = {:.4} rad ({:.1} deg) lies outside its range {:.0} .. {:.0} deg; a column without a unit is read as rad (write `{name} [deg]`)",
            k + 1,
            tr[k].1,
            tr[k].1.to_degrees(),
            lo.to_degrees(),
            hi.to_degrees()
        ))),
        None => Ok(()),
    }
}

/// Runs the FES report for a model compiled with its FES experiment.
pub fn run(c: &Compiled, opts: &Options) -> Result<FesReport> {
    check_options(opts)?;
    let sim = Simulator::new(c, opts)?;
    let m = &c.model;
    let param = |name: &str| m.param_index(name).map(|i| m.params[i].value);
    let f_exp = sim.force();
    let start = start_angle(m)?;
    let isometric = opts
        .isometric
        .as_ref()
        .map(|iso| isometric_force(c, iso))
        .transpose()?;
    let times = sim::grid(0.0, sim.t_end(), opts.dt);
    let predict = |label: String, scale: f64, force: Option<f64>| {
        predict(&sim, &times, start, label, scale, force)
    };
    let mut predictions = vec![
        predict("passive (no stimulation)".into(), 0.0, None)?,
        predict(
            format!("the experiment's force step ({f_exp:.1} N)"),
            1.0,
            None,
        )?,
    ];
    if let Some(iso) = &isometric {
        predictions.push(predict(
            format!(
                "isometric FES force by Eqns 6.8-6.10 ({:.1} N)",
                iso.force_n
            ),
            1.0,
            Some(iso.force_n),
        )?);
    }
    for (label, s) in &opts.compare {
        predictions.push(predict(label.clone(), *s, None)?);
    }
    let measured = opts.measured.filter(|ms| ms.steady_sd > 0.0);
    let fit_steady = measured.map(|ms| fit_steady(&sim, &ms)).transpose()?;
    if let Some(f) = &fit_steady {
        predictions.push(predict(
            format!("scale fitted to the measured steady angle ({:.3})", f.scale),
            f.scale,
            None,
        )?);
    }
    // The thesis matched the FES-induced flexion (start minus stimulated
    // angle); here it is taken from the model's own passive rest angle.
    let passive = predictions[0].steady_deg.to_radians();
    let fit_flexion = measured
        .filter(|ms| ms.start.is_finite())
        .map(|ms| fit_flexion(&sim, &ms, passive))
        .transpose()?;
    let fit_trajectory = match &opts.trajectory {
        Some(tr) if !tr.is_empty() => Some(fit_trajectory(&sim, m, tr)?),
        _ => None,
    };
    Ok(FesReport {
        thesis_simulated: thesis_simulations(&sim, &opts.thesis)?,
        subject: m.subject.clone(),
        experiment: m.experiment.clone(),
        muscle: contractile_muscle(m),
        alpha_deg: param("alpha").map(f64::to_degrees),
        m_arm_kg: param("m_arm"),
        start_deg: start.to_degrees(),
        experiment_force_n: f_exp,
        isometric,
        predictions,
        measured_start_deg: opts
            .measured
            .map(|ms| [ms.start.to_degrees(), ms.start_sd.to_degrees()]),
        measured_steady_deg: opts
            .measured
            .map(|ms| [ms.steady.to_degrees(), ms.steady_sd.to_degrees()]),
        fit_steady,
        fit_flexion,
        fit_trajectory,
        time_s: times,
    })
}

/// The measured standard deviations weigh the fits: refuse ones that cannot.
fn check_options(opts: &Options) -> Result<()> {
    if let Some(ms) = &opts.measured
        && !(ms.start_sd >= 0.0 && ms.steady_sd > 0.0)
    {
        return Err(Error::msg(
            "the measured angles' standard deviations must be positive (the steady one weighs the fit)",
        ));
    }
    if let Some(iso) = &opts.isometric
        && (iso.measured_sd.is_nan() || iso.measured_sd < 0.0)
    {
        return Err(Error::msg(
            "the isometric force's standard deviation must not be negative",
        ));
    }
    Ok(())
}

/// The first coordinate's start value (rad) with the model's parameters.
fn start_angle(m: &crate::ir::Model) -> Result<f64> {
    let s = m
        .states
        .first()
        .ok_or_else(|| Error::msg("the model has no coordinate"))?;
    let p = m.param_values();
    Ok(m.dag.eval(
        s.start,
        &crate::ir::expr::Leaves {
            params: &p,
            states: &[],
            inputs: &[],
            time: 0.0,
            modes: &[],
        },
    ))
}

/// The muscle whose contractile input the FES force drives.
fn contractile_muscle(m: &crate::ir::Model) -> String {
    m.inputs
        .iter()
        .find_map(|u| match &u.kind {
            crate::ir::InputKind::Contractile(mu) => Some(mu.clone()),
            _ => None,
        })
        .unwrap_or_default()
}

/// The CE force of the isometric measurement, F_ce = M / r (Eqns 6.8-6.10).
fn isometric_force(c: &Compiled, iso: &Isometric) -> Result<IsometricForce> {
    let g = Geometry::new(c, None, None, Direction::Flexion, iso.angle)?;
    let (r, _) = g.at(iso.angle);
    let (lo, hi) = g.range;
    if iso.angle < lo || iso.angle > hi || r.is_nan() || r >= -1e-9 * g.max_arm() {
        return Err(Error::msg(format!(
            "isometric angle {:.1} deg: the moment arm of `{}` there is {:.3} mm (range {:.0} .. {:.0} deg); F_ce = M / r needs a flexing moment arm",
            iso.angle.to_degrees(),
            g.muscle,
            r * 1e3,
            lo.to_degrees(),
            hi.to_degrees()
        )));
    }
    let ratio = iso.rig.d_cross_b / iso.rig.d_cross_a;
    let load = iso.measured * ratio;
    let moment = -load * iso.rig.d_load;
    Ok(IsometricForce {
        angle_deg: iso.angle.to_degrees(),
        measured_n: iso.measured,
        load_n: load,
        moment_nm: moment,
        moment_arm_m: r,
        force_n: moment / r.abs(),
        force_sd_n: ratio * iso.rig.d_load / r.abs() * iso.measured_sd,
    })
}

/// One simulated movement with force scale `scale` (and F when given): its
/// end angle, whether it settled, and the time to 90 % of the change.
fn predict(
    sim: &Simulator,
    times: &[f64],
    start: f64,
    label: String,
    scale: f64,
    force: Option<f64>,
) -> Result<Prediction> {
    let th = sim.theta(scale, force, times)?;
    let end = *th.last().unwrap_or(&start);
    let t_back = sim.t_end() - 1.0;
    let before = times
        .iter()
        .zip(&th)
        .rfind(|(t, _)| **t <= t_back)
        .map(|(_, v)| *v)
        .unwrap_or(start);
    let change = end - start;
    let t90 = if change.abs() > 1e-9 {
        times
            .iter()
            .zip(&th)
            .find(|(_, v)| (**v - start) / change >= 0.9)
            .map(|(t, _)| *t)
    } else {
        None
    };
    Ok(Prediction {
        label,
        force_n: scale * force.unwrap_or(sim.force()),
        scale,
        steady_deg: end.to_degrees(),
        settled: (end - before).abs().to_degrees() < 0.2,
        t90_s: t90,
        theta_deg: th.iter().map(|v| v.to_degrees()).collect(),
    })
}

/// A fitted scale with the steady angle it gives.
fn scale_fit(
    sim: &Simulator,
    scale: f64,
    ci95: [f64; 2],
    rmse_deg: Option<f64>,
    points: usize,
) -> Result<ScaleFit> {
    Ok(ScaleFit {
        scale,
        ci95,
        force_n: scale * sim.force(),
        steady_deg: sim.steady(scale, None)?.to_degrees(),
        rmse_deg,
        points,
    })
}

/// The scale whose steady angle is the measured one.
fn fit_steady(sim: &Simulator, ms: &Measured) -> Result<ScaleFit> {
    let resid = |s: f64| -> Option<Vec<f64>> {
        sim.steady(s, None)
            .ok()
            .map(|th| vec![(th - ms.steady) / ms.steady_sd])
    };
    let (s, ci, _) = fit_scale(&resid, 0.1, true, "the measured steady angle")?;
    scale_fit(sim, s, ci, None, 1)
}

/// The scale whose flexion from the passive rest angle is the measured
/// flexion (start minus steady).
fn fit_flexion(sim: &Simulator, ms: &Measured, passive: f64) -> Result<ScaleFit> {
    let target = passive - (ms.start - ms.steady);
    let sd = (ms.steady_sd.powi(2) + ms.start_sd.powi(2)).sqrt();
    let resid = |s: f64| -> Option<Vec<f64>> {
        sim.steady(s, None).ok().map(|th| vec![(th - target) / sd])
    };
    let (s, ci, _) = fit_scale(&resid, 0.1, true, "the measured flexion")?;
    scale_fit(sim, s, ci, None, 1)
}

/// The scale that follows a measured trajectory (time s, angle rad) best.
fn fit_trajectory(sim: &Simulator, m: &crate::ir::Model, tr: &[(f64, f64)]) -> Result<ScaleFit> {
    let ts: Vec<f64> = tr.iter().map(|p| p.0).collect();
    if ts.windows(2).any(|w| w[1] < w[0]) || ts[0] < 0.0 {
        return Err(Error::msg(
            "the trajectory's times must start at or after 0 s and increase",
        ));
    }
    check_in_range(m, tr)?;
    let resid = |s: f64| -> Option<Vec<f64>> {
        let th = sim.theta(s, None, &ts).ok()?;
        Some(th.iter().zip(tr).map(|(a, b)| a - b.1).collect())
    };
    let (s, ci, fit) = fit_scale(&resid, 0.1, false, "the trajectory")?;
    // A model that follows the data worse than their mean does (R^2
    // below 0) has not been fitted to them: report that, not a scale.
    let rmse = (fit.sse / fit.n as f64).sqrt();
    let n = tr.len() as f64;
    let mean = tr.iter().map(|p| p.1).sum::<f64>() / n;
    let spread = (tr.iter().map(|p| (p.1 - mean).powi(2)).sum::<f64>() / n).sqrt();
    if rmse > spread {
        return Err(Error::msg(format!(
            "the trajectory: fit failed: the best scale ({s:.3}) leaves an rms residual of {:.2} deg, more than the data's own spread about their mean ({:.2} deg): the model cannot follow them; check the units of the data",
            rmse.to_degrees(),
            spread.to_degrees()
        )));
    }
    scale_fit(sim, s, ci, Some(rmse.to_degrees()), fit.n)
}

/// msk's steady angles at the scales the thesis simulated.
fn thesis_simulations(sim: &Simulator, thesis: &[(f64, f64)]) -> Result<Vec<ThesisSimulation>> {
    thesis
        .iter()
        .map(|&(scale, angle)| {
            if !(scale.is_finite() && scale >= 0.0 && angle.is_finite()) {
                return Err(Error::msg(format!(
                    "the thesis's simulation: scale {scale} and angle {angle} rad must be finite, the scale not negative"
                )));
            }
            Ok(ThesisSimulation {
                scale,
                force_n: scale * sim.force(),
                thesis_deg: angle.to_degrees(),
                msk_deg: sim.steady(scale, None)?.to_degrees(),
            })
        })
        .collect()
}

impl FesReport {
    pub fn text(&self) -> String {
        let mut s = format!(
            "FES prediction{}{}: upper-arm tilt {}, m_arm {}, start {:.1} deg\n",
            self.subject
                .as_ref()
                .map(|v| format!(" for {v}"))
                .unwrap_or_default(),
            self.experiment
                .as_ref()
                .map(|v| format!(" ({v})"))
                .unwrap_or_default(),
            self.alpha_deg
                .map(|a| format!("{a:.0} deg"))
                .unwrap_or_else(|| "-".into()),
            self.m_arm_kg
                .map(|a| format!("{a:.2} kg"))
                .unwrap_or_else(|| "-".into()),
            self.start_deg
        );
        if let Some(iso) = &self.isometric {
            s.push_str(&format!(
                "isometric FES at {:.0} deg: F_measured {:.2} N -> F_load {:.2} N, moment {:.3} N m, moment arm {:.1} mm, F_ce {:.1} +- {:.1} N (the experiment's step: {:.1} N)\n",
                iso.angle_deg,
                iso.measured_n,
                iso.load_n,
                iso.moment_nm,
                iso.moment_arm_m.abs() * 1e3,
                iso.force_n,
                iso.force_sd_n,
                self.experiment_force_n
            ));
        }
        s.push_str(&format!(
            "{:<58} {:>9} {:>7} {:>10} {:>8}\n",
            "simulation", "F_ce (N)", "scale", "steady", "t90 (s)"
        ));
        for p in &self.predictions {
            s.push_str(&format!(
                "{:<58} {:>9.2} {:>7.3} {:>6.1} deg{} {:>8}\n",
                p.label,
                p.force_n,
                p.scale,
                p.steady_deg,
                if p.settled { " " } else { "*" },
                p.t90_s
                    .map(|t| format!("{t:.2}"))
                    .unwrap_or_else(|| "-".into())
            ));
        }
        if self.predictions.iter().any(|p| !p.settled) {
            s.push_str("* still moving at the end of the simulation\n");
        }
        if let (Some(st), Some(sd)) = (self.measured_start_deg, self.measured_steady_deg) {
            s.push_str(&format!(
                "measured (thesis Table 7.5): start {:.1} +- {:.2} deg, under stimulation {:.1} +- {:.2} deg (flexion {:.1} deg)\n",
                st[0],
                st[1],
                sd[0],
                sd[1],
                st[0] - sd[0]
            ));
        }
        for t in &self.thesis_simulated {
            s.push_str(&format!(
                "the thesis's simulation (Figs 7.8-7.9) with scale {} ({:.2} N): steady {:.2} deg; msk: {:.1} deg ({:+.1} deg)\n",
                t.scale,
                t.force_n,
                t.thesis_deg,
                t.msk_deg,
                t.msk_deg - t.thesis_deg
            ));
        }
        if !self.thesis_simulated.is_empty() {
            s.push_str(
                "  a settled angle is a static balance of gravity, passive springs and limits: the inertia (Table 7.3's J or Eqn 5.4's) and the reading time (8 s or 10 s) do not move it; the thesis does not print the moments of its simulation\n",
            );
        }
        if let Some(f) = &self.fit_steady {
            s.push_str(&format!(
                "scale fitted to the measured steady angle: {:.4} (95 % {:.4} .. {:.4}), F_ce {:.2} N, steady {:.1} deg\n",
                f.scale, f.ci95[0], f.ci95[1], f.force_n, f.steady_deg
            ));
        }
        if let Some(f) = &self.fit_flexion {
            s.push_str(&format!(
                "scale fitted to the measured flexion from the passive rest angle ({:.1} deg): {:.4} (95 % {:.4} .. {:.4}), F_ce {:.2} N, steady {:.1} deg\n",
                self.predictions.first().map(|p| p.steady_deg).unwrap_or(f64::NAN),
                f.scale, f.ci95[0], f.ci95[1], f.force_n, f.steady_deg
            ));
        }
        if let Some(f) = &self.fit_trajectory {
            s.push_str(&format!(
                "scale fitted to the trajectory ({} points): {:.4} (95 % {:.4} .. {:.4}), F_ce {:.2} N, rmse {:.2} deg\n",
                f.points,
                f.scale,
                f.ci95[0],
                f.ci95[1],
                f.force_n,
                f.rmse_deg.unwrap_or(f64::NAN)
            ));
        }
        s
    }
}

/// Reads a trajectory CSV: `time [s]` and a column named `coordinate`
/// (units in brackets honoured, none is SI) -> (time s, angle rad).
pub fn parse_trajectory(text: &str, coordinate: &str) -> Result<Vec<(f64, f64)>> {
    let (mut rd, headers) = crate::data::csv_with_header(text)?;
    let mut cols: [Option<(usize, f64)>; 2] = [None, None];
    for (i, h) in headers.iter().enumerate() {
        let (name, unit) = crate::data::parse_header(h)
            .map_err(|e| Error::msg(format!("CSV header `{h}`: {e}")))?;
        let k = if name == "time" {
            0
        } else if name == coordinate {
            1
        } else {
            continue;
        };
        cols[k] = Some((i, unit.map_or(1.0, |u| u.scale)));
    }
    let (Some((it, st)), Some((ia, sa))) = (cols[0], cols[1]) else {
        return Err(Error::msg(format!(
            "CSV needs the columns `time` and `{coordinate}`"
        )));
    };
    let mut out = Vec::new();
    for (line, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| Error::msg(format!("CSV row {}: {e}", line + 2)))?;
        let num = |i: usize| -> Result<f64> {
            let s = rec.get(i).unwrap_or("");
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| Error::msg(format!("CSV row {}: `{s}` is not a number", line + 2)))
        };
        out.push((num(it)? * st, num(ia)? * sa));
    }
    if out.is_empty() {
        return Err(Error::msg("CSV has no rows"));
    }
    Ok(out)
}
