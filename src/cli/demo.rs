//! `msk demo`: the whole pipeline on the bundled elbow into a report folder.
//!
//! The demo is a list of steps ([`STEPS`]); each runs on a shared [`Ctx`],
//! writes what it produces (CSV, SVG, text) into the folder, and returns a
//! report section and a one-line summary for standard output. A failing
//! step does not stop the others: its error goes into its section, the
//! report is still written, and the demo then fails naming the step.

use crate::compile::session::Session;
use crate::compile::{Compiled, Options};
use crate::diag::{Diagnostic, Error, Result, render_all};
use crate::report::plot::{self, Panel, Series};
use crate::report::{Block, Report, Section};
use crate::sim::{self, Method};
use crate::sim::{GridRun, run_on_grid};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The subject the ODE and the simulations are shown for.
const SUBJECT: &str = "P2";
/// The thesis protocol (5.3): three postures, each with 0, 1 and 2 kg in the hand.
const EXPERIMENTS: [&str; 3] = ["exp1", "exp2", "exp3"];
const LOADS_KG: [u32; 3] = [0, 1, 2];
/// Tolerance of the simulations (Dopri5, atol = rtol / 100 as in `msk simulate`).
const RTOL: f64 = 1e-8;
/// Output interval: the thesis's 200 Hz motion capture.
const DT: f64 = 0.005;

/// What the steps share: the model, the output folder, and results of
/// earlier steps for later ones.
pub struct Ctx {
    /// The model file as found on disk.
    pub model_path: PathBuf,
    /// Its text, named `models/elbow.msk` in diagnostics, parsed once and
    /// each variant compiled once.
    pub session: Session,
    pub out: PathBuf,
    /// Every simulation of the protocol, in order (filled by `simulate`).
    pub runs: Vec<ProtocolRun>,
    /// Structural verdict per parameter for the whole protocol (filled by
    /// `ident`), for the fit step to show beside its practical ones
    /// (`demo_ident::side_by_side`).
    pub structural: Vec<(String, String)>,
}

/// One simulated trial of the protocol.
pub struct ProtocolRun {
    /// Experiment name in the model (`exp1_2kg`).
    pub name: String,
    /// Posture (`exp1`).
    pub experiment: String,
    pub load_kg: u32,
    /// The model as compiled for this experiment.
    pub compiled: Arc<Compiled>,
    /// Output names, in the order of the columns of `run.rows`.
    pub names: Vec<String>,
    pub run: GridRun,
    pub wall: Duration,
    /// CSV file, relative to the report folder.
    pub csv: String,
}

impl ProtocolRun {
    pub fn column(&self, name: &str) -> Result<Vec<f64>> {
        let i = self
            .names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| Error::msg(format!("{}: no output `{name}`", self.name)))?;
        Ok(self.run.rows.iter().map(|r| r[i]).collect())
    }
}

/// What a step hands back.
pub struct Outcome {
    pub section: Section,
    /// One line for standard output.
    pub summary: String,
    /// Set when the step failed after it had something to show.
    pub error: Option<Error>,
}

type StepFn = fn(&mut Ctx) -> Result<Outcome>;

/// The steps, in order: (name, section title, function).
const STEPS: &[(&str, &str, StepFn)] = &[
    ("check", "Check", check_step),
    ("ode", "The generated ODE", ode_step),
    (
        "simulate",
        "Simulation of the thesis protocol",
        simulate_step,
    ),
    (
        "fmu",
        "The model as an FMI 2.0 Co-Simulation FMU",
        super::demo_fmu::fmu_step,
    ),
    (
        "ident",
        "Structural identifiability of the thesis protocol",
        super::demo_ident::ident_step,
    ),
    ("fit", "Fit to example data", super::demo_fit::fit_step),
    (
        "diagnose",
        "What the data show that the model lacks",
        super::demo_fit::diagnose_step,
    ),
    (
        "mvc",
        "The active muscle: isometric MVC and FES (thesis chapters 6 and 7)",
        super::demo_mvc::mvc_step,
    ),
];

fn create_dir(p: &Path) -> Result<()> {
    std::fs::create_dir_all(p)
        .map_err(|e| Error::msg(format!("{}: cannot create folder: {e}", p.display())))
}

/// Marks a folder as a demo's, which a later demo may write over.
const MARKER: &str = ".msk-demo";

/// The demo writes only into a new or empty folder, or one an earlier demo
/// wrote (its marker file): never over files of the user's.
fn claim_folder(out: &Path) -> Result<()> {
    match std::fs::read_dir(out) {
        Ok(mut entries) => {
            if entries.next().is_some() && !out.join(MARKER).is_file() {
                return Err(Error::msg(format!(
                    "-o {}: the folder is not empty and was not written by `msk demo`; name a new or empty folder",
                    out.display()
                )));
            }
        }
        Err(_) if out.exists() => {
            return Err(Error::msg(format!(
                "-o {}: not a folder; name a new or empty folder",
                out.display()
            )));
        }
        Err(_) => {}
    }
    create_dir(out)?;
    crate::outfile::write(
        &out.join(MARKER),
        "written by `msk demo`: a later demo may replace this folder's files\n",
    )
}

pub fn run(out: &Path) -> Result<()> {
    claim_folder(out)?;
    let model_path = super::demo_files::write(&out.join("inputs"))?;
    let text = std::fs::read_to_string(&model_path)
        .map_err(|e| Error::msg(format!("{}: cannot read: {e}", model_path.display())))?;
    let session = Session::from_text(super::demo_files::MODEL, text)?;
    create_dir(&out.join("sim"))?;
    create_dir(&out.join("plots"))?;
    let mut cx = Ctx {
        model_path,
        session,
        out: out.to_path_buf(),
        runs: Vec::new(),
        structural: Vec::new(),
    };

    let mut report = Report {
        title: "msk demo: the two-muscle elbow".into(),
        intro: vec![Block::Text(format!(
            "Generated by `msk demo` (msk {}) from the bundled model `models/elbow.msk` (thesis 4.3 and 5.2; \
             docs/physics.md section 3). Each section below is one step of the pipeline; the files it wrote are \
             in this folder.",
            crate::VERSION
        ))],
        sections: Vec::new(),
    };
    let mut failed: Vec<&str> = Vec::new();
    let n = STEPS.len();
    for (i, &(name, title, step)) in STEPS.iter().enumerate() {
        let t0 = Instant::now();
        let result = step(&mut cx);
        let secs = t0.elapsed().as_secs_f64();
        match result {
            Ok(o) => {
                let mut section = o.section;
                section.title = title.to_string();
                match o.error {
                    None => println!("[{}/{n}] {name}: {} ({secs:.2} s)", i + 1, o.summary),
                    Some(e) => {
                        println!("[{}/{n}] {name}: FAILED: {}: {e}", i + 1, o.summary);
                        section
                            .text(format!("This step failed: {}", e.message()))
                            .code(e.render());
                        failed.push(name);
                    }
                }
                report.sections.push(section);
            }
            Err(e) => {
                println!("[{}/{n}] {name}: FAILED: {e}", i + 1);
                let mut section = Section::new(title);
                section
                    .text(format!("This step failed: {}", e.message()))
                    .code(e.render());
                report.sections.push(section);
                failed.push(name);
            }
        }
    }
    let (_md, html) = report.write(out)?;
    println!("report: {} (and index.md beside it)", html.display());
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Error::msg(format!(
            "demo: step(s) {} failed; the report at {} shows the errors",
            failed.join(", "),
            html.display()
        )))
    }
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// One subject compiled alone and with each experiment: its first error
/// and its warnings (each once).
struct Checked {
    name: String,
    error: Option<Error>,
    warnings: Vec<Diagnostic>,
}

/// Step 1: every subject against every experiment, as `msk check` does.
fn check_step(cx: &mut Ctx) -> Result<Outcome> {
    let first = cx.session.compile(&Options::default())?;
    let subjects = first.subjects.clone();
    let mut experiments: Vec<Option<String>> = vec![None];
    experiments.extend(first.experiments.iter().cloned().map(Some));
    let checked: Vec<Checked> = subjects
        .iter()
        .map(|s| check_subject(cx, s, &experiments))
        .collect();
    let common = common_warnings(&checked);
    let mut sec = Section::new("Check");
    sec.text(check_intro(cx, &first, subjects.len()));
    check_results(cx, &mut sec, &checked, &common);
    let summary = check_summary(&checked, &subjects, &common);
    // The section shows the errors; the step still fails.
    let error = checked.into_iter().find_map(|c| c.error);
    Ok(Outcome {
        section: sec,
        summary,
        error,
    })
}

fn check_subject(cx: &mut Ctx, s: &str, experiments: &[Option<String>]) -> Checked {
    let mut c = Checked {
        name: s.to_string(),
        error: None,
        warnings: Vec::new(),
    };
    for e in experiments {
        let opts = Options {
            subject: Some(s.to_string()),
            experiment: e.clone(),
            sets: vec![],
        };
        match cx.session.compile(&opts) {
            Ok(comp) => {
                for w in comp.warnings.iter().cloned() {
                    if !c.warnings.contains(&w) {
                        c.warnings.push(w);
                    }
                }
            }
            Err(mut err) => {
                if let Some(e) = e {
                    for d in err.diagnostics.iter_mut().filter(|d| d.is_error()) {
                        d.message.push_str(&format!(" (experiment {e})"));
                    }
                }
                c.error = Some(err);
                break;
            }
        }
    }
    c
}

/// Warnings that every subject has (they come from the experiments or the
/// shared structure): shown once, the rest per subject.
fn common_warnings(checked: &[Checked]) -> Vec<Diagnostic> {
    let ok: Vec<&Checked> = checked.iter().filter(|c| c.error.is_none()).collect();
    match ok.first() {
        Some(f) if ok.len() > 1 => f
            .warnings
            .iter()
            .filter(|w| ok.iter().all(|c| c.warnings.contains(w)))
            .cloned()
            .collect(),
        _ => Vec::new(),
    }
}

fn check_intro(cx: &Ctx, first: &Compiled, n_subjects: usize) -> String {
    let md = &first.model;
    let n_est = md
        .params
        .iter()
        .filter(|p| matches!(p.role, crate::ir::Role::Estimated { .. }))
        .count();
    format!(
        "`msk check models/elbow.msk`: model `{}` with {} and {}; {}, {}, {}, {} ({} to estimate) and {}. \
         Read from `{}`. Each subject was compiled alone and with each experiment, and checked for names, units and physical \
         sanity over the whole joint range.",
        md.name,
        plural(n_subjects, "subject", "subjects"),
        plural(first.experiments.len(), "experiment", "experiments"),
        plural(md.dynamics.dof, "coordinate", "coordinates"),
        plural(md.states.len(), "state", "states"),
        plural(md.inputs.len(), "input", "inputs"),
        plural(md.params.len(), "parameter", "parameters"),
        n_est,
        plural(md.switches.len(), "switch", "switches"),
        cx.model_path.display(),
    )
}

/// The table of subjects, then the shared warnings, then each subject's
/// error or own warnings.
fn check_results(cx: &Ctx, sec: &mut Section, checked: &[Checked], common: &[Diagnostic]) {
    let own = |c: &Checked| -> Vec<Diagnostic> {
        c.warnings
            .iter()
            .filter(|w| !common.contains(w))
            .cloned()
            .collect()
    };
    let rows = checked
        .iter()
        .map(|c| {
            let result = match &c.error {
                None => "ok".to_string(),
                Some(e) => format!("error: {}", e.message()),
            };
            let warnings = if c.error.is_some() {
                "-".to_string()
            } else {
                format!(
                    "{} ({} for {} only)",
                    c.warnings.len(),
                    own(c).len(),
                    c.name
                )
            };
            vec![c.name.clone(), result, warnings]
        })
        .collect();
    sec.table(
        vec!["Subject".into(), "Result".into(), "Warnings".into()],
        rows,
    );
    if !common.is_empty() {
        sec.text(format!(
            "Warnings that every subject shares ({}):",
            common.len()
        ));
        sec.code(render_all(Some(cx.session.source()), common));
    }
    for c in checked {
        if let Some(e) = &c.error {
            sec.text(format!("Subject {} does not compile:", c.name));
            sec.code(e.render());
            continue;
        }
        let own = own(c);
        if !own.is_empty() {
            sec.text(format!(
                "Warnings for subject {} only ({}):",
                c.name,
                own.len()
            ));
            sec.code(render_all(Some(cx.session.source()), &own));
        }
    }
}

fn check_summary(checked: &[Checked], subjects: &[String], common: &[Diagnostic]) -> String {
    let n_err = checked.iter().filter(|c| c.error.is_some()).count();
    let n_warn: usize = common.len()
        + checked
            .iter()
            .map(|c| c.warnings.iter().filter(|w| !common.contains(w)).count())
            .sum::<usize>();
    if n_err == 0 {
        return format!(
            "{} ok ({}), {}",
            plural(checked.len(), "subject", "subjects"),
            subjects.join(" "),
            plural(n_warn, "warning", "warnings")
        );
    }
    let bad: Vec<&str> = checked
        .iter()
        .filter(|c| c.error.is_some())
        .map(|c| c.name.as_str())
        .collect();
    format!(
        "{} of {} subjects fail to compile ({}), {}",
        n_err,
        checked.len(),
        bad.join(" "),
        plural(n_warn, "warning", "warnings")
    )
}

fn compile_for(cx: &Ctx, experiment: Option<&str>) -> Result<Arc<Compiled>> {
    cx.session.variant(Some(SUBJECT), experiment, &[])
}

/// Step 2: the state-space equations that the compiler generated.
fn ode_step(cx: &mut Ctx) -> Result<Outcome> {
    let c = compile_for(cx, None)?;
    let text = crate::ir::print::model_text(&c.model);
    let file = format!("ode-{SUBJECT}.txt");
    crate::report::write_file(&cx.out.join(&file), &text)?;
    let m = &c.model;
    let mut sec = Section::new("ODE");
    sec.text(format!(
        "`msk ode models/elbow.msk --subject {SUBJECT}`: the compiled state-space model x' = f(x, u, p) and its outputs, \
         with every discontinuity (soft joint limits, slack muscles) as an explicit switch; written to `{file}`."
    ));
    sec.code(text.clone());
    let summary = format!(
        "subject {SUBJECT}: {}, {}, {}, {} -> {file}",
        plural(m.states.len(), "state", "states"),
        plural(m.inputs.len(), "input", "inputs"),
        plural(m.switches.len(), "switch", "switches"),
        plural(text.lines().count(), "line", "lines")
    );
    Ok(Outcome {
        section: sec,
        summary,
        error: None,
    })
}

fn run_name(experiment: &str, load: u32) -> String {
    if load == 0 {
        experiment.to_string()
    } else {
        format!("{experiment}_{load}kg")
    }
}

fn param(c: &Compiled, name: &str) -> Option<f64> {
    c.model
        .params
        .iter()
        .find(|p| p.name == name)
        .map(|p| p.value)
}

fn fmt_deg(rad: f64) -> String {
    format!("{:.1}", rad.to_degrees())
}

/// Step 3: the free-fall trials of thesis 5.3 for one subject.
fn simulate_step(cx: &mut Ctx) -> Result<Outcome> {
    let mut sec = Section::new("Simulate");
    sec.text(format!(
        "`msk simulate` of the thesis protocol (5.3) for subject {SUBJECT}: the forearm is released from rest in \
         three postures (exp1: upper arm vertical, from 90 deg; exp2: upper arm horizontal, from 150 deg; exp3: \
         upper arm 45 deg forward, from 45 deg), each with 0, 1 and 2 kg in the hand, over the experiment's \
         duration. Dopri5 with rtol = {RTOL:e}, atol = {:e}, output every {} ms (200 Hz); one CSV per run in \
         `sim/` (time first, SI units: rad, rad/s, N).",
        RTOL * 1e-2,
        DT * 1e3
    ));
    let mut table = Vec::new();
    let mut warnings = Vec::new();
    let mut runs = Vec::new();
    for exp in EXPERIMENTS {
        for load in LOADS_KG {
            let pr = simulate_run(cx, exp, load)?;
            for w in &pr.run.warnings {
                warnings.push(format!("{}: {w}", pr.name));
            }
            table.push(run_row(&pr)?);
            runs.push(pr);
        }
    }
    for exp in EXPERIMENTS {
        angle_figure(cx, &mut sec, &runs, exp)?;
    }
    forces_figure(cx, &mut sec, &runs)?;
    sec.text(
        "What each run did: the posture and load the experiment set, the elbow angle at release, at the end \
         and its range, the integrator's accepted steps, right-hand-side evaluations and located events \
         (switches of limits and slack), and the wall time of the simulation (integration and sampling).",
    );
    sec.table(
        [
            "Run",
            "α (deg)",
            "load (kg)",
            "θ start (deg)",
            "θ end (deg)",
            "θ range (deg)",
            "steps",
            "RHS evals",
            "events",
            "wall (ms)",
            "CSV",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        table,
    );
    if warnings.is_empty() {
        sec.text("No run left the declared joint range.");
    } else {
        sec.text("Warnings from the simulations:");
        sec.list(warnings.clone());
    }
    if let Some(text) = past_extension(&runs)? {
        sec.text(text);
    }
    let total_ms: f64 = runs.iter().map(|r| r.wall.as_secs_f64() * 1e3).sum();
    let steps: u64 = runs.iter().map(|r| r.run.stats.steps).sum();
    let summary = format!(
        "{SUBJECT}: {} ({}), {steps} steps in {total_ms:.1} ms, {}, {} plots",
        plural(runs.len(), "run", "runs"),
        EXPERIMENTS.join(" "),
        plural(warnings.len(), "warning", "warnings"),
        EXPERIMENTS.len() + 1
    );
    cx.runs = runs;
    Ok(Outcome {
        section: sec,
        summary,
        error: None,
    })
}

/// One trial of the protocol simulated on the demo's grid, its CSV written.
fn simulate_run(cx: &Ctx, exp: &str, load: u32) -> Result<ProtocolRun> {
    let method = Method::Dopri5 {
        rtol: RTOL,
        atol: RTOL * 1e-2,
    };
    let name = run_name(exp, load);
    let c = compile_for(cx, Some(&name))?;
    let t_end = c.model.duration.unwrap_or(2.0);
    let mut names = c.model.outputs.clone();
    for need in ["theta", "biceps.force", "triceps.force"] {
        if !names.iter().any(|n| n == need) {
            names.push(need.to_string());
        }
    }
    let t0 = Instant::now();
    let run = run_on_grid(&c.model, method, t_end, DT, &names)?;
    let wall = t0.elapsed();
    let csv = format!("sim/{name}.csv");
    let path = cx.out.join(&csv);
    let mut f = crate::outfile::Pending::create(&path)?;
    sim::csv::write(&mut f, &names, &run.times, &run.rows)?;
    f.commit()?;
    Ok(ProtocolRun {
        name,
        experiment: exp.into(),
        load_kg: load,
        compiled: c,
        names,
        run,
        wall,
        csv,
    })
}

/// A run's row of the simulation table.
fn run_row(pr: &ProtocolRun) -> Result<Vec<String>> {
    let theta = pr.column("theta")?;
    let c = &pr.compiled;
    let alpha = param(c, "alpha").map(fmt_deg).unwrap_or_else(|| "-".into());
    let m_load = param(c, "m_load")
        .map(|v| format!("{v}"))
        .unwrap_or_else(|| "-".into());
    let (lo, hi) = theta
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &t| {
            (a.min(t), b.max(t))
        });
    let st = pr.run.stats;
    Ok(vec![
        format!("`{}`", pr.name),
        alpha,
        m_load,
        theta.first().copied().map(fmt_deg).unwrap_or_default(),
        theta.last().copied().map(fmt_deg).unwrap_or_default(),
        format!("{} .. {}", fmt_deg(lo), fmt_deg(hi)),
        st.steps.to_string(),
        st.rhs_evals.to_string(),
        st.events.to_string(),
        format!("{:.2}", pr.wall.as_secs_f64() * 1e3),
        format!("`{}`", pr.csv),
    ])
}

/// The elbow angle of one posture's runs against time, with the limits.
fn angle_figure(cx: &Ctx, sec: &mut Section, runs: &[ProtocolRun], exp: &str) -> Result<()> {
    let mine: Vec<&ProtocolRun> = runs.iter().filter(|r| r.experiment == exp).collect();
    let mut series = Vec::new();
    for r in &mine {
        let th = r.column("theta")?;
        series.push(Series {
            label: format!("{} kg", r.load_kg),
            points: r
                .run
                .times
                .iter()
                .zip(&th)
                .map(|(&t, &y)| (t, y.to_degrees()))
                .collect(),
        });
    }
    let first = mine
        .first()
        .ok_or_else(|| Error::msg(format!("{exp}: not simulated")))?;
    let start = first.column("theta")?.first().copied().unwrap_or(f64::NAN);
    let mut refs = vec![(180.0, "full extension".to_string())];
    for (p, what) in [
        ("th_ext", "soft extension limit"),
        ("th_flx", "soft flexion limit"),
    ] {
        if let Some(v) = param(&first.compiled, p) {
            refs.push((v.to_degrees(), format!("{what} ({p})")));
        }
    }
    let panel = Panel {
        title: format!(
            "{exp} ({SUBJECT}): released at θ = {:.0}°",
            start.to_degrees()
        ),
        x_label: "time (s)".into(),
        y_label: "elbow angle θ (deg)".into(),
        series,
        refs,
    };
    let file = format!("plots/{exp}_theta.svg");
    plot::write_svg(&cx.out.join(&file), &[panel])?;
    sec.figure(
        file,
        format!("{exp}: elbow angle against time with 0, 1 and 2 kg in the hand (180 deg = full extension)."),
    );
    Ok(())
}

/// The passive muscle forces of the exp3 runs.
fn forces_figure(cx: &Ctx, sec: &mut Section, runs: &[ProtocolRun]) -> Result<()> {
    let exp3: Vec<&ProtocolRun> = runs.iter().filter(|r| r.experiment == "exp3").collect();
    let mut panels = Vec::new();
    for (muscle, what) in [("biceps", "flexor"), ("triceps", "extensor")] {
        let mut series = Vec::new();
        for r in &exp3 {
            let f = r.column(&format!("{muscle}.force"))?;
            series.push(Series {
                label: format!("{} kg", r.load_kg),
                points: r.run.times.iter().zip(&f).map(|(&t, &y)| (t, y)).collect(),
            });
        }
        panels.push(Panel {
            title: format!("exp3 ({SUBJECT}): {muscle} ({what}) passive force"),
            x_label: "time (s)".into(),
            y_label: format!("{muscle} force (N)"),
            series,
            refs: Vec::new(),
        });
    }
    let file = "plots/exp3_forces.svg".to_string();
    plot::write_svg(&cx.out.join(&file), &panels)?;
    sec.figure(
        file,
        "exp3: passive tension of the biceps (top) and the triceps (bottom); zero while the muscle is slack.",
    );
    Ok(())
}

/// What swinging past full extension means for this model, when a run does.
fn past_extension(runs: &[ProtocolRun]) -> Result<Option<String>> {
    let mut over: Vec<(f64, &str)> = Vec::new();
    for r in runs {
        let max = r
            .column("theta")?
            .iter()
            .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        if max > std::f64::consts::PI + 1e-9 {
            over.push((max, &r.name));
        }
    }
    let Some(&(max, worst)) = over.iter().max_by(|a, b| a.0.total_cmp(&b.0)) else {
        return Ok(None);
    };
    let c = &runs[0].compiled;
    let lim = match (param(c, "th_ext"), param(c, "k_lim")) {
        (Some(th), Some(k)) => format!(
            " The soft extension limit starts at `th_ext` = {:.0} deg with `k_lim` = {} N m/rad (thesis Table 5.3), \
             far too weak to stop a loaded forearm: 30 deg into it, it resists with {:.3} N m.",
            th.to_degrees(),
            crate::ir::print::fmt_num(k),
            k * 30f64.to_radians()
        ),
        _ => String::new(),
    };
    Ok(Some(format!(
        "{} of {} runs swing past full extension (180 deg), up to {:.1} deg in `{worst}`.{lim} Beyond 180 deg \
         the model is outside the range its geometry was checked over (the triceps wraps an arc that is \
         empty at full extension), so these parts of the curves are not physiological.",
        over.len(),
        runs.len(),
        max.to_degrees()
    )))
}
