//! Structural identifiability in the Laplace domain (`msk ident`), as
//! thesis section 4.2.4 does by hand (Godfrey & DiStefano 1987), for any
//! model the language describes:
//!
//! 1. each experiment's model is linearised exactly at its operating point
//!    (`linearise`): the start state when it is an equilibrium for every
//!    parameter value, else the rest state, with the release from the
//!    start as an initial condition (the step in net moment of thesis 5.3);
//! 2. its transfer functions Y(s)/U(s) and initial-condition responses
//!    are computed exactly and normalised (`tf`);
//! 3. the coefficients of all experiments, stacked, give the verdicts
//!    (`verdict`), with the static balance at an observed rest angle and
//!    the bounds' signs as additional information;
//! 4. `report` prints it as text, Markdown or JSON.

mod exact;
pub mod field;
pub mod groebner;
#[cfg(test)]
mod linear;
pub mod linearise;
pub mod poly;
pub mod practical;
mod report;
mod rest;
pub mod tf;
pub mod verdict;

use crate::compile::Compiled;
use crate::compile::session::Session;
use crate::diag::{Error, Result};
use crate::ir::{Role, StateKind};
use crate::units::Dim;
use linearise::{LinOptions, Linear, Operating, Symbols};
use poly::{Names, RatFunc};
use std::path::Path;
use std::sync::Arc;
use tf::Tf;
use verdict::{Analysis, Problem};

/// The seed of the random points when none is given: verdicts are
/// reproducible run to run.
pub const DEFAULT_SEED: u64 = 0x6d73_6b5f_6964_656e;

/// What to analyse.
#[derive(Clone, Debug)]
pub struct Options {
    pub subject: Option<String>,
    /// Experiments analysed together (none: every experiment of the model,
    /// or the model itself when it has none).
    pub experiments: Vec<String>,
    /// Measured outputs (none: the model's kinematic outputs).
    pub outputs: Vec<String>,
    /// Known parameters to treat as unknown as well.
    pub estimate: Vec<String>,
    /// Observed rest coordinates, `NAME=VALUE` with a unit.
    pub rest: Vec<crate::syntax::Assignment>,
    /// `--set` overrides, as for `msk simulate`.
    pub sets: Vec<crate::syntax::Assignment>,
    pub seed: u64,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            subject: None,
            experiments: Vec::new(),
            outputs: Vec::new(),
            estimate: Vec::new(),
            rest: Vec::new(),
            sets: Vec::new(),
            seed: DEFAULT_SEED,
        }
    }
}

/// One experiment's linearisation and responses.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// The experiment's name (or the model's, without experiments).
    pub name: String,
    pub op: Operating,
    pub lin: Linear,
    pub tfs: Vec<Tf>,
    /// Display units of the states: (scale from SI, unit text).
    pub state_units: Vec<(f64, String)>,
    pub notes: Vec<String>,
}

/// An estimated parameter as declared.
#[derive(Clone, Debug)]
pub struct ParamInfo {
    pub name: String,
    pub unit: String,
    /// The unit's factor to SI (the bounds and nominal value are SI).
    pub scale: f64,
    pub lower: f64,
    pub upper: f64,
    pub nominal: f64,
    /// Declared known in the model, estimated for this analysis.
    pub made_unknown: bool,
}

/// The whole analysis.
#[derive(Clone, Debug)]
pub struct Report {
    pub model: String,
    pub title: String,
    pub subject: Option<String>,
    pub params: Vec<ParamInfo>,
    pub syms: Symbols,
    pub experiments: Vec<Experiment>,
    /// From the transfer functions of all experiments together.
    pub verdicts: Analysis,
    /// With the static balance at the observed rest states added.
    pub with_static: Option<Analysis>,
    /// Each experiment alone (when there are several).
    pub per_experiment: Vec<(String, Analysis)>,
    pub seed: u64,
    pub notes: Vec<String>,
    /// The same parameters fitted to measured trials (`--data`), if given.
    pub practical: Option<practical::Practical>,
}

impl Report {
    pub fn names(&self) -> Vec<String> {
        self.syms.all_names()
    }
    pub fn fmt(&self, f: &RatFunc) -> String {
        f.fmt(&Names(&self.names()))
    }
    pub fn text(&self) -> String {
        report::text(self)
    }
    pub fn markdown(&self) -> String {
        report::markdown(self)
    }
    pub fn json(&self) -> serde_json::Value {
        report::json(self)
    }
    /// The verdict of a parameter in the stacked analysis.
    pub fn verdict(&self, name: &str) -> Option<verdict::Verdict> {
        self.verdicts
            .params
            .iter()
            .find(|p| p.name == name)
            .map(|p| p.verdict)
    }
}

fn err(e: String) -> Error {
    Error::msg(format!("ident: {e}"))
}

/// Analyses a `.msk` file.
pub fn analyse_path(path: &Path, opts: &Options) -> Result<Report> {
    analyse(&Session::from_path(path)?, opts)
}

fn compile_one(session: &Session, opts: &Options, exp: Option<&str>) -> Result<Arc<Compiled>> {
    session.variant(opts.subject.as_deref(), exp, &opts.sets)
}

/// An observed rest value must name a coordinate, carry its dimension (a
/// bare number is SI, as for `--set`) and lie in its declared range.
fn rest_value_is_valid(
    m: &crate::ir::Model,
    name: &str,
    v: f64,
    unit: Option<&crate::units::Unit>,
) -> std::result::Result<(), String> {
    let coords: Vec<&str> = m
        .states
        .iter()
        .filter(|s| matches!(s.kind, StateKind::Position(_)))
        .map(|s| s.name.as_str())
        .collect();
    let i = m
        .state_index(name)
        .filter(|&i| matches!(m.states[i].kind, StateKind::Position(_)))
        .ok_or_else(|| {
            format!(
                "`{name}` is not a coordinate (coordinates: {})",
                coords.join(", ")
            )
        })?;
    let want = &m.states[i].unit;
    if let Some(u) = unit
        && !u.dim.compatible(want.dim)
    {
        return Err(format!(
            "`{}` is not a unit of `{name}` (it is in {})",
            u.text, want.text
        ));
    }
    if !v.is_finite() {
        return Err("the value is not finite".into());
    }
    if let Some(Some((lo, hi))) = m.ranges.get(i)
        && !(*lo..=*hi).contains(&v)
    {
        let shown = unit.unwrap_or(want);
        let show = |x: f64| crate::ir::print::fmt_sig(crate::units::from_si(x, shown));
        return Err(format!(
            "{} {} lies outside the range of `{name}`, {} .. {} {} (a bare number is in SI units)",
            show(v),
            shown.text,
            show(*lo),
            show(*hi),
            shown.text
        ));
    }
    Ok(())
}

/// Analyses the session's model (each experiment's variant compiled once).
pub fn analyse(session: &Session, opts: &Options) -> Result<Report> {
    let first = compile_one(session, opts, opts.experiments.first().map(String::as_str))?;
    let experiments = experiment_list(&first, opts, &session.source().name)?;
    // The session compiles each variant once: asking again is a lookup.
    let compiled = experiments
        .iter()
        .map(|e| compile_one(session, opts, e.as_deref()))
        .collect::<Result<Vec<_>>>()?;
    let m0 = &compiled[0].model;
    let params = unknowns(m0, opts, &session.source().name)?;
    let syms = Symbols {
        names: params.iter().map(|p| p.name.clone()).collect(),
        lower: params.iter().map(|p| p.lower).collect(),
        upper: params.iter().map(|p| p.upper).collect(),
        nominal: params.iter().map(|p| p.nominal).collect(),
    };
    let lin_opts = LinOptions {
        outputs: opts.outputs.clone(),
        rest: rest_values(m0, &opts.rest)?,
    };
    let mut exps = Vec::new();
    for (c, e) in compiled.iter().zip(&experiments) {
        let name = e.clone().unwrap_or_else(|| c.model.name.clone());
        exps.extend(linearised_entries(&c.model, &name, &syms, &lin_opts)?);
    }
    finish(
        m0.name.clone(),
        m0.title.clone(),
        m0.subject.clone(),
        params,
        syms,
        exps,
        opts.seed,
    )
}

/// The experiments to analyse: those asked for (each once, each in the
/// model), else every experiment of the model, else the model alone.
fn experiment_list(first: &Compiled, opts: &Options, source: &str) -> Result<Vec<Option<String>>> {
    let experiments: Vec<Option<String>> = if !opts.experiments.is_empty() {
        opts.experiments.iter().cloned().map(Some).collect()
    } else if first.experiments.is_empty() {
        vec![None]
    } else {
        first.experiments.iter().cloned().map(Some).collect()
    };
    for (i, e) in experiments.iter().enumerate() {
        if experiments[..i].contains(e) {
            return Err(Error::msg(format!(
                "ident: experiment `{}` is given twice; each experiment is analysed once",
                e.as_deref().unwrap_or("")
            )));
        }
    }
    for e in experiments.iter().flatten() {
        if !first.experiments.contains(e) {
            return Err(Error::msg(format!(
                "ident: no experiment `{e}` in {source} (experiments: {})",
                first.experiments.join(", ")
            )));
        }
    }
    Ok(experiments)
}

/// The symbols: estimated parameters and the known ones asked to be.
fn unknowns(m0: &crate::ir::Model, opts: &Options, source: &str) -> Result<Vec<ParamInfo>> {
    for name in &opts.estimate {
        if m0.param_index(name).is_none() {
            let known: Vec<&str> = m0
                .params
                .iter()
                .filter(|p| matches!(p.role, Role::Known))
                .map(|p| p.name.as_str())
                .collect();
            return Err(Error::msg(format!(
                "ident: --estimate {name}: no such parameter (known parameters: {})",
                known.join(", ")
            )));
        }
    }
    let info = |p: &crate::ir::Param, lower: f64, upper: f64, made_unknown: bool| ParamInfo {
        name: p.name.clone(),
        unit: p.unit.text.clone(),
        scale: p.unit.scale,
        lower,
        upper,
        nominal: p.value,
        made_unknown,
    };
    let params: Vec<ParamInfo> = m0
        .params
        .iter()
        .filter_map(|p| match &p.role {
            Role::Estimated { lower, upper, .. } => Some(info(p, *lower, *upper, false)),
            Role::Known if opts.estimate.contains(&p.name) => {
                Some(info(p, f64::NEG_INFINITY, f64::INFINITY, true))
            }
            Role::Known => None,
        })
        .collect();
    if params.is_empty() {
        return Err(Error::msg(format!(
            "ident: {source} has no parameter to estimate: declare one with `estimate NAME ...` or name known ones with --estimate"
        )));
    }
    Ok(params)
}

/// The `--rest NAME=VALUE` states, in SI units, each checked.
fn rest_values(
    m0: &crate::ir::Model,
    rest: &[crate::syntax::Assignment],
) -> Result<Vec<(String, f64)>> {
    rest.iter()
        .map(|r| {
            rest_value_is_valid(m0, &r.name, r.value, r.unit.as_ref())
                .map_err(|e| Error::msg(format!("ident: --rest {r}: {e}")))?;
            Ok((r.name.clone(), r.value))
        })
        .collect()
}

/// One experiment linearised: an entry per side of a switching surface
/// it visits, the static balance and readings with the first.
fn linearised_entries(
    m: &crate::ir::Model,
    name: &str,
    syms: &Symbols,
    lin_opts: &LinOptions,
) -> Result<Vec<Experiment>> {
    let sym_of_param: Vec<Option<usize>> = m
        .params
        .iter()
        .map(|p| syms.names.iter().position(|n| *n == p.name))
        .collect();
    let (op, lins) = linearise::linearise(m, syms, &sym_of_param, lin_opts)
        .map_err(|x| err(format!("{name}: {x}")))?;
    let state_units: Vec<(f64, String)> = m
        .states
        .iter()
        .map(|s| {
            if s.unit.dim == Dim::ANGLE {
                (180.0 / std::f64::consts::PI, "deg".to_string())
            } else if s.unit.dim == Dim::ANGULAR_VELOCITY {
                (180.0 / std::f64::consts::PI, "deg/s".to_string())
            } else {
                (1.0, s.unit.text.clone())
            }
        })
        .collect();
    Ok(lins
        .into_iter()
        .enumerate()
        .map(|(k, lin)| {
            let mut op = op.clone();
            if k > 0 {
                op.static_eqs.clear();
                op.static_readings.clear();
            }
            let tfs = tf::transfer_functions(&lin, syms.nv(), syms.s());
            Experiment {
                name: match &lin.side {
                    Some(side) => format!("{name} [{side}]"),
                    None => name.to_string(),
                },
                op,
                lin,
                tfs,
                state_units: state_units.clone(),
                notes: Vec::new(),
            }
        })
        .collect())
}

fn coefficient_rows(e: &Experiment, multi: bool) -> Vec<(String, RatFunc)> {
    let mut rows = Vec::new();
    for t in &e.tfs {
        let what = match &t.input {
            Some(u) => format!("{}/{}", t.output, u),
            None => format!("{} (release)", t.output),
        };
        for (name, _, c) in t.named_coefficients() {
            let label = if multi {
                format!("{}: {what} {name}", e.name)
            } else {
                format!("{what} {name}")
            };
            rows.push((label, c));
        }
    }
    // A delayed output's responses are H(s) e^(-sT): T is observed as a
    // coefficient of its own wherever the output responds at all.
    for (o, delay) in e.lin.output_names.iter().zip(&e.lin.delays) {
        let Some(delay) = delay else { continue };
        if e.tfs.iter().any(|t| t.output == *o && !t.is_zero()) {
            let label = format!("{o} delay");
            rows.push((
                if multi {
                    format!("{}: {label}", e.name)
                } else {
                    label
                },
                delay.clone(),
            ));
        }
    }
    rows
}

/// The static readings at rest: observed values, like the coefficients.
fn reading_rows(exps: &[Experiment]) -> Vec<(String, RatFunc)> {
    exps.iter()
        .flat_map(|e| {
            e.op.static_readings
                .iter()
                .map(move |(l, g)| (format!("{}: {l}", e.name), g.clone()))
        })
        .collect()
}

fn finish(
    model: String,
    title: String,
    subject: Option<String>,
    params: Vec<ParamInfo>,
    syms: Symbols,
    exps: Vec<Experiment>,
    seed: u64,
) -> Result<Report> {
    let multi = exps.len() > 1;
    let mut notes = Vec::new();
    let base = Problem {
        names: syms.names.clone(),
        lower: syms.lower.clone(),
        upper: syms.upper.clone(),
        coeffs: exps
            .iter()
            .flat_map(|e| coefficient_rows(e, multi))
            .collect(),
        constraints: Vec::new(),
        reference: params.iter().map(|p| p.made_unknown).collect(),
    };
    if exps.iter().all(|e| e.tfs.iter().all(|t| t.is_zero())) {
        notes.push(
            "no experiment excites the model (no input changes in time and every start is an equilibrium): nothing is observed".into(),
        );
    }
    // A switch on its surface makes the verdicts one-sided: say so up front.
    for e in exps.iter().filter(|e| e.lin.side.is_none()) {
        for w in e.op.switches.iter().filter(|w| w.boundary) {
            notes.push(format!(
                "{}: `{}` is on its switching surface at the operating point; the verdicts hold with it {} only",
                e.name,
                w.name,
                if w.on { "on" } else { "off" }
            ));
        }
    }
    let verdicts = verdict::analyse(&base, seed).map_err(err)?;
    let constraints: Vec<(String, RatFunc)> = exps
        .iter()
        .flat_map(|e| {
            e.op.static_eqs
                .iter()
                .map(move |(l, g)| (format!("{}: {l}", e.name), g.clone()))
        })
        .collect();
    let readings = reading_rows(&exps);
    let with_static = if constraints.is_empty() && readings.is_empty() {
        None
    } else {
        let mut coeffs = base.coeffs.clone();
        coeffs.extend(readings);
        let pb = Problem {
            constraints,
            coeffs,
            ..base.clone()
        };
        match verdict::analyse(&pb, seed) {
            Ok(a) => Some(a),
            Err(e) => {
                notes.push(format!("the static balance was not used: {e}"));
                None
            }
        }
    };
    let mut per_experiment = Vec::new();
    if multi {
        for e in &exps {
            let pb = Problem {
                coeffs: coefficient_rows(e, false),
                ..base.clone()
            };
            per_experiment.push((
                e.name.clone(),
                verdict::analyse_with(&pb, seed, false).map_err(err)?,
            ));
        }
    }
    Ok(Report {
        model,
        title,
        subject,
        params,
        syms,
        experiments: exps,
        verdicts,
        with_static,
        per_experiment,
        seed,
        notes,
        practical: None,
    })
}
