//! The FMU runtime through its C ABI, driven by msk's Rust host: lifecycle,
//! every misuse, the known pitfalls of real clients, FMU state, directional
//! derivatives, tunable parameters and independent instances in threads.

// SAFETY: these tests call the FMU's C functions directly, with instance
// pointers from the host and arrays of the stated lengths.
#![allow(unsafe_code)]

mod common;

use msk::eval::Evaluator;
use msk::fmi::host::{self, DISCARD, ERROR, Fmu, OK};
use msk::sim::{Inputs, Method, Stepper};
use std::ffi::{CString, c_void};
use std::path::Path;

fn elbow(dir: &Path) -> Fmu {
    Fmu::open(&common::build(dir, "elbow.msk", None, None)).expect("open elbow fmu")
}

fn vrs(fmu: &Fmu, names: &[&str]) -> Vec<u32> {
    names.iter().map(|n| fmu.vr(n).expect("variable")).collect()
}

/// Instantiated, initialised, ready to step.
fn started(fmu: &Fmu, tol: Option<f64>, stop: Option<f64>) -> host::Instance {
    let i = fmu.instantiate("test").expect("instantiate");
    assert_eq!(i.setup_experiment(tol, 0.0, stop), OK);
    assert_eq!(i.enter_initialization_mode(), OK);
    assert_eq!(i.exit_initialization_mode(), OK, "{}", i.last_message());
    i
}

#[test]
fn archive_layout_and_all_34_exports() {
    let dir = common::tempdir();
    let path = common::build(dir.path(), "elbow.msk", None, None);
    let f = std::fs::File::open(&path).unwrap();
    let mut z = zip::ZipArchive::new(f).unwrap();
    let names: Vec<String> = z.file_names().map(String::from).collect();
    for want in [
        "modelDescription.xml",
        "binaries/linux64/elbow.so",
        "resources/model.json",
        "documentation/index.html",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "{want} missing from {names:?}"
        );
    }
    // No cargo `lib` prefix: clients load <modelIdentifier>.so.
    assert!(
        !names
            .iter()
            .any(|n| n.contains("libmsk_fmu") || n.contains("binaries/linux64/lib")),
        "{names:?}"
    );
    let mut doc = String::new();
    std::io::Read::read_to_string(
        &mut z.by_name("documentation/index.html").unwrap(),
        &mut doc,
    )
    .unwrap();
    assert!(
        doc.contains("biceps.force") && doc.contains("N.m/rad") && doc.contains("Equations"),
        "documentation lacks variables or equations"
    );
    let fmu = Fmu::open(&path).expect("the host resolves every function");
    // The same list the runtime declares, each resolved by name.
    let lib = unsafe { libloading::Library::new(&fmu.library_path) }.unwrap();
    for name in msk_fmu::EXPORTS {
        let sym: Result<libloading::Symbol<'_, *const c_void>, _> =
            unsafe { lib.get(format!("{name}\0").as_bytes()) };
        assert!(sym.is_ok(), "{name} is not exported");
    }
    assert_eq!(msk_fmu::EXPORTS.len(), 34);
    assert_eq!(fmu.md.model_identifier.as_deref(), Some("elbow"));
    let v = unsafe { std::ffi::CStr::from_ptr((fmu.api.get_version)()) };
    assert_eq!(v.to_str().unwrap(), "2.0");
    let p = unsafe { std::ffi::CStr::from_ptr((fmu.api.get_types_platform)()) };
    assert_eq!(p.to_str().unwrap(), "default");
}

#[test]
fn internal_defaults_equal_the_xml_start_values() {
    let dir = common::tempdir();
    for model in common::MODELS {
        let fmu = Fmu::open(&common::build(dir.path(), model, None, None)).unwrap();
        let i = fmu.instantiate("defaults").unwrap();
        assert_eq!(i.setup_experiment(None, 0.0, None), OK);
        assert_eq!(i.enter_initialization_mode(), OK);
        let mut n = 0;
        for v in &fmu.md.variables {
            if let Some(start) = v.start_real() {
                let got = i
                    .get_real(&[v.vr])
                    .unwrap_or_else(|s| panic!("{model}: GetReal({}) = {s}", v.name));
                assert_eq!(
                    got[0], start,
                    "{model}: `{}` internal default {} but XML start {start}",
                    v.name, got[0]
                );
                n += 1;
            }
        }
        assert!(n > 3, "{model}: only {n} start values");
    }
}

#[test]
fn subject_p1_reports_p1_start_values() {
    let dir = common::tempdir();
    let fmu = Fmu::open(&common::build(dir.path(), "elbow.msk", Some("P1"), None)).unwrap();
    let i = fmu.instantiate("p1").unwrap();
    assert_eq!(i.setup_experiment(None, 0.0, None), OK);
    assert_eq!(i.enter_initialization_mode(), OK);
    for (name, want) in [
        ("m_arm", 0.92),
        ("k_m1", 207.0),
        ("b_m2", 1.99),
        ("d12", 0.269),
    ] {
        let v = fmu.md.variable(name).unwrap();
        assert!(
            (v.start_real().unwrap() - want).abs() < 1e-12,
            "XML start of {name}"
        );
        let got = i.get_real(&[v.vr]).unwrap()[0];
        assert!((got - want).abs() < 1e-12, "{name} = {got}, P1 has {want}");
    }
    let p2 = Fmu::open(&common::build(dir.path(), "elbow.msk", Some("P2"), None)).unwrap();
    assert_eq!(p2.md.variable("m_arm").unwrap().start_real(), Some(1.28));
    assert_ne!(fmu.md.guid, p2.md.guid, "P1 and P2 share a GUID");
}

#[test]
fn guid_is_stable_and_follows_the_model() {
    let a = common::compile("elbow.msk", None, None).model;
    let b = common::compile("elbow.msk", None, None).model;
    let s = msk::fmi::Settings::for_model(&a);
    assert_eq!(msk::fmi::guid(&a, &s), msk::fmi::guid(&b, &s));
    let text = std::fs::read_to_string(common::root().join("models/elbow.msk")).unwrap();
    let changed = text.replace("param th_ext = 150 deg", "param th_ext = 151 deg");
    assert_ne!(text, changed);
    let c = msk::compile::compile(
        &msk::diag::Source::new("elbow.msk", changed),
        &msk::compile::Options::default(),
    )
    .unwrap()
    .model;
    assert_ne!(
        msk::fmi::guid(&a, &s),
        msk::fmi::guid(&c, &msk::fmi::Settings::for_model(&c))
    );
    let e = common::compile("elbow.msk", None, Some("exp2")).model;
    assert_ne!(
        msk::fmi::guid(&a, &s),
        msk::fmi::guid(&e, &msk::fmi::Settings::for_model(&e))
    );
    // A master passing another GUID is refused.
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let err = fmu
        .instantiate_with(
            "x",
            "{00000000-0000-0000-0000-000000000000}",
            &fmu.resource_uri(),
        )
        .err()
        .expect("refused");
    assert!(err.render().contains("GUID"), "{}", err.render());
}

#[test]
fn model_structure_is_1_based_and_consistent() {
    let dir = common::tempdir();
    for model in common::MODELS {
        let fmu = Fmu::open(&common::build(dir.path(), model, None, None)).unwrap();
        let md = &fmu.md;
        let n = md.variables.len();
        for (k, v) in md.variables.iter().enumerate() {
            assert_eq!(v.vr as usize, k, "value references are positions");
            if let Some(d) = v.derivative {
                assert!(
                    d >= 1 && d <= n && md.variables[d - 1].name != v.name,
                    "{model}: derivative index {d} of {}",
                    v.name
                );
            }
        }
        let outputs: Vec<usize> = md
            .structure
            .iter()
            .filter(|s| s.0 == "Outputs")
            .map(|s| s.1)
            .collect();
        let want: Vec<usize> = md
            .variables
            .iter()
            .enumerate()
            .filter(|(_, v)| v.causality == "output")
            .map(|(k, _)| k + 1)
            .collect();
        assert_eq!(
            outputs, want,
            "{model}: Outputs must list every output by its 1-based index"
        );
        let derivs: Vec<usize> = md
            .structure
            .iter()
            .filter(|s| s.0 == "Derivatives")
            .map(|s| s.1)
            .collect();
        assert!(!derivs.is_empty());
        for d in &derivs {
            assert!(
                md.variables[d - 1].derivative.is_some(),
                "{model}: Derivatives lists {d}, not a derivative"
            );
        }
        let init: Vec<usize> = md
            .structure
            .iter()
            .filter(|s| s.0 == "InitialUnknowns")
            .map(|s| s.1)
            .collect();
        assert!(
            init.windows(2).all(|w| w[0] < w[1]),
            "{model}: InitialUnknowns not sorted"
        );
        for (_, idx, deps) in &md.structure {
            assert!(*idx >= 1 && *idx <= n);
            for d in deps.as_ref().expect("dependencies given") {
                assert!(*d >= 1 && *d <= n, "{model}: dependency {d} out of range");
            }
        }
    }
    // The elbow's theta_dot derivative depends on both states and both inputs.
    let fmu = elbow(dir.path());
    let idx = |name: &str| {
        fmu.md
            .variables
            .iter()
            .position(|v| v.name == name)
            .unwrap()
            + 1
    };
    let dd = fmu
        .md
        .structure
        .iter()
        .find(|s| s.0 == "Derivatives" && s.1 == idx("der(theta_dot)"))
        .unwrap();
    let mut want = vec![idx("theta"), idx("theta_dot"), idx("F_ce1"), idx("F_ce2")];
    want.sort();
    assert_eq!(dd.2.as_ref().unwrap(), &want);
    let dtheta = fmu
        .md
        .structure
        .iter()
        .find(|s| s.0 == "Derivatives" && s.1 == idx("der(theta)"))
        .unwrap();
    assert_eq!(dtheta.2.as_ref().unwrap(), &vec![idx("theta_dot")]);
}

/// The input F_ce1 of step k on a 1 ms grid.
fn f_ce1(k: usize) -> f64 {
    let t = k as f64 * 1e-3;
    if t < 0.2 {
        0.0
    } else {
        40.0 * (1.0 + (7.0 * t).sin())
    }
}

#[test]
fn steps_equal_the_stepper_and_msk_simulate() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let i = started(&fmu, None, Some(2.0));
    let out = vrs(&fmu, &["theta", "theta_dot", "biceps.force"]);
    let u = vrs(&fmu, &["F_ce1"]);
    let c = common::compile("elbow.msk", None, None);
    let ev = Evaluator::new(c.model.clone());
    let method = Method::Dopri5 {
        rtol: 1e-8,
        atol: 1e-10,
    };
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Held(vec![0.0, 0.0]), method).unwrap();
    let theta = c
        .model
        .quantities
        .iter()
        .position(|q| q.name == "theta")
        .unwrap();
    let mut q = vec![0.0; ev.n_quantity_roots()];
    let mut ws = ev.workspace();
    let mut worst: f64 = 0.0;
    for k in 0..1000 {
        let t = k as f64 * 1e-3;
        assert_eq!(i.set_real(&u, &[f_ce1(k)]), OK);
        assert_eq!(i.do_step(t, 1e-3), OK, "{}", i.last_message());
        st.set_inputs(Inputs::Held(vec![f_ce1(k), 0.0]));
        st.advance_to(t + 1e-3).unwrap();
        let y = i.get_real(&out).unwrap();
        let m = st.modes();
        ev.quantities(
            &mut ws,
            st.time(),
            st.state(),
            &[f_ce1(k), 0.0],
            &m.switches,
            &mut q,
        );
        worst = worst
            .max((y[0] - st.state()[0]).abs())
            .max((y[1] - st.state()[1]).abs())
            .max((y[0] - q[theta]).abs());
    }
    assert!(worst <= 1e-12, "FMU and Stepper differ by {worst}");

    // Free swing: the FMU at 5 ms steps against `msk simulate` (one integration).
    let j = started(&fmu, None, None);
    let run = msk::sim::run_on_grid(&c.model, method, 2.0, 0.005, &["theta".to_string()]).unwrap();
    let mut worst: f64 = 0.0;
    for (k, w) in run.times.windows(2).enumerate() {
        assert_eq!(j.do_step(w[0], w[1] - w[0]), OK);
        let y = j.get_real(&out[..1]).unwrap()[0];
        worst = worst.max((y - run.rows[k + 1][0]).abs());
    }
    assert!(worst < 1e-6, "FMU vs msk simulate: {worst} rad");
}

#[test]
fn at_equal_tight_tolerances_the_fmu_equals_msk_simulate_to_1e9() {
    // The FMU restarts its integration at every communication point and
    // `msk simulate` integrates once; with the same integrator and event
    // location, they agree to the tolerance.
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let tol = 1e-12;
    let j = started(&fmu, Some(tol), Some(2.0));
    let out = vrs(&fmu, &["theta"]);
    let c = common::compile("elbow.msk", None, None);
    let method = Method::Dopri5 {
        rtol: tol,
        atol: tol * 1e-2,
    };
    let run = msk::sim::run_on_grid(&c.model, method, 2.0, 0.005, &["theta".to_string()]).unwrap();
    let mut worst: f64 = 0.0;
    for (k, w) in run.times.windows(2).enumerate() {
        assert_eq!(j.do_step(w[0], w[1] - w[0]), OK);
        let y = j.get_real(&out).unwrap()[0];
        worst = worst.max((y - run.rows[k + 1][0]).abs());
    }
    assert!(
        worst < 1e-9,
        "FMU vs msk simulate at rtol {tol}: {worst} rad"
    );
}

#[test]
fn variable_steps_with_jitter_and_a_master_tolerance() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let theta = vrs(&fmu, &["theta"]);
    let c = common::compile("elbow.msk", None, None);
    let ev = Evaluator::new(c.model.clone());
    for tol in [1e-6, 1e-10] {
        let i = started(&fmu, Some(tol), Some(1.5));
        let mut t = 0.0f64;
        let sizes: [f64; 6] = [1e-3, 0.0137, 0.05, 2e-4, 0.1, 0.0333];
        let mut k = 0;
        while t < 1.5 - 1e-12 {
            let h = sizes[k % sizes.len()].min(1.5 - t);
            // Jitter in the last bits, as masters that accumulate time do.
            let tc = if k % 2 == 0 {
                t * (1.0 + 2.0 * f64::EPSILON)
            } else {
                t
            };
            assert_eq!(
                i.do_step(tc, h),
                OK,
                "step {k} at {tc}: {}",
                i.last_message()
            );
            t = tc + h;
            k += 1;
        }
        let y = i.get_real(&theta).unwrap()[0];
        let mut st = Stepper::new(
            &ev,
            None,
            0.0,
            None,
            Inputs::Held(vec![0.0, 0.0]),
            Method::Dopri5 {
                rtol: tol,
                atol: tol * 1e-2,
            },
        )
        .unwrap();
        st.advance_to(t).unwrap();
        let err = (y - st.state()[0]).abs();
        assert!(
            err < 200.0 * tol,
            "tolerance {tol}: variable steps differ from one integration by {err}"
        );
        // Stepping past the stop time is refused.
        assert_eq!(i.do_step(t, 0.1), ERROR);
        assert!(
            i.last_message().contains("stopTime"),
            "{}",
            i.last_message()
        );
    }
    assert_eq!(
        fmu.md.step_size,
        Some(0.005),
        "fmpy derives its output interval from DefaultExperiment@stepSize"
    );
    assert_eq!(fmu.md.stop_time, Some(10.0));
    assert_eq!(fmu.md.tolerance, Some(1e-8));
}

#[test]
fn every_misuse_returns_error_with_a_message() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let api = &fmu.api;
    let mut statuses = Vec::new();
    let theta = fmu.vr("theta").unwrap();
    let f1 = fmu.vr("F_ce1").unwrap();
    let k_m1 = fmu.vr("k_m1").unwrap();
    let start = fmu.vr("theta.start").unwrap();
    let bad_vr = fmu.md.variables.len() as u32 + 7;
    let expect_error =
        |i: &host::Instance, s: i32, what: &str, text: &str, statuses: &mut Vec<i32>| {
            statuses.push(s);
            assert_eq!(s, ERROR, "{what} returned {s}");
            let m = i.last_message();
            assert!(m.contains(text), "{what}: message `{m}` lacks `{text}`");
            assert_eq!(i.reset(), OK, "reset after {what}");
        };
    let i = fmu.instantiate("misuse").unwrap();
    // Wrong state.
    expect_error(
        &i,
        i.do_step(0.0, 0.1),
        "DoStep before initialization",
        "not allowed in state Instantiated",
        &mut statuses,
    );
    expect_error(
        &i,
        i.exit_initialization_mode(),
        "ExitInitializationMode first",
        "not allowed",
        &mut statuses,
    );
    expect_error(
        &i,
        i.get_real(&[theta]).err().unwrap_or(OK),
        "GetReal when instantiated",
        "not allowed",
        &mut statuses,
    );
    expect_error(
        &i,
        i.terminate(),
        "Terminate when instantiated",
        "not allowed",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    expect_error(
        &i,
        i.enter_initialization_mode(),
        "EnterInitializationMode twice",
        "not allowed",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    expect_error(
        &i,
        i.setup_experiment(None, 0.0, None),
        "SetupExperiment in initialization mode",
        "not allowed",
        &mut statuses,
    );
    // Values outside their range or domain: fmi2Discard.
    assert_eq!(i.enter_initialization_mode(), OK);
    for (vr, v, what, text) in [
        (f1, f64::NAN, "NaN input", "finite"),
        (f1, f64::INFINITY, "infinite input", "finite"),
        (k_m1, f64::NEG_INFINITY, "infinite parameter", "finite"),
        (k_m1, 5000.0, "parameter above max", "maximum"),
        (f1, -1.0, "negative contractile force", "minimum"),
    ] {
        let s = i.set_real(&[vr], &[v]);
        assert_eq!(s, DISCARD, "{what} returned {s}");
        let m = i.last_message();
        assert!(m.contains(text), "{what}: message `{m}` lacks `{text}`");
    }
    assert_eq!(i.reset(), OK);
    // Wrong references.
    for (vr, v, what, text) in [
        (theta, 1.0, "setting an output", "cannot be set"),
        (
            bad_vr,
            1.0,
            "unknown value reference (set)",
            "unknown value reference",
        ),
    ] {
        assert_eq!(i.enter_initialization_mode(), OK);
        expect_error(&i, i.set_real(&[vr], &[v]), what, text, &mut statuses);
    }
    assert_eq!(i.enter_initialization_mode(), OK);
    expect_error(
        &i,
        i.get_real(&[bad_vr]).err().unwrap_or(OK),
        "unknown value reference (get)",
        "unknown value reference",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    let s = unsafe { (api.get_real)(i.c, std::ptr::null(), 2, std::ptr::null_mut()) };
    expect_error(&i, s, "GetReal with null arrays", "null", &mut statuses);
    // Each call is made and checked in turn: a refused call leaves the
    // instance usable, so its message must be read before the next call.
    assert_eq!(i.enter_initialization_mode(), OK);
    let s = unsafe { (api.get_integer)(i.c, &0, 1, &mut 0) };
    expect_error(
        &i,
        s,
        "GetInteger",
        "unknown value reference",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    let s = unsafe { (api.set_boolean)(i.c, &0, 1, &1) };
    expect_error(
        &i,
        s,
        "SetBoolean",
        "unknown value reference",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    let s = unsafe { (api.get_string)(i.c, &0, 1, &mut std::ptr::null()) };
    expect_error(&i, s, "GetString", "unknown value reference", &mut statuses);
    assert_eq!(i.enter_initialization_mode(), OK);
    assert_eq!(
        unsafe { (api.get_integer)(i.c, std::ptr::null(), 0, std::ptr::null_mut()) },
        OK,
        "no integers, nothing asked"
    );
    // Step misuse.
    assert_eq!(i.exit_initialization_mode(), OK);
    for (tc, h, what, text) in [
        (0.0, 0.0, "zero step", "positive"),
        (0.0, -0.01, "negative step", "positive"),
        (0.0, f64::NAN, "NaN step", "positive"),
        (0.5, 0.01, "skipped communication point", "current time"),
    ] {
        expect_error(&i, i.do_step(tc, h), what, text, &mut statuses);
        assert_eq!(i.setup_experiment(None, 0.0, None), OK);
        assert_eq!(i.enter_initialization_mode(), OK);
        assert_eq!(i.exit_initialization_mode(), OK);
    }
    expect_error(
        &i,
        i.set_real(&[start], &[1.0]),
        "fixed parameter after initialization",
        "fixed parameter",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    assert_eq!(i.exit_initialization_mode(), OK);
    let r = i
        .directional_derivative(&[theta], &[k_m1], &[1.0])
        .err()
        .unwrap_or(OK);
    expect_error(
        &i,
        r,
        "directional derivative against a parameter",
        "cannot be a known",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    assert_eq!(i.exit_initialization_mode(), OK);
    expect_error(
        &i,
        unsafe { (api.cancel_step)(i.c) },
        "CancelStep",
        "no step is pending",
        &mut statuses,
    );
    assert_eq!(i.enter_initialization_mode(), OK);
    assert_eq!(i.exit_initialization_mode(), OK);
    // FMU states that are not this instance's.
    let mut fake = 0u64;
    expect_error(
        &i,
        unsafe { i.set_state(&mut fake as *mut u64 as *mut c_void) },
        "foreign FMU state",
        "not created by this instance",
        &mut statuses,
    );
    let mut st: *mut c_void = std::ptr::null_mut();
    assert_eq!(unsafe { i.get_state(&mut st) }, OK);
    let mut copy = st;
    assert_eq!(unsafe { i.free_state(&mut st) }, OK);
    assert!(st.is_null());
    expect_error(
        &i,
        unsafe { i.free_state(&mut copy) },
        "FMU state freed twice",
        "not created by this instance",
        &mut statuses,
    );
    let mut out: *mut c_void = std::ptr::null_mut();
    expect_error(
        &i,
        i.deserialize_state(b"garbage", &mut out),
        "garbage serialised state",
        "not a serialised",
        &mut statuses,
    );
    // After all that, a normal run works.
    assert_eq!(i.setup_experiment(None, 0.0, Some(1.0)), OK);
    assert_eq!(i.enter_initialization_mode(), OK);
    assert_eq!(i.exit_initialization_mode(), OK);
    assert_eq!(i.do_step(0.0, 0.5), OK);
    assert!(i.get_real(&[theta]).unwrap()[0].is_finite());
    assert_eq!(i.terminate(), OK);
    expect_error(
        &i,
        i.do_step(0.5, 0.1),
        "DoStep after Terminate",
        "not allowed in state Terminated",
        &mut statuses,
    );
    assert!(statuses.iter().all(|s| *s == ERROR));
    drop(i);

    // Instantiation failures return NULL with a message.
    let wrong_type = {
        let log: Box<std::sync::Mutex<host::Log>> = Box::default();
        let name = CString::new("me").unwrap();
        let guid = CString::new(fmu.md.guid.clone()).unwrap();
        let res = CString::new(fmu.resource_uri()).unwrap();
        let cb = host::Callbacks {
            logger: None,
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: &*log as *const _ as *mut c_void,
        };
        unsafe { (api.instantiate)(name.as_ptr(), 0, guid.as_ptr(), res.as_ptr(), &cb, 0, 0) }
    };
    assert!(
        wrong_type.is_null(),
        "Model Exchange instantiation must fail"
    );
    let err = fmu
        .instantiate_with("x", &fmu.md.guid, "file:///nonexistent/resources")
        .err()
        .expect("missing resources refused");
    assert!(err.render().contains("cannot read"), "{}", err.render());
    // A freed or null instance: an error, no crash.
    let j = fmu.instantiate("freed").unwrap();
    let c = j.c;
    drop(j);
    assert_eq!(unsafe { (api.do_step)(c, 0.0, 0.1, 0) }, ERROR);
    assert_eq!(unsafe { (api.reset)(std::ptr::null_mut()) }, ERROR);
    unsafe { (api.free_instance)(c) };
}

#[test]
fn fmu_state_rolls_back_and_serialises() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let out = vrs(&fmu, &["theta", "theta_dot", "triceps.force"]);
    let u = vrs(&fmu, &["F_ce1"]);
    let i = started(&fmu, None, None);
    for k in 0..50 {
        assert_eq!(i.do_step(k as f64 * 0.01, 0.01), OK);
    }
    let mut s: *mut c_void = std::ptr::null_mut();
    assert_eq!(unsafe { i.get_state(&mut s) }, OK);
    let bytes = unsafe { i.serialize_state(s) }.unwrap();
    let run = |inst: &host::Instance| -> Vec<f64> {
        assert_eq!(inst.set_real(&u, &[30.0]), OK);
        for k in 50..100 {
            assert_eq!(
                inst.do_step(k as f64 * 0.01, 0.01),
                OK,
                "{}",
                inst.last_message()
            );
        }
        inst.get_real(&out).unwrap()
    };
    let first = run(&i);
    assert_eq!(unsafe { i.set_state(s) }, OK);
    assert_eq!(i.set_real(&u, &[0.0]), OK);
    let again = run(&i);
    assert_eq!(first, again, "rollback must reproduce the run exactly");
    // Updating a state in place, then freeing it.
    assert_eq!(unsafe { i.get_state(&mut s) }, OK);
    assert_eq!(unsafe { i.free_state(&mut s) }, OK);
    // Serialised state restored in a new instance.
    let j = fmu.instantiate("restored").unwrap();
    let mut r: *mut c_void = std::ptr::null_mut();
    assert_eq!(j.deserialize_state(&bytes, &mut r), OK);
    assert_eq!(unsafe { j.set_state(r) }, OK);
    assert_eq!(j.set_real(&u, &[0.0]), OK);
    assert_eq!(run(&j), first);
    assert_eq!(unsafe { j.free_state(&mut r) }, OK);
    // Another model's state is refused.
    let pend = Fmu::open(&common::build(dir.path(), "pendulum.msk", None, None)).unwrap();
    let p = started(&pend, None, None);
    let mut q: *mut c_void = std::ptr::null_mut();
    assert_eq!(p.deserialize_state(&bytes, &mut q), ERROR);
    assert!(p.last_message().contains("GUID"), "{}", p.last_message());
}

#[test]
fn directional_derivatives_are_exact() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let i = started(&fmu, None, None);
    let names = [
        "der(theta_dot)",
        "biceps.force",
        "der(theta)",
        "theta",
        "elbow.damping_torque",
    ];
    let unknown = vrs(&fmu, &names);
    let u = vrs(&fmu, &["F_ce1", "F_ce2"]);
    let states = vrs(&fmu, &["theta", "theta_dot"]);
    assert_eq!(i.set_real(&u, &[12.0, 3.0]), OK);
    for k in 0..30 {
        assert_eq!(i.do_step(k as f64 * 0.01, 0.01), OK);
    }
    // Inputs: central differences through the FMU itself.
    for (c, &vr) in u.iter().enumerate() {
        let exact = i.directional_derivative(&unknown, &[vr], &[1.0]).unwrap();
        let base = [12.0, 3.0];
        let h = 1e-4;
        let mut plus = base;
        plus[c] += h;
        let mut minus = base;
        minus[c] -= h;
        assert_eq!(i.set_real(&u, &plus), OK);
        let yp = i.get_real(&unknown).unwrap();
        assert_eq!(i.set_real(&u, &minus), OK);
        let ym = i.get_real(&unknown).unwrap();
        assert_eq!(i.set_real(&u, &base), OK);
        for (r, name) in names.iter().enumerate() {
            let fd = (yp[r] - ym[r]) / (2.0 * h);
            assert!(
                (fd - exact[r]).abs() <= 1e-6 * (1.0 + fd.abs()),
                "d {name} / d input {c}: exact {}, differences {fd}",
                exact[r]
            );
        }
    }
    // States: against differences of the evaluator at the FMU's state.
    let c = common::compile("elbow.msk", None, None);
    let ev = Evaluator::new(c.model.clone());
    let x = i.get_real(&states).unwrap();
    let uu = [12.0, 3.0];
    let modes = {
        let mut ws = ev.workspace();
        let mut z = vec![0.0; ev.n_switches()];
        let mut sw = vec![false; ev.n_switches()];
        for _ in 0..3 {
            ev.zero_crossings(&mut ws, 0.3, &x, &uu, &sw, &mut z);
            sw = z.iter().map(|v| *v > 0.0).collect();
        }
        msk::eval::Modes {
            switches: sw,
            friction: vec![],
        }
    };
    for (col, &vr) in states.iter().enumerate() {
        let exact = i
            .directional_derivative(&unknown[..1], &[vr], &[1.0])
            .unwrap()[0];
        let h = 1e-6;
        let f = |d: f64| {
            let mut xx = x.clone();
            xx[col] += d;
            let mut dx = vec![0.0; 2];
            ev.derivative(&mut ev.workspace(), 0.3, &xx, &uu, &modes, &mut dx);
            dx[1]
        };
        let fd = (f(h) - f(-h)) / (2.0 * h);
        assert!(
            (fd - exact).abs() <= 1e-5 * (1.0 + fd.abs()),
            "d der(theta_dot) / d state {col}: exact {exact}, differences {fd}"
        );
    }
    // Linear in the seed.
    let two = i
        .directional_derivative(&unknown, &u, &[2.0, -1.0])
        .unwrap();
    let a = i.directional_derivative(&unknown, &u[..1], &[1.0]).unwrap();
    let b = i.directional_derivative(&unknown, &u[1..], &[1.0]).unwrap();
    for r in 0..names.len() {
        assert!((two[r] - (2.0 * a[r] - b[r])).abs() <= 1e-12 * (1.0 + two[r].abs()));
    }
}

#[test]
fn tunable_parameters_change_between_steps() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    assert_eq!(fmu.md.variable("m_load").unwrap().variability, "tunable");
    assert_eq!(fmu.md.variable("theta.start").unwrap().variability, "fixed");
    let i = started(&fmu, None, None);
    let m_load = fmu.vr("m_load").unwrap();
    let theta = fmu.vr("theta").unwrap();
    for k in 0..50 {
        assert_eq!(i.do_step(k as f64 * 0.01, 0.01), OK);
    }
    assert_eq!(i.set_real(&[m_load], &[1.0]), OK, "{}", i.last_message());
    for k in 50..100 {
        assert_eq!(i.do_step(k as f64 * 0.01, 0.01), OK);
    }
    let y = i.get_real(&[theta]).unwrap()[0];
    let c = common::compile("elbow.msk", None, None);
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(
        &ev,
        None,
        0.0,
        None,
        Inputs::Held(vec![0.0, 0.0]),
        Method::Dopri5 {
            rtol: 1e-8,
            atol: 1e-10,
        },
    )
    .unwrap();
    for k in 0..50 {
        st.advance_to((k + 1) as f64 * 0.01).unwrap();
    }
    let mut p = c.model.param_values();
    p[c.model.param_index("m_load").unwrap()] = 1.0;
    st.set_params(&p);
    for k in 50..100 {
        st.advance_to((k + 1) as f64 * 0.01).unwrap();
    }
    assert!(
        (y - st.state()[0]).abs() <= 1e-12,
        "FMU {y} vs stepper {}",
        st.state()[0]
    );
    // And the load made a difference.
    let j = started(&fmu, None, None);
    for k in 0..100 {
        assert_eq!(j.do_step(k as f64 * 0.01, 0.01), OK);
    }
    assert!((j.get_real(&[theta]).unwrap()[0] - y).abs() > 1e-3);
    // A start value set in initialization mode is used.
    let s = fmu.instantiate("start").unwrap();
    assert_eq!(s.setup_experiment(None, 0.0, None), OK);
    assert_eq!(s.enter_initialization_mode(), OK);
    assert_eq!(s.set_real(&[fmu.vr("theta.start").unwrap()], &[1.0]), OK);
    assert_eq!(s.exit_initialization_mode(), OK);
    assert_eq!(s.get_real(&[theta]).unwrap()[0], 1.0);
}

#[test]
fn hundred_instances_in_threads_equal_one() {
    let dir = common::tempdir();
    let fmu = elbow(dir.path());
    let out = vrs(
        &fmu,
        &["theta", "theta_dot", "biceps.force", "triceps.force"],
    );
    let u = vrs(&fmu, &["F_ce1"]);
    let simulate = |fmu: &Fmu| -> Vec<Vec<f64>> {
        let i = started(fmu, None, None);
        let mut rows = Vec::new();
        for k in 0..200 {
            assert_eq!(i.set_real(&u, &[f_ce1(k * 5)]), OK);
            assert_eq!(i.do_step(k as f64 * 0.005, 0.005), OK);
            rows.push(i.get_real(&out).unwrap());
        }
        rows
    };
    let one = simulate(&fmu);
    let barrier = std::sync::Barrier::new(100);
    let all: Vec<Vec<Vec<f64>>> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..100)
            .map(|_| {
                s.spawn(|| {
                    barrier.wait();
                    simulate(&fmu)
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().expect("thread")).collect()
    });
    for (k, r) in all.iter().enumerate() {
        assert_eq!(r, &one, "instance {k} differs");
    }
}

#[test]
fn msk_run_drives_any_fmu() {
    let dir = common::tempdir();
    let path = common::build(dir.path(), "pendulum.msk", None, None);
    let fmu = Fmu::open(&path).unwrap();
    let r = host::run(
        &fmu,
        &[("theta.start".into(), 0.5)],
        Some(1.0),
        Some(0.01),
        None,
    )
    .unwrap();
    assert_eq!(r.times.len(), 101);
    assert_eq!(
        r.rows[0][r.names.iter().position(|n| n == "theta").unwrap()],
        0.5
    );
    let c = msk::compile::compile_path(
        &common::root().join("models/pendulum.msk"),
        &msk::compile::Options {
            sets: vec![msk::syntax::parse_assignment("theta=0.5rad").unwrap()],
            ..Default::default()
        },
    )
    .unwrap();
    let sim = msk::sim::run_on_grid(
        &c.model,
        Method::default(),
        1.0,
        0.01,
        &["theta".to_string()],
    )
    .unwrap();
    let k = r.names.iter().position(|n| n == "theta").unwrap();
    for (a, b) in r.rows.iter().zip(&sim.rows) {
        assert!((a[k] - b[0]).abs() < 1e-6);
    }
    let err = host::run(&fmu, &[("nope".into(), 1.0)], Some(1.0), None, None)
        .err()
        .unwrap();
    assert!(err.render().contains("no such variable"));
}
