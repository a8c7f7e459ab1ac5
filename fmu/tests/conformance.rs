//! FMI 2.0 conformance of the bundled models' FMUs beyond the lifecycle:
//! the declared `initial` attributes against what the runtime does, start
//! values written back, directional derivatives in Initialization Mode,
//! refusals that leave the instance usable, a step that cannot reach its
//! end, a long step at rest, input signals that play until set, tunable
//! parameters that act, and the call log.

// SAFETY: these tests call the FMU's C functions directly, with instance
// pointers from the host and arrays of the stated lengths.
#![allow(unsafe_code)]

mod common;

use msk::eval::Evaluator;
use msk::fmi::host::{self, DISCARD, ERROR, Fmu, OK};
use msk::sim::{Inputs, Method, Stepper};

fn bundled(dir: &std::path::Path) -> Vec<(&'static str, Fmu)> {
    common::MODELS
        .iter()
        .map(|m| {
            let f = common::build(dir, m, None, None);
            (*m, Fmu::open(&f).expect("open fmu"))
        })
        .collect()
}

fn in_init(fmu: &Fmu) -> host::Instance {
    let i = fmu.instantiate("conformance").expect("instantiate");
    assert_eq!(i.setup_experiment(None, 0.0, None), OK);
    assert_eq!(i.enter_initialization_mode(), OK);
    i
}

fn declared(v: &host::Variable) -> f64 {
    v.start_real()
        .unwrap_or_else(|| panic!("`{}` has no start", v.name))
}

/// A value of `v` other than its start, inside its bounds.
fn moved(v: &host::Variable) -> f64 {
    let s = declared(v);
    let want = if s == 0.0 { 0.01 } else { s * 1.05 };
    match v.max {
        Some(hi) if want > hi => s - 0.05 * (s - v.min.unwrap_or(s - 1.0)).abs(),
        _ => want,
    }
}

fn outputs(fmu: &Fmu) -> Vec<u32> {
    fmu.md
        .variables
        .iter()
        .filter(|v| v.causality == "output" || v.causality == "local")
        .map(|v| v.vr)
        .collect()
}

/// Every output and local after each of `n` steps of 5 ms.
fn run(i: &host::Instance, vrs: &[u32], n: usize) -> Vec<Vec<f64>> {
    assert_eq!(i.exit_initialization_mode(), OK, "{}", i.last_message());
    let mut rows = vec![i.get_real(vrs).unwrap()];
    for k in 0..n {
        assert_eq!(
            i.do_step(k as f64 * 0.005, 0.005),
            OK,
            "{}",
            i.last_message()
        );
        rows.push(i.get_real(vrs).unwrap());
    }
    rows
}

#[test]
fn initial_attributes_are_what_the_runtime_does() {
    let dir = common::tempdir();
    for (model, fmu) in bundled(dir.path()) {
        let params: Vec<&host::Variable> = fmu
            .md
            .variables
            .iter()
            .filter(|v| v.causality == "parameter")
            .collect();
        for v in &fmu.md.variables {
            match (v.causality.as_str(), v.initial.as_deref()) {
                ("parameter", Some("exact")) => {}
                ("input", None) => assert!(v.start.is_some(), "{model}: input `{}`", v.name),
                ("output" | "local", Some("calculated")) => {
                    assert!(
                        v.start.is_none(),
                        "{model}: calculated `{}` has a start",
                        v.name
                    )
                }
                (c, i) => panic!("{model}: `{}` is {c} with initial {i:?}", v.name),
            }
        }
        // Exact: start values keep their declared values whatever the
        // parameters are set to, and states start there; parameters keep
        // theirs whatever the start values are.
        let (starts, plain): (Vec<&host::Variable>, Vec<&host::Variable>) = params
            .iter()
            .copied()
            .partition(|v| v.name.ends_with(".start"));
        for (moved_set, kept) in [(&plain, &starts), (&starts, &plain)] {
            let i = in_init(&fmu);
            for o in moved_set.iter() {
                let s = i.set_real(&[o.vr], &[moved(o)]);
                assert_eq!(
                    s,
                    OK,
                    "{model}: {} = {}: {}",
                    o.name,
                    moved(o),
                    i.last_message()
                );
            }
            for v in kept.iter() {
                let got = i.get_real(&[v.vr]).unwrap()[0];
                assert_eq!(
                    got.to_bits(),
                    declared(v).to_bits(),
                    "{model}: `{}`",
                    v.name
                );
            }
            assert_eq!(
                i.exit_initialization_mode(),
                OK,
                "{model}: {}",
                i.last_message()
            );
            for v in kept.iter() {
                if let Some(sv) = v
                    .name
                    .strip_suffix(".start")
                    .and_then(|n| fmu.md.variable(n))
                {
                    let x = i.get_real(&[sv.vr]).unwrap()[0];
                    assert_eq!(
                        x.to_bits(),
                        declared(v).to_bits(),
                        "{model}: `{}` starts at `{}`",
                        sv.name,
                        v.name
                    );
                }
            }
        }
    }
}

#[test]
fn declared_start_values_written_back_give_the_default_run_bitwise() {
    let dir = common::tempdir();
    for (model, fmu) in bundled(dir.path()) {
        let vrs = outputs(&fmu);
        let default = run(&in_init(&fmu), &vrs, 40);
        let i = in_init(&fmu);
        for v in fmu.md.variables.iter().filter(|v| v.start.is_some()) {
            assert_eq!(
                i.set_real(&[v.vr], &[declared(v)]),
                OK,
                "{model}: `{}`",
                v.name
            );
        }
        let written = run(&i, &vrs, 40);
        for (k, (a, b)) in default.iter().zip(&written).enumerate() {
            let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{model}: step {k}: {a:?} != {b:?}");
        }
    }
}

#[test]
fn initialization_derivatives_match_finite_differences() {
    let dir = common::tempdir();
    let mut fmus = bundled(dir.path());
    // With an experiment whose input signal reads parameters.
    fmus.push(("elbow.msk fes_p1", elbow(dir.path(), Some("fes_p1"))));
    for (model, fmu) in fmus {
        let md = &fmu.md;
        let initial: Vec<(u32, Vec<u32>)> = md
            .structure
            .iter()
            .filter(|(section, _, _)| section == "InitialUnknowns")
            .map(|(_, idx, deps)| {
                let deps = deps.clone().unwrap_or_default();
                (
                    md.variables[idx - 1].vr,
                    deps.iter().map(|d| md.variables[d - 1].vr).collect(),
                )
            })
            .collect();
        let unknown: Vec<u32> = initial.iter().map(|u| u.0).collect();
        let knowns: Vec<&host::Variable> = md
            .variables
            .iter()
            .filter(|v| v.causality == "parameter" || v.causality == "input")
            .collect();
        let i = in_init(&fmu);
        let mut checked = 0;
        for k in &knowns {
            let exact = i
                .directional_derivative(&unknown, &[k.vr], &[1.0])
                .unwrap_or_else(|s| {
                    panic!("{model}: d/d {}: status {s}: {}", k.name, i.last_message())
                });
            let v = declared(k);
            let h = 1e-5 * v.abs().max(1.0);
            let (a, b) = match (k.min, k.max) {
                (Some(lo), _) if v - h < lo => (v, v + h),
                (_, Some(hi)) if v + h > hi => (v - h, v),
                _ => (v - h, v + h),
            };
            assert_eq!(i.set_real(&[k.vr], &[a]), OK);
            let ya = i.get_real(&unknown).unwrap();
            assert_eq!(i.set_real(&[k.vr], &[b]), OK);
            let yb = i.get_real(&unknown).unwrap();
            assert_eq!(i.set_real(&[k.vr], &[v]), OK);
            for (r, (vr, deps)) in initial.iter().enumerate() {
                let fd = (yb[r] - ya[r]) / (b - a);
                let name = &md.variables[*vr as usize].name;
                assert!(
                    (exact[r] - fd).abs() <= 1e-5 * (1.0 + fd.abs()),
                    "{model}: d {name} / d {}: FMU {}, differences {fd}",
                    k.name,
                    exact[r]
                );
                if !deps.contains(&k.vr) {
                    assert_eq!(exact[r], 0.0, "{model}: {name} does not list {}", k.name);
                }
                checked += 1;
            }
        }
        assert!(checked > 0, "{model}: no derivative checked");
    }
}

fn elbow(dir: &std::path::Path, experiment: Option<&str>) -> Fmu {
    let subject = experiment.map(|_| "P1");
    Fmu::open(&common::build(dir, "elbow.msk", subject, experiment)).expect("elbow fmu")
}

#[test]
fn refused_calls_change_nothing_and_the_instance_goes_on() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path(), None);
    let vrs = outputs(&fmu);
    let [f1, k_m1, theta] = ["F_ce1", "k_m1", "theta"].map(|n| fmu.vr(n).unwrap());
    let bad_vr = fmu.md.variables.len() as u32 + 7;
    let clean = in_init(&fmu);
    assert_eq!(clean.set_real(&[f1], &[10.0]), OK);
    let reference = run(&clean, &vrs, 40);

    let i = in_init(&fmu);
    assert_eq!(i.set_real(&[f1], &[10.0]), OK);
    // Out of range: fmi2Discard; a wrong reference: fmi2Error; all or nothing.
    for (vr, v, want) in [
        (f1, -0.01, DISCARD),
        (f1, f64::NAN, DISCARD),
        (k_m1, 5000.0, DISCARD),
        (bad_vr, 1.0, ERROR),
        (theta, 1.0, ERROR),
    ] {
        assert_eq!(
            i.set_real(&[f1, vr], &[3.0, v]),
            want,
            "{}",
            i.last_message()
        );
        assert_eq!(i.get_real(&[f1]).unwrap(), [10.0], "nothing changed");
    }
    assert!(
        i.last_message().contains("theta.start"),
        "{}",
        i.last_message()
    );
    assert_eq!(i.get_real(&[bad_vr]).err(), Some(ERROR));
    let mut rows = run(&i, &vrs, 20);
    assert_eq!(i.set_real(&[f1], &[-1.0]), DISCARD);
    assert_eq!(i.do_step(0.5, 0.0), ERROR, "a zero step is refused");
    for k in 20..40 {
        assert_eq!(
            i.do_step(k as f64 * 0.005, 0.005),
            OK,
            "{}",
            i.last_message()
        );
        rows.push(i.get_real(&vrs).unwrap());
    }
    assert_eq!(rows, reference, "the refusals changed the run");
}

#[test]
fn a_step_that_cannot_finish_is_discarded_at_the_last_successful_time() {
    let dir = common::tempdir();
    let fmu = Fmu::open(&common::build(dir.path(), "pendulum.msk", None, None)).unwrap();
    let [inertia, theta] = ["I_pivot", "theta"].map(|n| fmu.vr(n).unwrap());
    let i = in_init(&fmu);
    assert_eq!(i.exit_initialization_mode(), OK);
    for k in 0..10 {
        assert_eq!(i.do_step(k as f64 * 0.05, 0.05), OK);
    }
    let before = i.get_real(&[theta]).unwrap();
    assert_eq!(i.set_real(&[inertia], &[0.0]), OK, "tunable");
    assert_eq!(i.do_step(0.5, 0.05), DISCARD, "{}", i.last_message());
    assert!(
        i.last_message().contains("singular"),
        "{}",
        i.last_message()
    );
    let mut t = f64::NAN;
    let mut terminated = 0;
    unsafe {
        assert_eq!((fmu.api.get_real_status)(i.c, 2, &mut t), OK);
        assert_eq!((fmu.api.get_boolean_status)(i.c, 3, &mut terminated), OK);
    }
    assert_eq!(t, 0.5, "fmi2LastSuccessfulTime");
    assert_eq!(terminated, 1, "fmi2Terminated after fmi2Discard");
    assert_eq!(
        i.get_real(&[theta]).unwrap(),
        before,
        "values at the last successful time"
    );
    assert_eq!(i.do_step(0.5, 0.05), ERROR, "no step after a failed one");
    assert_eq!(i.terminate(), OK);
}

#[test]
fn a_long_step_at_rest_completes() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path(), None);
    let i = in_init(&fmu);
    assert_eq!(i.exit_initialization_mode(), OK);
    assert_eq!(i.do_step(0.0, 950.0), OK, "{}", i.last_message());
    let theta_dot = i.get_real(&[fmu.vr("theta_dot").unwrap()]).unwrap()[0];
    assert!(
        theta_dot.abs() < 1e-6,
        "at rest after 950 s: {theta_dot} rad/s"
    );
    // The simulator itself, as `msk simulate` runs it.
    let c = common::compile("elbow.msk", None, None);
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, Method::default()).unwrap();
    st.keep_solution(false);
    st.advance_to(950.0)
        .unwrap_or_else(|e| panic!("{}", e.render()));
}

/// theta of the FMU's default run against the simulator with the
/// experiment's signals, every 5 ms over 1 s.
fn worst_against_simulator(
    fmu: &Fmu,
    model: &str,
    subject: Option<&str>,
    experiment: &str,
    sets: &[(&str, f64)],
) -> f64 {
    let i = in_init(fmu);
    for (n, v) in sets {
        assert_eq!(i.set_real(&[fmu.vr(n).unwrap()], &[*v]), OK);
    }
    let state = fmu
        .md
        .variables
        .iter()
        .find(|v| v.causality == "output")
        .unwrap();
    let rows = run(&i, &[state.vr], 200);
    let mut c = common::compile(model, subject, Some(experiment));
    for (n, v) in sets {
        let k = c.model.params.iter().position(|p| p.name == *n).unwrap();
        c.model.params[k].value = *v;
    }
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, Method::default()).unwrap();
    let times = msk::sim::grid(0.0, 1.0, 0.005);
    st.advance_to(1.0).unwrap();
    let sim = st
        .solution()
        .sample(&times, std::slice::from_ref(&state.name))
        .unwrap();
    rows.iter()
        .zip(&sim)
        .map(|(a, b)| (a[0] - b[0]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn experiment_input_signals_play_until_the_host_sets_them() {
    let dir = common::tempdir();
    let c = common::compile("hill_modified.msk", None, Some("step"));
    let out = dir.path().join("step.fmu");
    msk::fmi::package::build(&c.model, &common::runtime(), &out).unwrap();
    let fmu = Fmu::open(&out).unwrap();
    let worst = worst_against_simulator(&fmu, "hill_modified.msk", None, "step", &[]);
    assert!(
        worst < 1e-6,
        "FMU vs simulator with the 5 N step: {worst} m"
    );
    let u = fmu.md.variable("u").unwrap();
    assert!(u.start.is_some());
    // Set by the host: held from then on, the signal no longer plays.
    let i = in_init(&fmu);
    assert_eq!(i.set_real(&[u.vr], &[0.0]), OK);
    let held = run(&i, &[fmu.vr("x").unwrap()], 200);
    let free = run(&in_init(&fmu), &[fmu.vr("x").unwrap()], 200);
    let x0 = held[0][0];
    assert!(
        held.iter().all(|r| (r[0] - x0).abs() < 1e-9),
        "u = 0 held: the mass stays"
    );
    assert!((free[200][0] - x0).abs() > 1e-3, "the step moves the mass");
}

#[test]
fn fes_parameters_act_through_the_input_signal() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path(), Some("fes_p1"));
    for name in ["F_fes", "fes_scale"] {
        let v = fmu.md.variable(name).unwrap();
        assert_eq!(v.variability, "tunable", "{name}");
    }
    let worst = worst_against_simulator(
        &fmu,
        "elbow.msk",
        Some("P1"),
        "fes_p1",
        &[("fes_scale", 0.5)],
    );
    assert!(
        worst < 1e-6,
        "fes_scale = 0.5: FMU vs simulator {worst} rad"
    );
    // Tuned while stepping, it changes what follows.
    let theta = fmu.vr("theta").unwrap();
    let a = in_init(&fmu);
    let b = in_init(&fmu);
    let ra = run(&a, &[theta], 100);
    let rb = run(&b, &[theta], 100);
    assert_eq!(ra, rb);
    assert_eq!(b.set_real(&[fmu.vr("F_fes").unwrap()], &[50.0]), OK);
    for x in [&a, &b] {
        for k in 100..200 {
            assert_eq!(x.do_step(k as f64 * 0.005, 0.005), OK);
        }
    }
    let (ta, tb) = (
        a.get_real(&[theta]).unwrap()[0],
        b.get_real(&[theta]).unwrap()[0],
    );
    assert!((ta - tb).abs() > 1e-3, "F_fes tuned at 0.5 s: {ta} vs {tb}");
}

#[test]
fn the_call_log_gives_each_call_its_status() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path(), None);
    let i = fmu.instantiate("log").unwrap();
    let cats = [c"logCalls".as_ptr()];
    assert_eq!(
        unsafe { (fmu.api.set_debug_logging)(i.c, 1, 1, cats.as_ptr()) },
        OK
    );
    assert_eq!(i.do_step(0.0, 0.1), ERROR);
    assert_eq!(i.setup_experiment(None, 0.0, None), OK);
    let calls: Vec<String> = i
        .messages()
        .into_iter()
        .filter(|m| m.1 == "logCalls")
        .map(|m| m.2)
        .collect();
    assert_eq!(
        calls,
        [
            "fmi2SetDebugLogging -> fmi2OK",
            "fmi2DoStep -> fmi2Error",
            "fmi2SetupExperiment -> fmi2OK"
        ]
    );
    for (_, _, text) in i.messages() {
        assert!(
            !text.contains("--"),
            "a command-line flag in an FMU message: {text}"
        );
    }
}
