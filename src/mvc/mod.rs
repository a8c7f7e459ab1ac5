//! Isometric maximum voluntary contraction (MVC): from force-plate readings
//! on the rig at several joint angles to the contractile element's force
//! against its length (docs/physics.md section 4; thesis Eqns 6.6-6.12).
//!
//! The geometry is the model's own: the moment arm and bulk length of the
//! muscle are the compiled IR's `MUSCLE.moment_arm` and
//! `MUSCLE.muscle_length` quantities evaluated at each angle, never
//! formulas typed again here. Per row:
//!
//! ```text
//! F_load = F_measured d_crossB / d_crossA          (Eqn 6.8)
//! M      = -F_load d_load                          (joint moment, N m)
//! F_ce   = M / |r(theta)|                          (Eqns 6.10, 6.12)
//! ```
//!
//! with the thesis's sign convention (the rig presses on the plate, so
//! readings are negative and the CE force comes out positive). Standard
//! deviations of the reading and of the angle propagate to first order.
//! Rows the model cannot explain are flagged with a reason.

pub mod data;
pub mod fes;
pub mod lsq;

pub use data::{Measurement, parse_csv, read_csv};

use crate::compile::Compiled;
use crate::compile::contractile;
use crate::diag::{Error, Result};
use crate::ir::expr::{Leaves, Node, NodeId};
use crate::ir::{InputKind, Model, StateKind};
use serde::Serialize;

/// Which way the subject pushes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// The muscle that drives the coordinate down (theta decreases in
    /// elbow flexion): negative moment arm.
    Flexion,
    /// The muscle that drives it up: positive moment arm.
    Extension,
}

impl Direction {
    pub fn parse(s: &str) -> Result<Direction> {
        match s {
            "flexion" => Ok(Direction::Flexion),
            "extension" => Ok(Direction::Extension),
            _ => Err(Error::msg(format!(
                "--direction {s}: expected flexion or extension"
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Direction::Flexion => "flexion",
            Direction::Extension => "extension",
        }
    }
}

/// The rig: lever arms in metres.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Rig {
    /// Joint centre to the point where the hand presses the handle.
    pub d_load: f64,
    /// Axle to handle on cross arm A.
    pub d_cross_a: f64,
    /// Axle to the down tube on cross arm B (thesis: 0.495 m).
    pub d_cross_b: f64,
}

/// Thesis 6.2: cross arm B of the isometric arm-constraint rig.
pub const D_CROSS_B: f64 = 0.495;

/// The muscle geometry of a compiled model about one coordinate.
#[derive(Clone, Debug)]
pub struct Geometry {
    model: Model,
    params: Vec<f64>,
    coord: usize,
    arm: NodeId,
    length: NodeId,
    pub muscle: String,
    pub coordinate: String,
    /// Range over which the moment arm is compared (declared, else a turn).
    pub range: (f64, f64),
}

impl Geometry {
    /// The geometry of `muscle` (or, when None, the one muscle pulling in
    /// `direction`) about `coordinate` (or the model's only one).
    pub fn new(
        c: &Compiled,
        muscle: Option<&str>,
        coordinate: Option<&str>,
        direction: Direction,
        probe: f64,
    ) -> Result<Geometry> {
        let m = &c.model;
        let n = m.dynamics.dof;
        let coord = match coordinate {
            Some(name) => m
                .states
                .iter()
                .position(|s| s.name == name && matches!(s.kind, StateKind::Position(_)))
                .ok_or_else(|| {
                    Error::msg(format!(
                        "--coordinate {name}: not a coordinate of the model"
                    ))
                })?,
            None if n == 1 => 0,
            None => {
                return Err(Error::msg(format!(
                    "the model has {n} coordinates: name one with --coordinate"
                )));
            }
        };
        let coord_name = m.states[coord].name.clone();
        let suffix = if n == 1 {
            String::new()
        } else {
            format!(".{coord_name}")
        };
        let muscles: Vec<String> = m
            .quantities
            .iter()
            .filter_map(|q| q.name.strip_suffix(&format!(".moment_arm{suffix}")))
            .map(str::to_string)
            .collect();
        let mut g = Geometry {
            model: m.clone(),
            params: m.param_values(),
            coord,
            arm: NodeId(0),
            length: NodeId(0),
            muscle: String::new(),
            coordinate: coord_name.clone(),
            range: m
                .ranges
                .get(coord)
                .copied()
                .flatten()
                .unwrap_or((0.0, 2.0 * std::f64::consts::PI)),
        };
        let pick = |g: &mut Geometry, name: &str| -> Result<()> {
            let arm = m
                .quantity(&format!("{name}.moment_arm{suffix}"))
                .ok_or_else(|| {
                    Error::msg(format!(
                        "--muscle {name}: no muscle `{name}` in the model (it has: {})",
                        muscles.join(", ")
                    ))
                })?;
            let len = m
                .quantity(&format!("{name}.muscle_length"))
                .ok_or_else(|| Error::msg(format!("muscle `{name}` has no bulk length")))?;
            // The static arithmetic needs the length as a function of the
            // coordinates alone (a rigid tendon, no internal state).
            let internal = m
                .dag
                .reachable(&[arm.expr, len.expr])
                .into_iter()
                .any(|id| matches!(m.dag.node(id), Node::State(i) if i as usize >= 2 * n));
            if internal {
                return Err(Error::msg(format!(
                    "muscle `{name}`: its length depends on an internal state (a compliant tendon or a classical Hill element); the MVC arithmetic needs a rigid tendon"
                )));
            }
            g.arm = arm.expr;
            g.length = len.expr;
            g.muscle = name.to_string();
            Ok(())
        };
        match muscle {
            Some(name) => pick(&mut g, name)?,
            None => {
                let mut candidates = Vec::new();
                for name in &muscles {
                    pick(&mut g, name)?;
                    let (r, _) = g.at(probe);
                    let pulls = match direction {
                        Direction::Flexion => r < 0.0,
                        Direction::Extension => r > 0.0,
                    };
                    if pulls {
                        candidates.push(name.clone());
                    }
                }
                match candidates.as_slice() {
                    [one] => pick(&mut g, one)?,
                    [] => {
                        return Err(Error::msg(format!(
                            "no muscle of the model acts in {} about `{coord_name}` at {:.1} deg",
                            direction.name(),
                            probe.to_degrees()
                        )));
                    }
                    many => {
                        return Err(Error::msg(format!(
                            "several muscles act in {} ({}): name one with --muscle",
                            direction.name(),
                            many.join(", ")
                        )));
                    }
                }
            }
        }
        // The arithmetic gives a contractile-element force: a muscle without
        // one has nothing to receive it (and `--fit --write` nothing to
        // declare the curve on).
        let has_ce = m
            .inputs
            .iter()
            .any(|u| matches!(&u.kind, InputKind::Contractile(mu) if *mu == g.muscle));
        if !has_ce {
            return Err(Error::msg(format!(
                "muscle `{}` has no contractile element: the MVC arithmetic gives a contractile-element force, declare one (`contractile input F_ce ...`)",
                g.muscle
            )));
        }
        Ok(g)
    }

    /// (moment arm, bulk length) at coordinate value q, at rest.
    pub fn at(&self, q: f64) -> (f64, f64) {
        self.at_params(q, &self.params)
    }

    /// [`Geometry::at`] with other parameter values (by the model's index).
    pub fn at_params(&self, q: f64, params: &[f64]) -> (f64, f64) {
        let v = self.eval_with(q, &[self.arm, self.length], &[], params);
        (v[0], v[1])
    }

    /// The compiled parameter values.
    pub fn params(&self) -> &[f64] {
        &self.params
    }

    /// Any quantity of the model at coordinate value q, at rest, with the
    /// given input values (by input index; the rest zero).
    pub fn quantity_at(&self, name: &str, q: f64, inputs: &[(usize, f64)]) -> Option<f64> {
        let e = self.model.quantity(name)?.expr;
        Some(self.eval_at(q, &[e], inputs)[0])
    }

    fn eval_at(&self, q: f64, nodes: &[NodeId], input_values: &[(usize, f64)]) -> Vec<f64> {
        self.eval_with(q, nodes, input_values, &self.params)
    }

    fn eval_with(
        &self,
        q: f64,
        nodes: &[NodeId],
        input_values: &[(usize, f64)],
        params: &[f64],
    ) -> Vec<f64> {
        let m = &self.model;
        let mut x = vec![0.0; m.states.len()];
        x[self.coord] = q;
        let mut inputs = vec![0.0; m.inputs.len()];
        for &(i, v) in input_values {
            if let Some(u) = inputs.get_mut(i) {
                *u = v;
            }
        }
        let mut modes = vec![false; m.switches.len()];
        // Modes from the signs of the zero crossings (twice: a crossing may
        // itself depend on another switch).
        for _ in 0..3 {
            let leaves = Leaves {
                params,
                states: &x,
                inputs: &inputs,
                time: 0.0,
                modes: &modes,
            };
            let next: Vec<bool> = m
                .switches
                .iter()
                .map(|s| m.dag.eval(s.zero_crossing, &leaves) > 0.0)
                .collect();
            if next == modes {
                break;
            }
            modes = next;
        }
        let leaves = Leaves {
            params,
            states: &x,
            inputs: &inputs,
            time: 0.0,
            modes: &modes,
        };
        nodes.iter().map(|&n| m.dag.eval(n, &leaves)).collect()
    }

    /// Largest |moment arm| over the range (361 samples).
    pub fn max_arm(&self) -> f64 {
        let (lo, hi) = self.range;
        (0..=360)
            .map(|k| self.at(lo + (hi - lo) * k as f64 / 360.0).0.abs())
            .fold(0.0, f64::max)
    }
}

/// Why a row is not explained by the model.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Flag {
    /// `moment_arm_near_zero`, `outlier`, `sign` or `noted` (the data file's `note`).
    pub kind: String,
    pub reason: String,
}

/// One row of the result.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub angle_deg: f64,
    /// Bulk muscle length (path minus tendon).
    pub length_m: f64,
    pub length_sd_m: f64,
    /// Contractile-element force, positive.
    pub force_n: f64,
    pub force_sd_n: f64,
    /// Force over the largest unflagged force.
    pub normalised: f64,
    pub measured_n: f64,
    pub measured_sd_n: f64,
    /// Hand force on the handle (Eqn 6.8), thesis sign.
    pub load_n: f64,
    /// Joint moment exerted on the rig, positive.
    pub moment_nm: f64,
    pub moment_sd_nm: f64,
    /// The model's moment arm (signed, -dl/dq).
    pub moment_arm_m: f64,
    /// From the parameters' SDs (`--param-sd`), to first order; 0 without.
    pub length_param_sd_m: f64,
    pub force_param_sd_n: f64,
    /// Relative change of F_ce per degree of angle.
    pub sensitivity_per_deg: f64,
    /// The fitted curve's force here, when a curve was fitted.
    pub fitted_n: Option<f64>,
    pub flags: Vec<Flag>,
}

/// A force-length curve kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CurveKind {
    Gaussian,
    Sarcomere,
}

impl CurveKind {
    pub fn parse(s: &str) -> Result<CurveKind> {
        match s {
            "gaussian" => Ok(CurveKind::Gaussian),
            "sarcomere" => Ok(CurveKind::Sarcomere),
            _ => Err(Error::msg(format!(
                "--fit {s}: expected gaussian or sarcomere"
            ))),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            CurveKind::Gaussian => "gaussian",
            CurveKind::Sarcomere => "sarcomere",
        }
    }
    /// The normalised curve at length x.
    pub fn eval(self, x: f64, optimal: f64, width: f64) -> f64 {
        match self {
            CurveKind::Gaussian => contractile::gaussian(x, optimal, width),
            CurveKind::Sarcomere => contractile::sarcomere(x, optimal, width),
        }
    }
}

/// A fitted force-length curve F = f_max * curve(x; optimal, width).
#[derive(Clone, Debug, Serialize)]
pub struct CurveFit {
    pub curve: CurveKind,
    pub f_max_n: f64,
    pub optimal_m: f64,
    pub width_m: f64,
    /// Standard deviations of f_max, optimal, width.
    pub f_max_sd_n: f64,
    pub optimal_sd_m: f64,
    pub width_sd_m: f64,
    /// Rows used (not flagged), by index.
    pub rows: Vec<usize>,
    /// Weighted: sum of ((F - fit) / sd)^2 over the rows used.
    pub chi2: f64,
    pub rmse_n: f64,
    /// False when the rows leave a parameter undetermined (a singular or
    /// flat direction, or an interval wider than the value): typically the
    /// lengths cover one limb of the curve only.
    pub determined: bool,
    /// The curve's largest value (F / f_max) at the rows' lengths: below
    /// [`PEAK_SEEN`] the optimum lies beyond the data.
    pub peak_reached: f64,
}

/// The rows see the optimum when the fitted curve reaches 90 % of its peak
/// at one of them. Further down one limb only its slope is measured, and
/// the place of the peak (P2's triceps without its doubted rows: 503 mm
/// for lengths of 131-241 mm) is an extrapolation of that slope through
/// the curve's assumed shape, however small its formal SD; 10 % is above
/// the MVC force noise (6.2 % on average, thesis 6.5.3).
pub const PEAK_SEEN: f64 = 0.9;

/// `value +- sd`, or the value marked undetermined when the sd says nothing.
pub fn estimate_text(value: f64, sd: f64, digits: usize) -> String {
    if sd.is_finite() && sd > 0.0 && sd < value.abs() {
        format!("{value:.digits$} +- {sd:.digits$}")
    } else {
        format!("{value:.digits$} (not determined)")
    }
}

impl CurveFit {
    pub fn force(&self, x: f64) -> f64 {
        self.f_max_n * self.curve.eval(x, self.optimal_m, self.width_m)
    }

    /// The optimal length in mm with its SD, or marked undetermined (also
    /// when the rows do not reach the peak, whatever the formal SD).
    pub fn optimal_text(&self) -> String {
        self.shape_text(self.optimal_m, self.optimal_sd_m)
    }

    /// The width in mm, as [`CurveFit::optimal_text`].
    pub fn width_text(&self) -> String {
        self.shape_text(self.width_m, self.width_sd_m)
    }

    fn shape_text(&self, v: f64, sd: f64) -> String {
        if self.determined {
            estimate_text(v * 1e3, sd * 1e3, 1)
        } else {
            format!("{:.1} (not determined)", v * 1e3)
        }
    }

    /// The declaration of the curve in the language.
    pub fn declaration(&self) -> String {
        format!(
            "force_length {}(optimal = {:.2} mm, width = {:.2} mm)",
            self.curve.name(),
            self.optimal_m * 1e3,
            self.width_m * 1e3
        )
    }
}

/// Options of the analysis.
#[derive(Clone, Debug)]
pub struct Options {
    pub direction: Direction,
    pub rig: Rig,
    pub muscle: Option<String>,
    pub coordinate: Option<String>,
    /// Angle standard deviation for rows without one (rad).
    pub angle_sd: f64,
    /// A row whose |moment arm| is below this fraction of the largest over
    /// the range is flagged.
    pub min_arm_fraction: f64,
    /// Leave-one-out standardised residual above which a row is an outlier.
    pub outlier_z: f64,
    /// Curve to fit and report (None: only the outlier screen's Gaussian).
    pub fit: Option<CurveKind>,
    /// Where the rows came from (a file name), for error messages.
    pub source: Option<String>,
    /// Standard deviations of model parameters (name, SI): the anatomical
    /// lengths' uncertainty, propagated apart from the measurement's.
    pub param_sd: Vec<(String, f64)>,
}

impl Options {
    pub fn new(direction: Direction, rig: Rig) -> Options {
        Options {
            direction,
            rig,
            muscle: None,
            coordinate: None,
            angle_sd: 0.0,
            min_arm_fraction: 0.2,
            outlier_z: 3.0,
            fit: None,
            source: None,
            param_sd: Vec::new(),
        }
    }
}

/// The result of `msk mvc`.
#[derive(Clone, Debug, Serialize)]
pub struct Analysis {
    pub subject: Option<String>,
    pub direction: Direction,
    pub muscle: String,
    pub coordinate: String,
    pub d_load_m: f64,
    pub d_cross_a_m: f64,
    pub d_cross_b_m: f64,
    pub rows: Vec<Row>,
    /// Largest CE force among unflagged rows (the normalisation).
    pub max_force_n: f64,
    pub max_arm_m: f64,
    pub fit: Option<CurveFit>,
    /// The parameter SDs propagated (name, SI).
    pub param_sd: Vec<(String, f64)>,
}

/// Weighted fit of a curve to (length, force, sd) points.
pub fn fit_curve(kind: CurveKind, pts: &[(f64, f64, f64)]) -> Result<CurveFit> {
    if pts.len() < 4 {
        return Err(Error::msg(format!(
            "fitting a force-length curve needs at least 4 points, found {}",
            pts.len()
        )));
    }
    let (xmin, xmax) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
    let span = (xmax - xmin).max(1e-3);
    let fmax0 = pts.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-6);
    // Parameters: ln f_max, optimal, ln width (positive by construction).
    let resid = |p: &[f64]| -> Option<Vec<f64>> {
        let (fm, l0, w) = (p[0].exp(), p[1], p[2].exp());
        Some(
            pts.iter()
                .map(|&(x, f, sd)| (fm * kind.eval(x, l0, w) - f) / sd)
                .collect(),
        )
    };
    // Starts: the optimum at the strongest point, the ends and beyond.
    let strongest = pts
        .iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|p| p.0)
        .unwrap_or(xmin);
    let width0 = match kind {
        CurveKind::Gaussian => span,
        CurveKind::Sarcomere => 2.0 * span,
    };
    let mut best: Option<lsq::Fit> = None;
    for l0 in [strongest, xmin, xmax, xmax + 0.5 * span, xmin - 0.5 * span] {
        for w in [width0, 0.5 * width0, 2.0 * width0] {
            let start = [fmax0.ln(), l0, w.ln()];
            if let Ok(f) = lsq::minimize(&resid, &start, false)
                && best.as_ref().is_none_or(|b| f.sse < b.sse)
            {
                best = Some(f);
            }
        }
    }
    let f = best.ok_or_else(|| Error::msg("the force-length fit did not converge"))?;
    let (fm, l0, w) = (f.x[0].exp(), f.x[1], f.x[2].exp());
    let peak = pts
        .iter()
        .map(|p| kind.eval(p.0, l0, w))
        .fold(0.0, f64::max);
    let rmse = (pts
        .iter()
        .map(|&(x, y, _)| (fm * kind.eval(x, l0, w) - y).powi(2))
        .sum::<f64>()
        / pts.len() as f64)
        .sqrt();
    Ok(CurveFit {
        curve: kind,
        f_max_n: fm,
        optimal_m: l0,
        width_m: w,
        f_max_sd_n: fm * f.sd(0),
        optimal_sd_m: f.sd(1),
        width_sd_m: w * f.sd(2),
        rows: Vec::new(),
        chi2: f.sse,
        rmse_n: rmse,
        determined: [(fm, fm * f.sd(0)), (l0, f.sd(1)), (w, w * f.sd(2))]
            .iter()
            .all(|&(v, sd)| sd.is_finite() && sd > 0.0 && sd < v.abs())
            && peak >= PEAK_SEEN,
        peak_reached: peak,
    })
}

/// The 99th percentile of chi^2 with `dof` degrees of freedom
/// (Wilson-Hilferty; within 2 % for dof >= 1).
pub fn chi2_quantile_99(dof: usize) -> f64 {
    let k = dof.max(1) as f64;
    let z = 2.326_347_874;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The moment arm and length at row `i`, or why the row cannot give a
/// contractile-element force: its angle outside the coordinate's declared
/// range, a moment arm of the wrong sign for the direction (the muscle
/// would push the other way there) or one that vanishes (F_ce = M / r
/// undefined). Each names the row and the column, never a silent F_ce.
fn check_row(
    g: &Geometry,
    d: &Measurement,
    i: usize,
    opts: &Options,
    max_arm: f64,
) -> Result<(f64, f64)> {
    let src = opts
        .source
        .as_ref()
        .map(|s| format!("{s}: "))
        .unwrap_or_default();
    let here = format!("{src}{}, column `angle`", d.place(i));
    let deg = d.angle.to_degrees();
    let (lo, hi) = g.range;
    let tol = 1e-9 * (hi - lo).abs().max(1.0);
    if d.angle < lo - tol || d.angle > hi + tol {
        return Err(Error::msg(format!(
            "{here}: {deg} deg lies outside the range of `{}` ({:.1} .. {:.1} deg)",
            g.coordinate,
            lo.to_degrees(),
            hi.to_degrees()
        )));
    }
    if [d.angle_sd, d.force_sd]
        .iter()
        .flatten()
        .any(|&sd| !(sd >= 0.0 && sd.is_finite()))
    {
        return Err(Error::msg(format!(
            "{src}{}: a standard deviation must not be negative",
            d.place(i)
        )));
    }
    let (r, x) = g.at(d.angle);
    if !(r.is_finite() && x.is_finite()) {
        return Err(Error::msg(format!(
            "{here}: the model's moment arm or length of `{}` is not finite at {deg} deg",
            g.muscle
        )));
    }
    // Relative to the largest arm: at 0 and 180 deg the biceps arm is
    // sin(theta) times a length, i.e. 1e-17 m rather than exactly zero.
    if r.abs() <= 1e-9 * max_arm {
        return Err(Error::msg(format!(
            "{here}: the moment arm of `{}` vanishes at {deg} deg, so F_ce = M / r is undefined there",
            g.muscle
        )));
    }
    let pulls = match opts.direction {
        Direction::Flexion => r < 0.0,
        Direction::Extension => r > 0.0,
    };
    if !pulls {
        return Err(Error::msg(format!(
            "{here}: at {deg} deg the moment arm of `{}` is {:+.1} mm, so the muscle pulls in {} there, not {}: it cannot produce this reading",
            g.muscle,
            r * 1e3,
            match opts.direction {
                Direction::Flexion => "extension",
                Direction::Extension => "flexion",
            },
            opts.direction.name()
        )));
    }
    Ok((r, x))
}

/// (model index, value, sd) of each named parameter SD.
fn param_sds(c: &Compiled, sds: &[(String, f64)]) -> Result<Vec<(usize, f64, f64)>> {
    let m = &c.model;
    let values = m.param_values();
    sds.iter()
        .map(|(name, sd)| {
            let i = m.param_index(name).ok_or_else(|| {
                Error::msg(format!(
                    "--param-sd {name}: no parameter `{name}` in the model"
                ))
            })?;
            if !(sd.is_finite() && *sd >= 0.0) {
                return Err(Error::msg(format!(
                    "--param-sd {name}: a standard deviation must be finite and not negative"
                )));
            }
            Ok((i, values[i], *sd))
        })
        .collect()
}

/// First-order SDs of the length (m) and of ln |r| (so of F_ce = M / |r|,
/// relatively) from independent parameter SDs: central differences of the
/// compiled moment arm and length, a step of 1e-3 SD (the geometry is
/// smooth in its lengths; the step stays far above rounding).
fn propagate_params(g: &Geometry, q: f64, sds: &[(usize, f64, f64)]) -> (f64, f64) {
    let (mut var_x, mut var_rel) = (0.0, 0.0);
    for &(i, v, sd) in sds {
        if sd == 0.0 {
            continue;
        }
        let h = 1e-3 * sd;
        let mut p = g.params().to_vec();
        p[i] = v + h;
        let (rp, xp) = g.at_params(q, &p);
        p[i] = v - h;
        let (rm, xm) = g.at_params(q, &p);
        let dx = (xp - xm) / (2.0 * h);
        let dlnr = (rp.abs().ln() - rm.abs().ln()) / (2.0 * h);
        var_x += (dx * sd).powi(2);
        var_rel += (dlnr * sd).powi(2);
    }
    (var_x.sqrt(), var_rel.sqrt())
}

/// Runs the MVC arithmetic on every measurement.
pub fn analyse(c: &Compiled, data: &[Measurement], opts: &Options) -> Result<Analysis> {
    check_options(data, opts)?;
    let rig = opts.rig;
    let probe = data.iter().map(|d| d.angle).sum::<f64>() / data.len() as f64;
    let g = Geometry::new(
        c,
        opts.muscle.as_deref(),
        opts.coordinate.as_deref(),
        opts.direction,
        probe,
    )?;
    let max_arm = g.max_arm();
    if !(max_arm > 0.0 && max_arm.is_finite()) {
        return Err(Error::msg(format!(
            "the moment arm of `{}` is zero over the whole range of `{}`",
            g.muscle, g.coordinate
        )));
    }
    let param_sd = param_sds(c, &opts.param_sd)?;
    let mut rows = data
        .iter()
        .enumerate()
        .map(|(i, d)| row(&g, d, i, opts, max_arm, &param_sd))
        .collect::<Result<Vec<Row>>>()?;
    flag_outliers(&mut rows, opts.outlier_z);
    let max_force = normalise(&mut rows)?;
    let fit = opts.fit.map(|kind| fit_rows(kind, &mut rows)).transpose()?;
    Ok(Analysis {
        subject: c.model.subject.clone(),
        direction: opts.direction,
        muscle: g.muscle.clone(),
        coordinate: g.coordinate.clone(),
        d_load_m: rig.d_load,
        d_cross_a_m: rig.d_cross_a,
        d_cross_b_m: rig.d_cross_b,
        rows,
        max_force_n: max_force,
        max_arm_m: max_arm,
        fit,
        param_sd: opts.param_sd.clone(),
    })
}

/// Refuses rig lengths, data and angle SDs the arithmetic cannot use.
fn check_options(data: &[Measurement], opts: &Options) -> Result<()> {
    let rig = opts.rig;
    for (v, what) in [
        (rig.d_load, "--d-load"),
        (rig.d_cross_a, "--d-cross-a"),
        (rig.d_cross_b, "--d-cross-b"),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(Error::msg(format!("{what}: must be a positive length")));
        }
    }
    if data.is_empty() {
        return Err(Error::msg("no measurements"));
    }
    if !(opts.angle_sd >= 0.0 && opts.angle_sd.is_finite()) {
        return Err(Error::msg(format!(
            "the angle standard deviation must be finite and not negative, found {} deg",
            opts.angle_sd.to_degrees()
        )));
    }
    Ok(())
}

/// One measurement through the rig and the moment arm (Eqns 6.8-6.10):
/// the CE length and force with their standard deviations, and its flags.
fn row(
    g: &Geometry,
    d: &Measurement,
    i: usize,
    opts: &Options,
    max_arm: f64,
    param_sd: &[(usize, f64, f64)],
) -> Result<Row> {
    let rig = opts.rig;
    let ratio = rig.d_cross_b / rig.d_cross_a;
    let (r, x) = check_row(g, d, i, opts, max_arm)?;
    let (length_param_sd, rel_param_sd) = propagate_params(g, d.angle, param_sd);
    let h = 1e-5;
    let (rp, xp) = g.at(d.angle + h);
    let (rm, xm) = g.at(d.angle - h);
    let dr = (rp.abs() - rm.abs()) / (2.0 * h);
    let dx = (xp - xm) / (2.0 * h);
    let sd_f = d.force_sd.unwrap_or(0.0);
    let sd_a = d.angle_sd.unwrap_or(opts.angle_sd);
    let load = d.force * ratio;
    let moment = -load * rig.d_load;
    let arm = r.abs();
    let force = moment / arm;
    // d ln F / d theta = -d ln |r| / d theta.
    let rel = -dr / arm;
    let sd_force =
        ((ratio * rig.d_load / arm * sd_f).powi(2) + (force * rel * sd_a).powi(2)).sqrt();
    Ok(Row {
        angle_deg: d.angle.to_degrees(),
        length_m: x,
        length_sd_m: (dx * sd_a).abs(),
        length_param_sd_m: length_param_sd,
        force_param_sd_n: (force * rel_param_sd).abs(),
        force_n: force,
        force_sd_n: sd_force,
        normalised: f64::NAN,
        measured_n: d.force,
        measured_sd_n: sd_f,
        load_n: load,
        moment_nm: moment,
        moment_sd_nm: ratio * rig.d_load * sd_f,
        moment_arm_m: r,
        sensitivity_per_deg: rel.to_radians(),
        fitted_n: None,
        flags: row_flags(d, force, arm, max_arm, rel, opts.min_arm_fraction),
    })
}

/// A row's flags: an ill-conditioned moment arm, the data's own note, a
/// reading a contractile element cannot produce.
fn row_flags(
    d: &Measurement,
    force: f64,
    arm: f64,
    max_arm: f64,
    rel: f64,
    min_arm_fraction: f64,
) -> Vec<Flag> {
    let mut flags = Vec::new();
    if arm < min_arm_fraction * max_arm {
        flags.push(Flag {
            kind: "moment_arm_near_zero".into(),
            reason: format!(
                "the moment arm is {:.1} mm, {:.0} % of its largest ({:.1} mm): F_ce = M / r is ill-conditioned here ({:+.1} % per degree of angle)",
                arm * 1e3,
                100.0 * arm / max_arm,
                max_arm * 1e3,
                100.0 * rel.to_radians()
            ),
        });
    }
    if let Some(note) = &d.note {
        flags.push(Flag {
            kind: "noted".into(),
            reason: note.clone(),
        });
    }
    if force < 0.0 {
        flags.push(Flag {
            kind: "sign".into(),
            reason: "the reading is positive: a contractile element cannot push (readings are negative on the rig)".into(),
        });
    }
    flags
}

/// A row's force SD in fits: never below 1 % of its force.
fn fit_sd(r: &Row) -> f64 {
    r.force_sd_n.max(0.01 * r.force_n.abs()).max(1e-9)
}

/// (length, force, SD) of the unflagged rows, one left out if asked.
fn clean_points(rows: &[Row], clean: &[usize], skip: Option<usize>) -> Vec<(f64, f64, f64)> {
    clean
        .iter()
        .filter(|&&j| Some(j) != skip)
        .map(|&j| (rows[j].length_m, rows[j].force_n, fit_sd(&rows[j])))
        .collect()
}

/// Outliers: while a Gaussian force-length curve through the unflagged
/// rows does not explain them within their standard deviations (chi^2
/// above its 99th percentile), the row whose removal improves the fit
/// most is flagged if it lies more than `outlier_z` SDs from the curve
/// through the others.
fn flag_outliers(rows: &mut [Row], outlier_z: f64) {
    loop {
        let clean: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].flags.is_empty())
            .collect();
        if clean.len() < 5 {
            return;
        }
        let Ok(all) = fit_curve(CurveKind::Gaussian, &clean_points(rows, &clean, None)) else {
            return;
        };
        if all.chi2 <= chi2_quantile_99(clean.len() - 3) {
            return;
        }
        let mut best: Option<(usize, f64, f64)> = None;
        for i in removal_candidates(rows, &clean, &all) {
            let Ok(fit) = fit_curve(CurveKind::Gaussian, &clean_points(rows, &clean, Some(i)))
            else {
                continue;
            };
            let z = (rows[i].force_n - fit.force(rows[i].length_m)) / fit_sd(&rows[i]);
            if best.is_none_or(|b| fit.chi2 < b.1) {
                best = Some((i, fit.chi2, z));
            }
        }
        let Some((i, chi2_rest, z)) = best else {
            return;
        };
        if z.abs() <= outlier_z {
            return;
        }
        let pred = fit_curve(CurveKind::Gaussian, &clean_points(rows, &clean, Some(i)))
            .map(|f| f.force(rows[i].length_m))
            .unwrap_or(f64::NAN);
        let reason = format!(
            "{:.0} N against {:.0} N from a Gaussian force-length curve through the other rows ({z:+.1} SD); without it chi^2 falls from {:.1} to {:.1}",
            rows[i].force_n, pred, all.chi2, chi2_rest
        );
        rows[i].flags.push(Flag {
            kind: "outlier".into(),
            reason,
        });
    }
}

/// How many of the rows worst fitted by the curve through all are tried
/// as the one to remove: refitting without every row would make a long
/// MVC series cubic in its length (300 rows: minutes).
const REMOVAL_CANDIDATES: usize = 10;

/// The rows whose removal may improve the fit most: the
/// `REMOVAL_CANDIDATES` largest standardised residuals of the curve
/// through all, and the shortest and longest rows (the curve's ends
/// leverage it most). For a short series that is every row.
fn removal_candidates(rows: &[Row], clean: &[usize], all: &CurveFit) -> Vec<usize> {
    let z = |i: usize| ((rows[i].force_n - all.force(rows[i].length_m)) / fit_sd(&rows[i])).abs();
    let mut by_z = clean.to_vec();
    by_z.sort_by(|&a, &b| z(b).total_cmp(&z(a)));
    by_z.truncate(REMOVAL_CANDIDATES);
    let length = |i: &usize| rows[*i].length_m;
    let shortest = clean.iter().min_by(|a, b| length(a).total_cmp(&length(b)));
    let longest = clean.iter().max_by(|a, b| length(a).total_cmp(&length(b)));
    for &end in [shortest, longest].into_iter().flatten() {
        if !by_z.contains(&end) {
            by_z.push(end);
        }
    }
    by_z.sort_unstable();
    by_z
}

/// Divides each force by the largest unflagged one (all rows' when every
/// row is flagged) and returns it.
fn normalise(rows: &mut [Row]) -> Result<f64> {
    let max_force = rows
        .iter()
        .filter(|r| r.flags.is_empty())
        .map(|r| r.force_n)
        .fold(f64::NEG_INFINITY, f64::max);
    let max_force = if max_force.is_finite() {
        max_force
    } else {
        rows.iter().map(|r| r.force_n).fold(0.0, f64::max)
    };
    // Every reading positive: nothing to normalise by (and no row a
    // contractile element could have produced).
    if max_force <= 0.0 {
        return Err(Error::msg(
            "no row gives a positive contractile-element force: on the rig the readings (minus the relaxed reference) are negative",
        ));
    }
    for r in rows.iter_mut() {
        r.normalised = r.force_n / max_force;
    }
    Ok(max_force)
}

/// The force-length curve through the unflagged rows, its values stored
/// in every row.
fn fit_rows(kind: CurveKind, rows: &mut [Row]) -> Result<CurveFit> {
    let used: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i].flags.is_empty())
        .collect();
    let mut f = fit_curve(kind, &clean_points(rows, &used, None))?;
    f.rows = used;
    for r in rows.iter_mut() {
        r.fitted_n = Some(f.force(r.length_m));
    }
    Ok(f)
}

impl Analysis {
    /// The table as text.
    pub fn text(&self) -> String {
        let mut s = format!(
            "MVC {} of `{}` about `{}`{}: d_load {:.1} mm, d_crossA {:.1} mm, d_crossB {:.1} mm\n",
            self.direction.name(),
            self.muscle,
            self.coordinate,
            self.subject
                .as_ref()
                .map(|s| format!(" (subject {s})"))
                .unwrap_or_default(),
            self.d_load_m * 1e3,
            self.d_cross_a_m * 1e3,
            self.d_cross_b_m * 1e3
        );
        // The parameters' share, in columns of its own, when asked for.
        let par = !self.param_sd.is_empty();
        let (ph, pu) = if par {
            (
                format!(" {:>9} {:>9}", "len+-par", "F+-par"),
                format!(" {:>9} {:>9}", "mm", "N"),
            )
        } else {
            (String::new(), String::new())
        };
        s.push_str(&format!(
            "{:>9} {:>10} {:>9} {:>10} {:>10} {:>8} {:>9} {:>10}{ph}  flags\n",
            "angle", "F_meas", "moment", "arm", "length", "F_ce", "+-sd", "normalised"
        ));
        s.push_str(&format!(
            "{:>9} {:>10} {:>9} {:>10} {:>10} {:>8} {:>9} {:>10}{pu}\n",
            "deg", "N", "N m", "mm", "m", "N", "N", ""
        ));
        for r in &self.rows {
            let flags: Vec<&str> = r.flags.iter().map(|f| f.kind.as_str()).collect();
            let pv = if par {
                format!(
                    " {:>9.1} {:>9.1}",
                    r.length_param_sd_m * 1e3,
                    r.force_param_sd_n
                )
            } else {
                String::new()
            };
            s.push_str(&format!(
                "{:>9.1} {:>10.2} {:>9.2} {:>10.2} {:>10.4} {:>8.0} {:>9.1} {:>10.3}{pv}  {}\n",
                r.angle_deg,
                r.measured_n,
                r.moment_nm,
                r.moment_arm_m * 1e3,
                r.length_m,
                r.force_n,
                r.force_sd_n,
                r.normalised,
                flags.join(", ")
            ));
        }
        for r in &self.rows {
            for f in &r.flags {
                s.push_str(&format!(
                    "flag at {:.1} deg: {}: {}\n",
                    r.angle_deg, f.kind, f.reason
                ));
            }
        }
        if let Some(f) = &self.fit {
            s.push_str(&format!(
                "fitted {} curve ({} of {} rows): F_max {} N, optimal {} mm, width {} mm, rmse {:.1} N, chi2 {:.2}\n  {}\n",
                f.curve.name(),
                f.rows.len(),
                self.rows.len(),
                estimate_text(f.f_max_n, f.f_max_sd_n, 0),
                f.optimal_text(),
                f.width_text(),
                f.rmse_n,
                f.chi2,
                f.declaration()
            ));
            if !f.determined {
                s.push_str(
                    &format!("  the rows do not determine every parameter of the curve (their lengths cover one limb of it only; the curve reaches {:.0} % of its peak at the rows): the declaration reproduces the forces, not the optimum\n", 100.0 * f.peak_reached),
                );
            }
        }
        s
    }

    /// The table as CSV (SI units, named in the header).
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "angle [deg],length [m],length_sd [m],force [N],force_sd [N],normalised,measured [N],measured_sd [N],load [N],moment [N m],moment_sd [N m],moment_arm [m],fitted [N],flags,length_param_sd [m],force_param_sd [N]\n",
        );
        for r in &self.rows {
            let flags: Vec<&str> = r.flags.iter().map(|f| f.kind.as_str()).collect();
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.angle_deg,
                r.length_m,
                r.length_sd_m,
                r.force_n,
                r.force_sd_n,
                r.normalised,
                r.measured_n,
                r.measured_sd_n,
                r.load_n,
                r.moment_nm,
                r.moment_sd_nm,
                r.moment_arm_m,
                r.fitted_n.map(|v| v.to_string()).unwrap_or_default(),
                flags.join(" "),
                r.length_param_sd_m,
                r.force_param_sd_n
            ));
        }
        s
    }
}

/// The model text with `muscle`'s contractile element declaring the fitted
/// curve (the rest of the file unchanged).
pub fn write_fitted(
    session: &crate::compile::session::Session,
    muscle: &str,
    fit: &CurveFit,
    what: &str,
) -> Result<String> {
    let m = session
        .file()
        .muscles
        .iter()
        .find(|m| m.name.name == muscle)
        .ok_or_else(|| Error::msg(format!("no muscle `{muscle}` in the model")))?;
    let ce = m.contractile.as_ref().ok_or_else(|| {
        Error::msg(format!(
            "muscle `{muscle}` has no contractile element to declare the curve on"
        ))
    })?;
    let text = &session.source().text;
    let piece = |e: &crate::syntax::ast::Expr| text[e.span.start..e.span.end].to_string();
    let mut decl = format!("contractile input {}", ce.input.name);
    let comment = match &ce.max {
        Some(_) => {
            decl.push_str(&format!(" max {:.0} N", fit.f_max_n));
            format!("# {what}: fitted by msk mvc")
        }
        None => format!(
            "# {what}: fitted by msk mvc; `{}` is the force at the optimal length, {:.0} N at MVC",
            ce.input.name, fit.f_max_n
        ),
    };
    decl.push(' ');
    decl.push_str(&fit.declaration());
    if let Some(fv) = &ce.force_velocity {
        // A curve's span starts at its name, after the keyword.
        decl.push_str(" force_velocity ");
        decl.push_str(&text[fv.span.start..fv.span.end]);
    }
    if let Some(a) = &ce.activation {
        decl.push_str(&format!(" activation {}", piece(a)));
    }
    let mut out = String::with_capacity(text.len() + 200);
    out.push_str(&text[..ce.span.start]);
    out.push_str(&decl);
    out.push_str("   ");
    out.push_str(&comment);
    out.push('\n');
    out.push_str(&text[ce.span.end..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(length_m: f64, force_n: f64) -> Row {
        Row {
            angle_deg: 0.0,
            length_m,
            length_sd_m: 0.0,
            force_n,
            force_sd_n: 3.0,
            normalised: 0.0,
            measured_n: 0.0,
            measured_sd_n: 0.0,
            load_n: 0.0,
            moment_nm: 0.0,
            moment_sd_nm: 0.0,
            moment_arm_m: 0.0,
            length_param_sd_m: 0.0,
            force_param_sd_n: 0.0,
            sensitivity_per_deg: 0.0,
            fitted_n: None,
            flags: Vec::new(),
        }
    }

    #[test]
    fn outliers_of_a_long_series_are_found_among_a_few_candidates() {
        // 300 rows on a Gaussian curve with noise within one SD (10 N, 1 %
        // of the force), two of them 10 SD off.
        let mut rows: Vec<Row> = (0..300)
            .map(|i| {
                let x = 0.10 + 0.1 * i as f64 / 299.0;
                let noise = 8.0 * ((i as f64 * 12.9898).sin() * 43_758.545).fract();
                let planted = if i == 50 || i == 200 { 100.0 } else { 0.0 };
                row(
                    x,
                    1000.0 * (-((x - 0.15) / 0.04f64).powi(2)).exp() + noise + planted,
                )
            })
            .collect();
        let clean: Vec<usize> = (0..rows.len()).collect();
        let pts = clean_points(&rows, &clean, None);
        let all = fit_curve(CurveKind::Gaussian, &pts).unwrap();
        let candidates = removal_candidates(&rows, &clean, &all);
        assert!(candidates.len() <= REMOVAL_CANDIDATES + 2, "{candidates:?}");
        assert!(candidates.contains(&50) && candidates.contains(&200));
        flag_outliers(&mut rows, 3.0);
        let flagged: Vec<usize> = (0..rows.len())
            .filter(|&i| rows[i].flags.iter().any(|f| f.kind == "outlier"))
            .collect();
        assert_eq!(flagged, vec![50, 200]);
    }
}
