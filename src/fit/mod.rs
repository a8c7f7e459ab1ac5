//! Fitting a model to measured trials (`msk fit`): trials bound to
//! experiments, objectives (least squares, MAE as thesis Eqn 5.11-5.12) over
//! a time window, bounded Levenberg-Marquardt and Nelder-Mead (argmin) with
//! multi-start in parallel (rayon), the thesis's seed scheme, finite-
//! difference sensitivities of the simulator, 95 % intervals from J^T J
//! with the residual variance (corrected for autocorrelated residuals),
//! correlations and practical identifiability.

// `!(x > y)` is written on purpose: it is true for NaN as well.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod columns;
pub mod global;
pub mod lm;
mod plausible;
mod starts;
pub mod stats;

use crate::compile::Options;
use crate::compile::session::Session;
use crate::data::{ColumnUnit, Table};
use crate::diag::{Error, Result};
use crate::eval::Evaluator;
use crate::ir::expr::Node;
use crate::ir::{Model, Role, StateKind};
use crate::progress::Progress;
use crate::sim::{Inputs, Method, Stepper};
use crate::units::{Dim, Unit};
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::sync::atomic::{AtomicUsize, Ordering};

/// One measured trial to fit: a data table bound to an experiment, with
/// settings of its own (`--set` values such as the hand load).
#[derive(Clone, Debug)]
pub struct TrialSpec {
    pub label: String,
    pub table: Table,
    pub units: Vec<ColumnUnit>,
    pub experiment: Option<String>,
    pub sets: Vec<crate::syntax::Assignment>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Objective {
    /// Sum of squared residuals (what LM minimises).
    LeastSquares,
    /// Mean absolute error per trial, averaged over trials (thesis 5.11-5.12).
    Mae,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Optimizer {
    LevenbergMarquardt,
    NelderMead,
}

/// Where the optimiser starts.
#[derive(Clone, Debug, PartialEq)]
pub enum Seeds {
    /// The declared guesses.
    Guess,
    /// Thesis 5.4: three seeds (the model's current values, standing for
    /// earlier results; the declared guesses, physiologically realistic;
    /// all zeros, clamped into the bounds), then restarts from the best
    /// until the objective is stable to 3 significant figures.
    Thesis,
    /// The guesses and n - 1 points spread through the bounds.
    Spread(usize),
    /// Explicit start points (in the order of the estimated parameters).
    List(Vec<Vec<f64>>),
    /// Global search: the given points (earlier estimates), the thesis's
    /// seeds and a space-filling design through the bounds, start states
    /// from the data, in batches until the best objective is reproduced by
    /// at least two independent starts or `max_starts` have run.
    Global {
        first: Vec<Vec<f64>>,
        max_starts: usize,
    },
}

/// Starts whose objective lies within this share of the best found the
/// same optimum (LM stops at a relative cost change of 1e-10; distinct
/// local minima of these problems differ by far more).
pub const SAME_OPTIMUM: f64 = 2e-3;

/// A parameter is pinned down when its 95 % half-width is below this share
/// of its range (the width of its bounds, else its scale) and, for a
/// magnitude bounded below by zero, below its value.
pub const PINNED_SHARE: f64 = 0.1;

/// Default number of starts a global search may use.
pub const GLOBAL_MAX_STARTS: usize = 24;

#[derive(Clone, Debug)]
pub struct FitOptions {
    pub subject: Option<String>,
    pub sets: Vec<crate::syntax::Assignment>,
    /// Parameters to estimate (default: the model's `estimate`s).
    pub estimate: Option<Vec<String>>,
    /// Parameters estimated separately for each trial (start states).
    pub per_trial: Vec<String>,
    /// Time window (s) after the release; default: the experiment's
    /// duration (the elbow's 2 s) within the data.
    pub window: Option<(f64, f64)>,
    pub rtol: f64,
    /// The simulations' integrator (tolerances `rtol`, `rtol / 100`).
    pub integrator: crate::sim::implicit::Integrator,
    pub objective: Objective,
    pub optimizer: Optimizer,
    pub seeds: Seeds,
    /// Receives the cost and the count of simulations as the fit runs.
    pub progress: Option<Progress>,
    pub max_iter: usize,
}

impl Default for FitOptions {
    fn default() -> FitOptions {
        FitOptions {
            subject: None,
            sets: Vec::new(),
            estimate: None,
            per_trial: Vec::new(),
            window: None,
            rtol: 1e-9,
            integrator: crate::sim::implicit::Integrator::Auto,
            objective: Objective::LeastSquares,
            optimizer: Optimizer::LevenbergMarquardt,
            seeds: Seeds::Guess,
            progress: None,
            max_iter: 100,
        }
    }
}

/// A data column compared with a model quantity.
#[derive(Clone, Debug)]
pub struct Column {
    /// Name in the data.
    pub data: String,
    /// The model quantity it is compared with (a sensor reading it, else
    /// the quantity of the same name).
    pub quantity: String,
    pub measured: Vec<f64>,
    pub dim: Dim,
    /// Factor on its residuals: the first column's noise scale over this
    /// column's, so that columns of other units (theta in rad, theta_dot
    /// in rad/s) count by their noise, not by their unit. 1 for the first.
    pub weight: f64,
}

/// A trial ready to simulate.
pub struct Trial {
    pub label: String,
    pub experiment: Option<String>,
    pub ev: Evaluator,
    pub base: Vec<f64>,
    pub times: Vec<f64>,
    pub columns: Vec<Column>,
    pub inputs: Inputs,
    pub notes: Vec<String>,
    pub quantum: Option<f64>,
    /// The trial's own settings (NAME=VALUE).
    pub sets: Vec<crate::syntax::Assignment>,
    /// Doubts about the data (an angle column implausible in radians).
    pub warnings: Vec<String>,
}

impl Trial {
    pub fn n_residuals(&self) -> usize {
        self.times.len() * self.columns.len()
    }
}

/// An estimated quantity: a model parameter, shared or of one trial.
#[derive(Clone, Debug)]
pub struct Var {
    /// Display name (`th0@packet2` for a per-trial parameter).
    pub name: String,
    pub param: String,
    pub unit: Unit,
    pub lower: f64,
    pub upper: f64,
    pub guess: f64,
    /// The model's value before fitting.
    pub value: f64,
    pub scale: f64,
    pub trial: Option<usize>,
    /// Index of the parameter in each trial's model.
    pub index: Vec<usize>,
}

/// Trials, estimated quantities and the simulator settings.
pub struct Problem {
    pub model_name: String,
    pub trials: Vec<Trial>,
    pub vars: Vec<Var>,
    pub method: Method,
    pub objective: Objective,
    evals: AtomicUsize,
    pub progress: Option<Progress>,
    /// The first trial simulation that failed, and why (what a fit whose
    /// every start fails reports).
    failure: std::sync::Mutex<Option<String>>,
}

/// The step budget of one trial simulation in a fit: a trial of a few
/// seconds takes thousands of steps, so a simulation that needs more is
/// stiff or out of scale, and fails in a second or two, not in minutes.
const FIT_MAX_STEPS: u64 = 500_000;

/// The most samples of one trial a fit compares: a longer record is
/// thinned to every k-th sample (its residuals are strongly correlated at
/// such rates anyway, so the effective sample size hardly changes).
const MAX_TRIAL_SAMPLES: usize = 100_000;

/// Every k-th of the window's samples when there are more than `max`,
/// and k (1 when all are kept).
fn thin(keep: Vec<usize>, max: usize) -> (Vec<usize>, usize) {
    if keep.len() <= max {
        return (keep, 1);
    }
    let k = keep.len().div_ceil(max);
    (keep.into_iter().step_by(k).collect(), k)
}

fn col_err(table: &Table, col: &str, msg: String) -> Error {
    Error::msg(format!("{}: column `{col}`: {msg}", table.source))
}

/// The indices of the samples inside the fit window: the experiment's
/// duration (or the data) unless a window is given.
fn window_samples(table: &Table, model: &Model, window: Option<(f64, f64)>) -> Result<Vec<usize>> {
    let t_end_data = *table.times.last().unwrap_or(&0.0);
    let (w0, w1) = match window {
        Some(w) => w,
        None => (0.0, model.duration.unwrap_or(f64::INFINITY)),
    };
    let (w0, w1) = (w0.max(0.0), w1.min(t_end_data));
    let keep: Vec<usize> = (0..table.len())
        .filter(|&k| table.times[k] >= w0 - 1e-12 && table.times[k] <= w1 + 1e-12)
        .collect();
    // A handful of a long record's samples in the window: most likely a
    // time column in another unit than its header says (ms under `[s]`).
    if keep.len() < 10 && table.len() >= 10 * keep.len().max(1) {
        return Err(Error::msg(format!(
            "{}: only {} of {} samples lie between {w0} s and {w1} s (the data span {} to {} s): is the time column in the unit its header names?",
            table.source,
            keep.len(),
            table.len(),
            table.times.first().copied().unwrap_or(f64::NAN),
            t_end_data
        ))
        .with_help("give the unit in the header (`time [ms]`), or a --window"));
    }
    if keep.len() < 2 {
        return Err(Error::msg(format!(
            "{}: fewer than 2 samples between {w0} s and {w1} s (the data span {} to {} s; time 0 is the release)",
            table.source,
            table.times.first().copied().unwrap_or(f64::NAN),
            t_end_data
        )));
    }
    Ok(keep)
}

/// A column's declared unit must be of the kind of what it is bound to.
fn check_column_unit(
    table: &Table,
    name: &str,
    unit: Option<&Unit>,
    dim: Dim,
    what: &str,
) -> Result<()> {
    if let Some(u) = unit
        && !u.dim.compatible(dim)
    {
        return Err(col_err(
            table,
            name,
            format!(
                "wrong unit: {what} `{name}` is {}, so the column needs a unit of that kind, not `{}`",
                crate::compile::lower::show_dim(dim),
                u.text
            ),
        ));
    }
    Ok(())
}

fn missing_column(table: &Table, name: &str, model: &Model) -> Error {
    let outs: Vec<&str> = model.outputs.iter().map(|s| s.as_str()).collect();
    let ins: Vec<&str> = model.inputs.iter().map(|s| s.name.as_str()).collect();
    col_err(
        table,
        name,
        format!(
            "missing in the model: `{name}` is neither a quantity nor an input of `{}` (outputs: {}; inputs: {})",
            model.name,
            outs.join(", "),
            if ins.is_empty() {
                "none".into()
            } else {
                ins.join(", ")
            }
        ),
    )
}

/// Binds each data column to a model input (the signal that drives the
/// simulation) or a quantity (compared with the simulation).
fn bind_columns(spec: &TrialSpec, model: &Model, keep: &[usize]) -> Result<(Vec<Column>, Inputs)> {
    let table = &spec.table;
    let mut columns = Vec::new();
    let mut input_cols: Vec<(usize, usize)> = Vec::new();
    for (ci, name) in table.names.iter().enumerate() {
        let unit = spec
            .units
            .iter()
            .find(|u| &u.name == name)
            .and_then(|u| u.unit.as_ref());
        if let Some(i) = model.input_index(name) {
            check_column_unit(table, name, unit, model.inputs[i].unit.dim, "the input")?;
            input_cols.push((i, ci));
            continue;
        }
        let q = model
            .quantity_for_column(name)
            .ok_or_else(|| missing_column(table, name, model))?;
        check_column_unit(table, name, unit, q.dim, "the model quantity")?;
        columns.push(Column {
            data: name.clone(),
            quantity: q.name.clone(),
            measured: keep.iter().map(|&k| table.columns[ci][k]).collect(),
            dim: q.dim,
            weight: 1.0,
        });
    }
    if columns.is_empty() {
        return Err(Error::msg(format!(
            "{}: no column to compare with the model (only inputs)",
            table.source
        ))
        .with_help(format!(
            "name a column after a model output: {}",
            model.outputs.join(", ")
        )));
    }
    let inputs = if input_cols.is_empty() {
        Inputs::Model
    } else {
        let ni = model.inputs.len();
        let rows = (0..table.len())
            .map(|k| {
                let mut row = vec![0.0; ni];
                for &(i, ci) in &input_cols {
                    row[i] = table.columns[ci][k];
                }
                row
            })
            .collect();
        Inputs::Table {
            times: table.times.clone(),
            rows,
            hold: false,
        }
    };
    Ok((columns, inputs))
}

/// One trial: its variant of the model compiled (once, by the session)
/// and its data bound.
fn bind_trial(session: &Session, spec: &TrialSpec, opts: &FitOptions) -> Result<Trial> {
    let mut sets = opts.sets.clone();
    sets.extend(spec.sets.iter().cloned());
    let c = session.compile(&Options {
        subject: opts.subject.clone(),
        experiment: spec.experiment.clone(),
        sets,
    })?;
    let model = c.model.clone();
    let table = &spec.table;
    let keep = window_samples(table, &model, opts.window)?;
    let n_window = keep.len();
    let (keep, stride) = thin(keep, MAX_TRIAL_SAMPLES);
    let (columns, inputs) = bind_columns(spec, &model, &keep)?;
    // Values implausible for their unit, compared and driving columns alike.
    let inputs_read: Vec<(&str, Dim, Vec<f64>)> = table
        .names
        .iter()
        .enumerate()
        .filter_map(|(ci, n)| {
            let i = model.input_index(n)?;
            let v = keep.iter().map(|&k| table.columns[ci][k]).collect();
            Some((n.as_str(), model.inputs[i].unit.dim, v))
        })
        .collect();
    let warnings = plausible::unit_doubts(
        &spec.units,
        columns
            .iter()
            .map(|c| (c.data.as_str(), c.dim, c.measured.as_slice()))
            .chain(inputs_read.iter().map(|(n, d, v)| (*n, *d, v.as_slice()))),
    );
    let mut warnings = warnings;
    if stride > 1 {
        warnings.push(format!(
            "{n_window} samples in the fit window: one in {stride} is used ({}), at most {MAX_TRIAL_SAMPLES} per trial",
            keep.len()
        ));
    }
    Ok(Trial {
        label: spec.label.clone(),
        experiment: spec.experiment.clone(),
        base: model.param_values(),
        ev: Evaluator::new(model),
        times: keep.iter().map(|&k| table.times[k]).collect(),
        columns,
        inputs,
        notes: table.notes.clone(),
        quantum: table.quantum,
        sets: spec.sets.clone(),
        warnings,
    })
}

/// A `--set` of an estimated parameter would be overwritten by the fit.
fn refuse_set_estimate(name: &str, opts: &FitOptions, trials: &[Trial]) -> Result<()> {
    let named = |s: &&crate::syntax::Assignment| s.name == name;
    if let Some(s) = opts.sets.iter().find(|s| named(s)) {
        return Err(Error::msg(format!(
            "--set {s}: `{name}` is estimated, so the fit would replace this value: leave it out of the estimates (--estimate) to hold it, or drop the --set"
        )));
    }
    if let Some((t, s)) = trials
        .iter()
        .find_map(|t| t.sets.iter().find(|s| named(s)).map(|s| (t, s)))
    {
        return Err(Error::msg(format!(
            "trial {}: set {s}: `{name}` is estimated, so the fit would replace this value: leave it out of the estimates or drop the setting",
            t.label
        )));
    }
    Ok(())
}

/// The estimated quantities: each named parameter shared by the trials,
/// or one per trial for those in `--per-trial`.
fn estimated_vars(model0: &Model, trials: &[Trial], opts: &FitOptions) -> Result<Vec<Var>> {
    let names: Vec<String> = match &opts.estimate {
        Some(list) => list.clone(),
        None => model0
            .params
            .iter()
            .filter(|p| matches!(p.role, Role::Estimated { .. }))
            .map(|p| p.name.clone())
            .collect(),
    };
    for n in &opts.per_trial {
        if !names.contains(n) {
            return Err(Error::msg(format!(
                "--per-trial {n}: `{n}` is not among the estimated parameters ({})",
                names.join(", ")
            )));
        }
    }
    let mut vars = Vec::new();
    for name in &names {
        let Some(i0) = model0.param_index(name) else {
            let hint =
                crate::compile::names::closest(name, model0.params.iter().map(|p| p.name.as_str()))
                    .map(|h| format!(" (did you mean `{h}`?)"))
                    .unwrap_or_default();
            return Err(Error::msg(format!(
                "--estimate {name}: `{name}` is not a parameter of `{}`{hint}",
                model0.name
            )));
        };
        let p = &model0.params[i0];
        refuse_set_estimate(name, opts, trials)?;
        let (lower, upper, guess) = match p.role {
            Role::Estimated {
                lower,
                upper,
                guess,
            } => (lower, upper, guess),
            Role::Known => (f64::NEG_INFINITY, f64::INFINITY, p.value),
        };
        let mut index = Vec::new();
        for t in trials {
            index.push(
                t.ev.model.param_index(name).ok_or_else(|| {
                    Error::msg(format!("`{name}` is missing in trial {}", t.label))
                })?,
            );
        }
        let scale = if (upper - lower).is_finite() {
            upper - lower
        } else {
            p.value.abs().max(guess.abs()).max(1e-3)
        };
        let var = |name: String, guess: f64, value: f64, trial: Option<usize>| Var {
            name,
            param: p.name.clone(),
            unit: p.unit.clone(),
            lower,
            upper,
            guess,
            value,
            scale,
            trial,
            index: index.clone(),
        };
        if opts.per_trial.contains(name) {
            for (k, t) in trials.iter().enumerate() {
                let g = data_guess(t, index[k]).unwrap_or(guess).clamp(lower, upper);
                vars.push(var(format!("{name}@{}", t.label), g, g, Some(k)));
            }
        } else {
            // One trial: a start parameter's guess comes from its data.
            let guess = match trials {
                [t] => data_guess(t, index[0]).unwrap_or(guess).clamp(lower, upper),
                _ => guess,
            };
            vars.push(var(name.clone(), guess, p.value, None));
        }
    }
    Ok(vars)
}

impl Problem {
    /// Binds the data to the session's model, each trial's variant
    /// compiled once.
    pub fn new(session: &Session, specs: &[TrialSpec], opts: &FitOptions) -> Result<Problem> {
        if specs.is_empty() {
            return Err(Error::msg(
                "fit: no data (give --data FILE or --trials T.toml)",
            ));
        }
        let mut trials = specs
            .iter()
            .map(|spec| bind_trial(session, spec, opts))
            .collect::<Result<Vec<Trial>>>()?;
        columns::set_weights(&mut trials);
        let vars = estimated_vars(&trials[0].ev.model, &trials, opts)?;
        let progress = opts.progress.clone();
        Ok(Problem {
            model_name: trials[0].ev.model.name.clone(),
            trials,
            vars,
            method: opts.integrator.method(opts.rtol, opts.rtol * 1e-2),
            objective: opts.objective,
            evals: AtomicUsize::new(0),
            progress,
            failure: std::sync::Mutex::new(None),
        })
    }

    pub fn n_residuals(&self) -> usize {
        self.trials.iter().map(|t| t.n_residuals()).sum()
    }

    /// Simulations run so far.
    pub fn evaluations(&self) -> usize {
        self.evals.load(Ordering::Relaxed)
    }

    fn affects(&self, v: usize, k: usize) -> bool {
        self.vars[v].trial.is_none_or(|t| t == k)
    }

    /// Parameter vector of trial k at the estimates x.
    pub fn trial_params(&self, k: usize, x: &[f64]) -> Vec<f64> {
        let mut p = self.trials[k].base.clone();
        for (v, var) in self.vars.iter().enumerate() {
            if self.affects(v, k) {
                p[var.index[k]] = x[v];
            }
        }
        p
    }

    /// Simulated values of trial k at its sample times, per column.
    pub fn predict(&self, k: usize, x: &[f64]) -> Result<Vec<Vec<f64>>> {
        let r = self.simulate_trial(k, x);
        if let Err(e) = &r
            && let Ok(mut f) = self.failure.lock()
            && f.is_none()
        {
            *f = Some(format!("trial {}: {}", self.trials[k].label, e.message()));
        }
        r
    }

    /// The first trial simulation that failed in this fit, and why.
    pub fn first_failure(&self) -> Option<String> {
        self.failure.lock().ok().and_then(|f| f.clone())
    }

    fn simulate_trial(&self, k: usize, x: &[f64]) -> Result<Vec<Vec<f64>>> {
        self.evals.fetch_add(1, Ordering::Relaxed);
        let t = &self.trials[k];
        let p = self.trial_params(k, x);
        let mut st = Stepper::new(&t.ev, Some(&p), 0.0, None, t.inputs.clone(), self.method)?;
        st.max_steps = FIT_MAX_STEPS;
        let t_end = *t.times.last().unwrap_or(&0.0);
        st.advance_to(t_end)?;
        let names: Vec<String> = t.columns.iter().map(|c| c.quantity.clone()).collect();
        let rows = st.solution().sample(&t.times, &names)?;
        let mut out = vec![Vec::with_capacity(rows.len()); names.len()];
        for row in rows {
            for (c, v) in row.into_iter().enumerate() {
                out[c].push(v);
            }
        }
        if out.iter().flatten().any(|v| !v.is_finite()) {
            return Err(Error::msg(format!(
                "trial {}: the simulation is not finite",
                t.label
            )));
        }
        Ok(out)
    }

    /// Residuals (simulated - measured) of trial k.
    pub fn trial_residuals(&self, k: usize, x: &[f64]) -> Result<Vec<f64>> {
        let pred = self.predict(k, x)?;
        let t = &self.trials[k];
        let mut r = Vec::with_capacity(t.n_residuals());
        for (c, col) in t.columns.iter().enumerate() {
            for (s, m) in pred[c].iter().zip(&col.measured) {
                r.push((s - m) * col.weight);
            }
        }
        Ok(r)
    }

    /// All residuals, trials in order (simulated in parallel).
    pub fn residuals(&self, x: &[f64]) -> Result<Vec<f64>> {
        let parts: Vec<Result<Vec<f64>>> = (0..self.trials.len())
            .into_par_iter()
            .map(|k| self.trial_residuals(k, x))
            .collect();
        let mut r = Vec::with_capacity(self.n_residuals());
        for p in parts {
            r.extend(p?);
        }
        Ok(r)
    }

    fn offsets(&self) -> Vec<usize> {
        let mut o = vec![0];
        for t in &self.trials {
            o.push(o.last().copied().unwrap_or(0) + t.n_residuals());
        }
        o
    }

    /// Forward-difference Jacobian of the residuals (each column only over
    /// the trials the variable affects), simulations in parallel.
    pub fn jacobian(&self, x: &[f64], r0: &[f64]) -> Result<DMatrix<f64>> {
        let off = self.offsets();
        let pairs: Vec<(usize, usize)> = (0..self.vars.len())
            .flat_map(|v| (0..self.trials.len()).map(move |k| (v, k)))
            .filter(|&(v, k)| self.affects(v, k))
            .collect();
        type Column = (usize, usize, f64, Vec<f64>);
        let cols: Vec<Result<Column>> = pairs
            .par_iter()
            .map(|&(v, k)| {
                let var = &self.vars[v];
                let mut h = 1e-5 * var.scale.max(1e-9);
                if x[v] + h > var.upper {
                    h = -h;
                }
                let mut xp = x.to_vec();
                xp[v] += h;
                let h = xp[v] - x[v];
                Ok((v, k, h, self.trial_residuals(k, &xp)?))
            })
            .collect();
        let mut j = DMatrix::zeros(r0.len(), self.vars.len());
        for c in cols {
            let (v, k, h, rp) = c?;
            for (i, rv) in rp.iter().enumerate() {
                j[(off[k] + i, v)] = (rv - r0[off[k] + i]) / h;
            }
        }
        Ok(j)
    }

    /// Objective value of residuals: least squares 0.5 |r|^2 or the
    /// thesis's overall MAE (mean of the per-trial MAEs).
    pub fn objective_of(&self, r: &[f64]) -> f64 {
        match self.objective {
            Objective::LeastSquares => 0.5 * r.iter().map(|v| v * v).sum::<f64>(),
            Objective::Mae => {
                let off = self.offsets();
                let n = self.trials.len() as f64;
                (0..self.trials.len())
                    .map(|k| {
                        let s = &r[off[k]..off[k + 1]];
                        s.iter().map(|v| v.abs()).sum::<f64>() / s.len().max(1) as f64
                    })
                    .sum::<f64>()
                    / n
            }
        }
    }

    pub fn lower(&self) -> Vec<f64> {
        self.vars.iter().map(|v| v.lower).collect()
    }
    pub fn upper(&self) -> Vec<f64> {
        self.vars.iter().map(|v| v.upper).collect()
    }
    pub fn scales(&self) -> Vec<f64> {
        self.vars.iter().map(|v| v.scale).collect()
    }
    pub fn guesses(&self) -> Vec<f64> {
        self.vars.iter().map(|v| v.guess).collect()
    }

    /// Shows the cost so far; the position counts the simulations.
    fn tick(&self, cost: f64) {
        if let Some(pb) = &self.progress {
            let n = self.evaluations();
            pb.set_message(format!("fit: cost {cost:.6e}, {n} simulations"));
            pb.set_position(n as u64);
        }
    }

    /// One optimisation from x0.
    pub fn optimize_from(
        &self,
        x0: &[f64],
        optimizer: Optimizer,
        max_iter: usize,
    ) -> Option<Start> {
        let lo = self.lower();
        let hi = self.upper();
        let sc = self.scales();
        match optimizer {
            Optimizer::LevenbergMarquardt => {
                let f = |x: &[f64]| self.residuals(x).ok();
                let jac = |x: &[f64], r: &[f64]| {
                    self.tick(0.5 * r.iter().map(|v| v * v).sum::<f64>());
                    self.jacobian(x, r).ok()
                };
                let o = lm::LmOptions {
                    max_iter,
                    ..lm::LmOptions::default()
                };
                let res = lm::minimize(x0, &lo, &hi, &sc, &f, &jac, &o)?;
                let r = self.residuals(&res.x).ok()?;
                Some(Start {
                    x0: x0.to_vec(),
                    objective: self.objective_of(&r),
                    x: res.x,
                    iterations: res.iterations,
                    converged: res.converged,
                    reason: res.reason,
                })
            }
            Optimizer::NelderMead => nelder_mead(self, x0, max_iter.max(200) * 10),
        }
    }

    /// The start points for a seed scheme.
    pub fn seeds(&self, seeds: &Seeds) -> Vec<Vec<f64>> {
        let g = self.guesses();
        let clampv = |x: Vec<f64>| -> Vec<f64> {
            x.iter()
                .zip(&self.vars)
                .map(|(v, var)| v.clamp(var.lower, var.upper))
                .collect()
        };
        match seeds {
            Seeds::Guess => vec![g],
            Seeds::Thesis => {
                let values: Vec<f64> = self.vars.iter().map(|v| v.value).collect();
                let zeros: Vec<f64> = self
                    .vars
                    .iter()
                    .map(|v| if v.trial.is_some() { v.guess } else { 0.0 })
                    .collect();
                vec![clampv(values), g, clampv(zeros)]
            }
            Seeds::Spread(n) => {
                let mut out = vec![g.clone()];
                // A deterministic low-discrepancy spread (golden ratio).
                for s in 1..*n {
                    let x = self
                        .vars
                        .iter()
                        .enumerate()
                        .map(|(i, v)| {
                            if v.trial.is_some() || !(v.upper - v.lower).is_finite() {
                                return g[i];
                            }
                            let u = (s as f64 * (0.618_033_988_75 + 0.1 * i as f64)).fract();
                            // Log-spread for ranges that start at zero.
                            let span = v.upper - v.lower;
                            v.lower + span * u.powi(3)
                        })
                        .collect();
                    out.push(x);
                }
                out
            }
            Seeds::List(l) => l.iter().map(|x| clampv(x.clone())).collect(),
            // The first points of the global search (`global_starts` adds
            // its space-filling design to these): the given ones, then the
            // thesis's seeds.
            Seeds::Global { first, .. } => {
                let mut out: Vec<Vec<f64>> = first.iter().map(|x| clampv(x.clone())).collect();
                for s in self.seeds(&Seeds::Thesis) {
                    if !out.contains(&s) {
                        out.push(s);
                    }
                }
                out
            }
        }
    }

    /// Multi-start fit (starts in parallel), then the statistics at the best.
    pub fn fit(&self, opts: &FitOptions) -> Result<FitResult> {
        let t0 = std::time::Instant::now();
        let mut starts: Vec<Start> = match &opts.seeds {
            Seeds::Global { first, max_starts } => {
                self.global_starts(first, *max_starts, opts.optimizer, opts.max_iter)?
            }
            other => {
                let seeds = self.seeds(other);
                for s in &seeds {
                    if s.len() != self.vars.len() {
                        return Err(Error::msg(format!(
                            "a seed has {} values for {} estimated parameters",
                            s.len(),
                            self.vars.len()
                        )));
                    }
                }
                seeds
                    .par_iter()
                    .filter_map(|s| self.optimize_from(s, opts.optimizer, opts.max_iter))
                    .collect()
            }
        };
        if starts.is_empty() {
            return Err(Error::msg(match self.first_failure() {
                Some(f) => format!("fit: every start failed: {f}"),
                None => "fit: every start failed (the simulation fails at the seeds)".into(),
            })
            .with_help("check the bounds and guesses, and that trial's settings"));
        }
        let mut best = starts
            .iter()
            .min_by(|a, b| a.objective.total_cmp(&b.objective))
            .cloned()
            .ok_or_else(|| Error::msg("fit: no start"))?;
        let mut cycles = 0;
        if opts.seeds == Seeds::Thesis {
            // Second stage: restart from the best until the objective is
            // the same to 3 significant figures.
            let sig3 = |v: f64| format!("{v:.2e}");
            for _ in 0..10 {
                cycles += 1;
                let Some(next) = self.optimize_from(&best.x, opts.optimizer, opts.max_iter) else {
                    break;
                };
                let same = sig3(next.objective) == sig3(best.objective);
                if next.objective <= best.objective {
                    best = next;
                }
                if same {
                    break;
                }
            }
        }
        starts.sort_by(|a, b| a.objective.total_cmp(&b.objective));
        if let Some(pb) = &self.progress {
            pb.finish_and_clear();
        }
        if !best.objective.is_finite() {
            return Err(Error::msg(format!(
                "fit: the objective is {} at the best start: a data value or a simulated output is out of any physical scale",
                best.objective
            )));
        }
        let mut res = self.statistics(&best.x)?;
        res.reproduced = global::reproduced(&starts);
        let start_warnings = self.start_warnings(&res.x, &res.residuals);
        res.warnings.extend(start_warnings);
        res.starts = starts;
        res.cycles = cycles;
        res.converged = best.converged;
        res.reason = best.reason.clone();
        res.seconds = t0.elapsed().as_secs_f64();
        res.evaluations = self.evaluations();
        res.optimizer = opts.optimizer;
        Ok(res)
    }

    /// Each trial's errors and effective sample size (per column, the
    /// effective sizes add) from the residuals of all trials.
    fn trial_errors(&self, r: &[f64]) -> Vec<TrialResult> {
        let off = self.offsets();
        let mut trials = Vec::new();
        for (k, t) in self.trials.iter().enumerate() {
            let s = &r[off[k]..off[k + 1]];
            let m = s.len().max(1) as f64;
            let nt = t.times.len();
            let ne: f64 = (0..t.columns.len())
                .map(|c| stats::effective_n(&s[c * nt..(c + 1) * nt]))
                .sum();
            trials.push(TrialResult {
                label: t.label.clone(),
                experiment: t.experiment.clone(),
                columns: columns::errors(std::slice::from_ref(t), s),
                n: s.len(),
                rmse: (s.iter().map(|v| v * v).sum::<f64>() / m).sqrt(),
                mae: s.iter().map(|v| v.abs()).sum::<f64>() / m,
                n_eff: ne,
                notes: t.notes.clone(),
            });
        }
        trials
    }

    /// Errors, intervals, correlations and identifiability at x.
    pub fn statistics(&self, x: &[f64]) -> Result<FitResult> {
        let r = self.residuals(x)?;
        let j = self.jacobian(x, &r)?;
        let n = r.len();
        let p = self.vars.len();
        let rss: f64 = r.iter().map(|v| v * v).sum();
        let trials = self.trial_errors(&r);
        let n_eff: f64 = trials.iter().map(|t| t.n_eff).sum();
        let by_column = columns::errors(&self.trials, &r);
        let rmse = (rss / n.max(1) as f64).sqrt();
        let mae = trials.iter().map(|t| t.mae).sum::<f64>() / trials.len().max(1) as f64;
        // Variance of the residuals, and the inflation for their correlation.
        let dof = (n as f64 - p as f64).max(1.0);
        let s2 = rss / dof;
        let inflation = (n as f64 / n_eff.max(1.0)).max(1.0);
        let dof_eff = (n_eff - p as f64).max(1.0);
        let tq = stats::t95(dof_eff);
        // Active bounds: a parameter held at a bound gets no interval from
        // the local quadratic (its interval is one-sided).
        let jtj = j.tr_mul(&j);
        let scale: Vec<f64> = (0..p)
            .map(|i| {
                let d = jtj[(i, i)].sqrt();
                if d > 0.0 { 1.0 / d } else { 1.0 }
            })
            .collect();
        let mut a = jtj.clone();
        for i in 0..p {
            for k in 0..p {
                a[(i, k)] *= scale[i] * scale[k];
            }
        }
        // (nalgebra refuses the eigen-decomposition of an empty matrix.)
        let eig = if p > 0 {
            nalgebra::SymmetricEigen::new(a.clone())
        } else {
            nalgebra::SymmetricEigen {
                eigenvectors: DMatrix::zeros(0, 0),
                eigenvalues: nalgebra::DVector::zeros(0),
            }
        };
        let emax = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
        // Pseudo-inverse with a relative cut: near-singular directions are
        // reported, not inverted into nonsense.
        let mut cov = DMatrix::zeros(p, p);
        let mut singular = Vec::new();
        for (m, &ev) in eig.eigenvalues.iter().enumerate() {
            let v = eig.eigenvectors.column(m);
            if ev > 1e-10 * emax && ev > 0.0 {
                cov += (v * v.transpose()) / ev;
            }
            if !(ev > 1e-8 * emax) {
                let mut dir: Vec<(String, f64)> = (0..p)
                    .filter(|&i| v[i].abs() > 0.2)
                    .map(|i| (self.vars[i].name.clone(), v[i]))
                    .collect();
                dir.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
                singular.push(SingularDirection {
                    ratio: (ev.max(0.0) / emax).sqrt(),
                    direction: dir,
                });
            }
        }
        for i in 0..p {
            for k in 0..p {
                cov[(i, k)] *= scale[i] * scale[k] * s2 * inflation;
            }
        }
        let mut params = Vec::new();
        for (i, v) in self.vars.iter().enumerate() {
            let se = cov[(i, i)].max(0.0).sqrt();
            let unpinned = singular
                .iter()
                .any(|d| d.direction.iter().any(|(nm, _)| nm == &v.name))
                || jtj[(i, i)] <= 0.0;
            let at_bound = x[i] <= v.lower + 1e-9 * v.scale || x[i] >= v.upper - 1e-9 * v.scale;
            let half = if unpinned { f64::INFINITY } else { tq * se };
            // Judged against the parameter's range (its bounds, else its
            // scale), not its distance from zero: an angle is as well
            // pinned down whatever its origin.
            // A magnitude (bounded below by zero: a damping, a stiffness)
            // must also be told from zero: an interval wider than its
            // value leaves it loose however wide its bounds are.
            let magnitude = v.lower == 0.0;
            let loose = !(half < PINNED_SHARE * v.scale) || (magnitude && !(half < x[i].abs()));
            params.push(ParamResult {
                name: v.name.clone(),
                param: v.param.clone(),
                unit: v.unit.clone(),
                value: x[i],
                stderr: if unpinned { f64::INFINITY } else { se },
                ci95: [x[i] - half, x[i] + half],
                at_bound,
                identifiable: !unpinned && !loose,
                trial: v.trial.map(|k| self.trials[k].label.clone()),
            });
        }
        Ok(FitResult {
            model: self.model_name.clone(),
            params,
            correlation: correlation(&cov),
            singular,
            rmse,
            mae,
            columns: by_column,
            cost: self.objective_of(&r),
            objective: self.objective,
            n,
            n_eff,
            inflation,
            trials,
            x: x.to_vec(),
            residuals: r,
            starts: Vec::new(),
            reproduced: 0,
            warnings: self
                .trials
                .iter()
                .flat_map(|t| t.warnings.iter().map(|w| format!("trial {}: {w}", t.label)))
                .collect(),
            cycles: 0,
            converged: true,
            reason: String::new(),
            seconds: 0.0,
            evaluations: self.evaluations(),
            optimizer: Optimizer::LevenbergMarquardt,
        })
    }

    /// The objective over a grid of two estimated parameters (others at
    /// x): thesis Fig 5.12. Grids are linear between the given limits.
    pub fn surface(
        &self,
        x: &[f64],
        a: usize,
        b: usize,
        ra: (f64, f64),
        rb: (f64, f64),
        n: usize,
    ) -> Surface {
        let xs: Vec<f64> = (0..n)
            .map(|i| ra.0 + (ra.1 - ra.0) * i as f64 / (n - 1).max(1) as f64)
            .collect();
        let ys: Vec<f64> = (0..n)
            .map(|i| rb.0 + (rb.1 - rb.0) * i as f64 / (n - 1).max(1) as f64)
            .collect();
        let cells: Vec<(usize, usize)> = (0..n).flat_map(|i| (0..n).map(move |k| (i, k))).collect();
        let vals: Vec<f64> = cells
            .par_iter()
            .map(|&(i, k)| {
                let mut xp = x.to_vec();
                xp[a] = xs[i];
                xp[b] = ys[k];
                self.residuals(&xp)
                    .map(|r| self.objective_of(&r))
                    .unwrap_or(f64::NAN)
            })
            .collect();
        let mut z = vec![vec![f64::NAN; n]; n];
        for (c, &(i, k)) in cells.iter().enumerate() {
            z[k][i] = vals[c];
        }
        Surface {
            x_name: self.vars[a].name.clone(),
            y_name: self.vars[b].name.clone(),
            xs,
            ys,
            z,
        }
    }
}

/// A start guess for a per-trial start parameter from the data: the first
/// sample of the coordinate it starts, or the initial slope for a velocity.
fn data_guess(t: &Trial, param: usize) -> Option<f64> {
    let m = &t.ev.model;
    for s in &m.states {
        if m.dag.node(s.start) != Node::Param(param as u32) {
            continue;
        }
        let (coord, vel) = match s.kind {
            StateKind::Position(i) => (i, false),
            StateKind::Velocity(i) => (i, true),
            _ => continue,
        };
        let name = &m.states[coord].name;
        let col = t
            .columns
            .iter()
            .find(|c| &c.data == name || &c.quantity == name)?;
        if !vel {
            return col.measured.first().copied();
        }
        let k = col.measured.len().min(7);
        if k < 3 {
            return None;
        }
        return Some(stats::slope(&t.times[..k], &col.measured[..k]));
    }
    None
}

/// An error surface over two parameters.
#[derive(Clone, Debug)]
pub struct Surface {
    pub x_name: String,
    pub y_name: String,
    pub xs: Vec<f64>,
    pub ys: Vec<f64>,
    /// z[row = y index][column = x index].
    pub z: Vec<Vec<f64>>,
}

/// The outcome of one optimisation.
#[derive(Clone, Debug)]
pub struct Start {
    pub x0: Vec<f64>,
    pub x: Vec<f64>,
    pub objective: f64,
    pub iterations: usize,
    pub converged: bool,
    pub reason: String,
}

#[derive(Clone, Debug)]
pub struct ParamResult {
    pub name: String,
    pub param: String,
    pub unit: Unit,
    pub value: f64,
    pub stderr: f64,
    pub ci95: [f64; 2],
    pub at_bound: bool,
    /// The data pin it down: not in a near-singular direction, its 95 %
    /// half-width below `PINNED_SHARE` of its range and, for a magnitude
    /// bounded below by zero, below its value.
    pub identifiable: bool,
    pub trial: Option<String>,
}

#[derive(Clone, Debug)]
pub struct SingularDirection {
    /// Singular value relative to the largest (of the scaled Jacobian).
    pub ratio: f64,
    pub direction: Vec<(String, f64)>,
}

#[derive(Clone, Debug)]
pub struct TrialResult {
    pub label: String,
    pub experiment: Option<String>,
    pub n: usize,
    pub rmse: f64,
    pub mae: f64,
    pub n_eff: f64,
    pub notes: Vec<String>,
    /// Errors of each measured column in its own unit.
    pub columns: Vec<columns::ColumnErrors>,
}

#[derive(Clone, Debug)]
pub struct FitResult {
    pub model: String,
    pub params: Vec<ParamResult>,
    pub correlation: DMatrix<f64>,
    pub singular: Vec<SingularDirection>,
    /// Over all samples (SI).
    pub rmse: f64,
    /// Mean of the per-trial MAEs (thesis Eqn 5.12).
    pub mae: f64,
    /// Errors of each measured column (pooled over trials) in its own
    /// unit; rmse and mae above are of the weighted residuals.
    pub columns: Vec<columns::ColumnErrors>,
    pub cost: f64,
    pub objective: Objective,
    pub n: usize,
    pub n_eff: f64,
    /// Factor applied to the covariance for correlated residuals (n / n_eff).
    pub inflation: f64,
    pub trials: Vec<TrialResult>,
    pub x: Vec<f64>,
    pub residuals: Vec<f64>,
    pub starts: Vec<Start>,
    /// How many starts reached the best objective.
    pub reproduced: usize,
    /// Fitted values the data contradict (a start state far from the
    /// first samples).
    pub warnings: Vec<String>,
    pub cycles: usize,
    pub converged: bool,
    pub reason: String,
    pub seconds: f64,
    pub evaluations: usize,
    pub optimizer: Optimizer,
}

fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

impl FitResult {
    pub fn param(&self, name: &str) -> Option<&ParamResult> {
        self.params.iter().find(|p| p.name == name)
    }

    /// JSON of `msk fit --json` (docs/design.md: parameters with value and
    /// ci95, rmse, mae; SI, radians for angles).
    pub fn to_json(&self) -> Value {
        let mut params = serde_json::Map::new();
        for p in &self.params {
            params.insert(
                p.name.clone(),
                json!({
                    "value": p.value,
                    "ci95": [num(p.ci95[0]), num(p.ci95[1])],
                    "stderr": num(p.stderr),
                    "unit": crate::units::si_name(p.unit.dim),
                    "at_bound": p.at_bound,
                    "identifiable": p.identifiable,
                    "trial": p.trial,
                }),
            );
        }
        let names: Vec<&str> = self.params.iter().map(|p| p.name.as_str()).collect();
        let p = self.params.len();
        let matrix: Vec<Vec<Value>> = (0..p)
            .map(|i| (0..p).map(|k| num(self.correlation[(i, k)])).collect())
            .collect();
        json!({
            "model": self.model,
            "parameters": params,
            "rmse": self.rmse,
            "mae": self.mae,
            "objective": match self.objective { Objective::LeastSquares => "least_squares", Objective::Mae => "mae" },
            "optimizer": match self.optimizer { Optimizer::LevenbergMarquardt => "levenberg_marquardt", Optimizer::NelderMead => "nelder_mead" },
            "cost": self.cost,
            "n": self.n,
            "n_eff": self.n_eff,
            "covariance_inflation": self.inflation,
            "trials": self.trials.iter().map(|t| json!({
                "label": t.label, "experiment": t.experiment, "n": t.n,
                "rmse": t.rmse, "mae": t.mae, "n_eff": t.n_eff, "notes": t.notes,
                "columns": columns::to_json(&t.columns),
            })).collect::<Vec<_>>(),
            "columns": columns::to_json(&self.columns),
            "correlation": {"names": names, "matrix": matrix},
            "identifiability": {
                "near_singular": self.singular.iter().map(|d| json!({
                    "singular_value_ratio": d.ratio,
                    "direction": d.direction.iter().map(|(n, c)| json!([n, c])).collect::<Vec<_>>(),
                })).collect::<Vec<_>>(),
                "not_pinned_down": self.params.iter().filter(|p| !p.identifiable).map(|p| p.name.clone()).collect::<Vec<_>>(),
            },
            "starts": self.starts.iter().map(|s| json!({
                "seed": s.x0, "objective": s.objective, "iterations": s.iterations, "converged": s.converged,
            })).collect::<Vec<_>>(),
            "starts_reproducing_best": self.reproduced,
            "warnings": self.warnings,
            "restart_cycles": self.cycles,
            "converged": self.converged,
            "stop_reason": self.reason,
            "simulations": self.evaluations,
            "seconds": self.seconds,
        })
    }

    /// The unit of the RMSE and MAE: the weighted residuals are in the
    /// first column's unit.
    pub fn residual_unit(&self) -> &str {
        self.columns.first().map(|c| c.unit.as_str()).unwrap_or("")
    }

    /// A readable summary.
    pub fn text(&self) -> String {
        let unit = self.residual_unit();
        let mut s = format!(
            "fit of `{}`: RMSE {:.4e} {unit}, MAE {:.4e} {unit} over {} samples ({} trial(s)); {} simulations, {:.2} s\n",
            self.model,
            self.rmse,
            self.mae,
            self.n,
            self.trials.len(),
            self.evaluations,
            self.seconds
        );
        if self.starts.len() > 1 {
            s.push_str(&format!(
                "  {} starts; {} reached the best objective\n",
                self.starts.len(),
                self.reproduced
            ));
        }
        if !self.converged {
            s.push_str(&format!(
                "  warning: NOT CONVERGED ({}): the values below are where the optimizer stopped\n",
                self.reason
            ));
        }
        for w in &self.warnings {
            s.push_str(&format!("  warning: {w}\n"));
        }
        for p in &self.params {
            let u = &p.unit;
            let show = |v: f64| crate::ir::print::fmt_sig(crate::units::from_si(v, u));
            s.push_str(&format!(
                "  {:<16} {:>12} {:<10} 95 % [{}, {}]{}{}\n",
                p.name,
                show(p.value),
                u.text,
                show(p.ci95[0]),
                show(p.ci95[1]),
                if p.at_bound { "  at a bound" } else { "" },
                if p.identifiable {
                    ""
                } else {
                    "  NOT PINNED DOWN by the data"
                }
            ));
        }
        for t in &self.trials {
            s.push_str(&format!(
                "  trial {:<20} RMSE {:.4e} {unit}  MAE {:.4e} {unit}  (n {}, effective {:.0})\n",
                t.label, t.rmse, t.mae, t.n, t.n_eff
            ));
            if t.columns.len() > 1 {
                s.push_str(&columns::text(&t.columns, "      "));
            }
        }
        if self.columns.len() > 1 {
            s.push_str("  per column (own units; the RMSE above weights each by its noise):\n");
            s.push_str(&columns::text(&self.columns, "    "));
        }
        for d in &self.singular {
            s.push_str(&format!(
                "  near-singular direction (relative singular value {:.1e}): {}\n",
                d.ratio,
                d.direction
                    .iter()
                    .map(|(n, c)| format!("{c:+.2} {n}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            ));
        }
        if self.inflation > 1.5 {
            s.push_str(&format!(
                "  residuals are correlated: intervals widened by sqrt({:.1}) (effective sample size {:.0} of {})\n",
                self.inflation, self.n_eff, self.n
            ));
        }
        s
    }
}

/// argmin's cost function over the box: outside it the cost is that of
/// the nearest point plus a penalty, so the simplex comes back.
struct NmCost<'a> {
    pb: &'a Problem,
    lo: Vec<f64>,
    hi: Vec<f64>,
    scale: Vec<f64>,
}

impl NmCost<'_> {
    fn x_of(&self, z: &[f64]) -> (Vec<f64>, f64) {
        let mut pen = 0.0;
        let x = z
            .iter()
            .enumerate()
            .map(|(i, zi)| {
                let v = zi * self.scale[i];
                let c = v.clamp(self.lo[i], self.hi[i]);
                pen += ((v - c) / self.scale[i]).powi(2);
                c
            })
            .collect();
        (x, pen)
    }
}

impl argmin::core::CostFunction for NmCost<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, z: &Vec<f64>) -> std::result::Result<f64, argmin::core::Error> {
        let (x, pen) = self.x_of(z);
        let c = match self.pb.residuals(&x) {
            Ok(r) => self.pb.objective_of(&r),
            Err(_) => 1e300,
        };
        self.pb.tick(c);
        Ok(c * (1.0 + pen) + pen)
    }
}

fn nelder_mead(pb: &Problem, x0: &[f64], max_iter: usize) -> Option<Start> {
    use argmin::core::{Executor, State};
    use argmin::solver::neldermead::NelderMead;
    let scale = pb.scales();
    let cost = NmCost {
        pb,
        lo: pb.lower(),
        hi: pb.upper(),
        scale: scale.clone(),
    };
    let z0: Vec<f64> = x0.iter().zip(&scale).map(|(x, s)| x / s).collect();
    // fminsearch's initial simplex: 5 % of each coordinate (0.00025 at 0),
    // here in units of the parameter's scale.
    let mut simplex = vec![z0.clone()];
    for i in 0..z0.len() {
        let mut z = z0.clone();
        z[i] += if z[i].abs() > 1e-12 {
            0.05 * z[i]
        } else {
            0.00025 + 0.02
        };
        simplex.push(z);
    }
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-12).ok()?;
    let res = Executor::new(cost, solver)
        .configure(|s| s.max_iters(max_iter as u64))
        .run()
        .ok()?;
    let st = res.state();
    let z = st.get_best_param()?.clone();
    let iters = st.get_iter() as usize;
    let (x, _) = NmCost {
        pb,
        lo: pb.lower(),
        hi: pb.upper(),
        scale,
    }
    .x_of(&z);
    let r = pb.residuals(&x).ok()?;
    Some(Start {
        x0: x0.to_vec(),
        objective: pb.objective_of(&r),
        x,
        iterations: iters,
        converged: iters < max_iter,
        reason: if iters < max_iter {
            "simplex collapsed".into()
        } else {
            format!("stopped after {max_iter} iterations")
        },
    })
}

/// The correlation matrix of a covariance (NaN where a variance is zero).
fn correlation(cov: &DMatrix<f64>) -> DMatrix<f64> {
    let p = cov.nrows();
    let mut corr = DMatrix::zeros(p, p);
    for i in 0..p {
        for k in 0..p {
            let d = (cov[(i, i)] * cov[(k, k)]).sqrt();
            corr[(i, k)] = if d > 0.0 { cov[(i, k)] / d } else { f64::NAN };
        }
    }
    corr
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_record_is_thinned_to_the_sample_limit() {
        let (kept, k) = thin((0..10_000_000).collect(), MAX_TRIAL_SAMPLES);
        assert_eq!(k, 100);
        assert_eq!(kept.len(), MAX_TRIAL_SAMPLES);
        assert_eq!(&kept[..3], &[0, 100, 200]);
        let (kept, k) = thin((0..500).collect(), MAX_TRIAL_SAMPLES);
        assert_eq!((kept.len(), k), (500, 1));
        let (kept, k) = thin((0..100_001).collect(), MAX_TRIAL_SAMPLES);
        assert_eq!(k, 2);
        assert!(kept.len() <= MAX_TRIAL_SAMPLES);
    }
}
