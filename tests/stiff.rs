//! Stiff models: the elbow's biceps with a compliant tendon of 2e5 N/m in
//! series with its damper, and as a classical Hill muscle with a series
//! element of 2e5 N/m (time constants b/k of about a microsecond). BDF with
//! the exact Jacobian (and `auto`, which picks it there) against
//! independent references: the equations written out by hand here and
//! integrated by ode_solvers at rtol 1e-12 (steps held by stability, so far
//! more accurate than that), and scipy's Radau at rtol 1e-10 on a Python
//! derivation of its own (tests/python/stiff_reference.py).

mod common;
mod reference;

use msk::eval::Evaluator;
use msk::sim::{Inputs, Method, Stepper};
use nalgebra::DVector;
use ode_solvers::dop_shared::OutputType;
use ode_solvers::{Dopri5, System};
use reference::Elbow;
use std::f64::consts::PI;

const K_STIFF: f64 = 2e5;

fn elbow_text() -> String {
    std::fs::read_to_string(common::model("elbow.msk")).expect("elbow.msk")
}

/// The elbow with the biceps' tendon compliant.
fn compliant_text() -> String {
    let t = elbow_text();
    assert!(t.contains("  tendon rigid x1t\n"));
    t.replace(
        "  tendon rigid x1t\n",
        "  tendon compliant slack x1t stiffness 2e5 N/m\n",
    )
}

/// The elbow with the biceps a classical Hill muscle (rigid tendon, a stiff
/// series element of rest length 20 mm).
fn classical_text() -> String {
    let t = elbow_text();
    let old = "muscle biceps modified_hill {\n  path upper_arm at d12 -> forearm at d11\n  tendon rigid x1t\n  rest x10\n  spring k_m1\n  damper b_m1\n";
    assert!(t.contains(old));
    t.replace(
        old,
        "muscle biceps classical_hill {\n  path upper_arm at d12 -> forearm at d11\n  tendon rigid x1t\n  rest x10\n  spring k_m1\n  series 2e5 N/m rest 20 mm\n  damper b_m1\n",
    )
}

/// Which biceps the hand-written reference has.
#[derive(Clone, Copy)]
enum Biceps {
    /// State: bulk length x; tendon force kt (l - x - x1t) when taut.
    CompliantTendon,
    /// State: CE length xc; series force ks (l - x1t - xc - ls0).
    ClassicalHill { ls0: f64 },
}

/// The elbow of docs/physics.md section 3 (as in tests/reference) with the
/// biceps replaced, written out term by term: states [theta, theta', s].
struct Reference {
    e: Elbow,
    biceps: Biceps,
}

impl Reference {
    fn biceps_length(&self, th: f64) -> (f64, f64) {
        let e = &self.e;
        let l = (e.d11 * e.d11 + e.d12 * e.d12 - 2.0 * e.d11 * e.d12 * th.cos()).sqrt();
        // dl/dtheta: the biceps torque is -F dl/dtheta.
        (l, e.d11 * e.d12 * th.sin() / l)
    }

    /// Biceps force on its path and the internal state's rate.
    fn biceps(&self, th: f64, s: f64) -> (f64, f64) {
        let e = &self.e;
        let (l, _) = self.biceps_length(th);
        match self.biceps {
            Biceps::CompliantTendon => {
                let stretch = l - s - e.x1t;
                let ft = if stretch > 0.0 {
                    K_STIFF * stretch
                } else {
                    0.0
                };
                (ft, (ft - e.k_m1 * (s - e.x10)) / e.b_m1)
            }
            Biceps::ClassicalHill { ls0 } => {
                let x = l - e.x1t;
                let fs = K_STIFF * (x - s - ls0);
                let total = fs + e.k_m1 * (x - e.x10);
                (total.max(0.0), fs / e.b_m1)
            }
        }
    }

    fn start(&self, th: f64) -> [f64; 3] {
        let e = &self.e;
        let (l, _) = self.biceps_length(th);
        let s = match self.biceps {
            // Force balance with a taut tendon: kt (l - x - x1t) = k (x - x10).
            Biceps::CompliantTendon => {
                (K_STIFF * (l - e.x1t) + e.k_m1 * e.x10) / (K_STIFF + e.k_m1)
            }
            // No contractile force: the series element carries none at rest.
            Biceps::ClassicalHill { ls0 } => l - e.x1t - ls0,
        };
        [th, 0.0, s]
    }
}

impl System<f64, DVector<f64>> for Reference {
    fn system(&self, _t: f64, x: &DVector<f64>, dx: &mut DVector<f64>) {
        let e = &self.e;
        let (th, thd, s) = (x[0], x[1], x[2]);
        let (f1, sdot) = self.biceps(th, s);
        let (_, dl) = self.biceps_length(th);
        let tau_g = (e.m_arm * e.d_arm + e.m_load * e.d_load) * e.g * (th + e.alpha).sin();
        let l2 = (e.d22 * e.d22 - e.d21 * e.d21).sqrt() + e.d21 * (PI - th);
        let f2 = (e.k_m2 * (l2 - e.x2t - e.x20) - e.b_m2 * e.d21 * thd).max(0.0);
        let ext = if th > e.th_ext {
            -e.k_lim * (th - e.th_ext) - if thd > 0.0 { e.b_lim * thd } else { 0.0 }
        } else {
            0.0
        };
        let flx = if th < e.th_flx {
            -e.k_lim * (th - e.th_flx) - if thd < 0.0 { e.b_lim * thd } else { 0.0 }
        } else {
            0.0
        };
        let j = e.m_arm * e.r_arm * e.r_arm / 4.0 + e.m_arm * e.l_arm * e.l_arm / 3.0;
        dx[0] = thd;
        dx[1] = (tau_g - f1 * dl + f2 * e.d21 - e.b_arm * thd + ext + flx) / j;
        dx[2] = sdot;
    }
}

/// theta every 10 ms over 2 s from the reference, released at 90 deg (exp1).
fn reference_theta(biceps: Biceps, times: &[f64]) -> Vec<f64> {
    let r = Reference {
        e: Elbow::default(),
        biceps,
    };
    let x0 = DVector::from_row_slice(&r.start(PI / 2.0));
    // Past the last sample: ode_solvers' final output is its last step's
    // end, not a point of the dense grid.
    let t_end = times.last().expect("times") + 0.05;
    let mut solver = Dopri5::from_param(
        r,
        0.0,
        t_end,
        0.01,
        x0,
        1e-12,
        1e-14,
        0.9,
        0.04,
        0.2,
        10.0,
        t_end,
        0.0,
        50_000_000,
        u32::MAX,
        OutputType::Dense,
    );
    solver.integrate().expect("reference integrates");
    // Its dense output every 10 ms (the solver's continuous extension).
    let (ts, ys) = (solver.x_out(), solver.y_out());
    times
        .iter()
        .map(|&t| {
            let k = ts
                .iter()
                .position(|&x| (x - t).abs() < 1e-9)
                .unwrap_or_else(|| panic!("no reference output at t = {t}"));
            ys[k][0]
        })
        .collect()
}

fn msk_theta(text: &str, method: Method, times: &[f64]) -> (Vec<f64>, Stepper<'static>) {
    let c = common::from_text(text, &[]);
    let ev: &'static Evaluator = Box::leak(Box::new(Evaluator::new(c.model)));
    let mut st = Stepper::new(ev, None, 0.0, None, Inputs::Model, method).expect("starts");
    let rows = st
        .run_sampled(times, &["theta".to_string()])
        .expect("simulates");
    (rows.into_iter().map(|r| r[0]).collect(), st)
}

fn grid() -> Vec<f64> {
    msk::sim::grid(0.0, 2.0, 0.01)
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

const DEFAULT_AUTO: Method = Method::Auto {
    rtol: 1e-8,
    atol: 1e-10,
};

#[test]
fn compliant_tendon_swing_equals_the_reference() {
    let times = grid();
    let want = reference_theta(Biceps::CompliantTendon, &times);
    let (got, st) = msk_theta(&compliant_text(), DEFAULT_AUTO, &times);
    let d = max_diff(&got, &want);
    assert!(
        d < 1e-6,
        "auto (bdf) differs from the reference by {d:.2e} rad"
    );
    // It swings into the extension limit and back: events were located.
    assert!(!st.events.is_empty(), "no events in the swing");
    let (bdf, _) = msk_theta(
        &compliant_text(),
        Method::Bdf {
            rtol: 1e-8,
            atol: 1e-10,
        },
        &times,
    );
    assert_eq!(bdf, got, "auto chose bdf for the stiff model");
}

#[test]
fn classical_hill_with_a_stiff_series_element_equals_the_reference() {
    let times = grid();
    let want = reference_theta(Biceps::ClassicalHill { ls0: 0.02 }, &times);
    let (got, _) = msk_theta(&classical_text(), DEFAULT_AUTO, &times);
    let d = max_diff(&got, &want);
    assert!(
        d < 1e-6,
        "auto (bdf) differs from the reference by {d:.2e} rad"
    );
}

/// On the plain elbow (not stiff) BDF locates the limit events where
/// Dopri5 does, and `auto` is Dopri5 exactly.
#[test]
fn bdf_locates_the_joint_limit_events_as_dopri5_does() {
    let times = grid();
    let text = elbow_text();
    let (rtol, atol) = (1e-10, 1e-12);
    let (d5, sd) = msk_theta(&text, Method::Dopri5 { rtol, atol }, &times);
    let (bdf, sb) = msk_theta(&text, Method::Bdf { rtol, atol }, &times);
    assert!(
        sd.events.iter().any(|e| e.what.contains("limit")) || sd.events.len() >= 2,
        "the swing should hit a limit: {:?}",
        sd.events
    );
    let names = |s: &Stepper| s.events.iter().map(|e| e.what.clone()).collect::<Vec<_>>();
    assert_eq!(names(&sd), names(&sb), "the same events in the same order");
    for (a, b) in sd.events.iter().zip(&sb.events) {
        assert!(
            (a.t - b.t).abs() < 1e-6,
            "{} at {} (dopri5) and {} (bdf)",
            a.what,
            a.t,
            b.t
        );
    }
    let d = max_diff(&d5, &bdf);
    assert!(d < 1e-6, "bdf and dopri5 differ by {d:.2e} rad");
    let (auto, _) = msk_theta(&text, DEFAULT_AUTO, &times);
    let (plain, _) = msk_theta(
        &text,
        Method::Dopri5 {
            rtol: 1e-8,
            atol: 1e-10,
        },
        &times,
    );
    assert_eq!(auto, plain, "auto is dopri5 on a model that is not stiff");
}

/// Every bundled model and experiment: `auto` gives Dopri5's results bit
/// for bit (none of them is stiff).
#[test]
fn auto_is_dopri5_on_the_bundled_models() {
    for (file, exp, names) in [
        ("elbow.msk", "exp2_1kg", vec!["theta", "biceps.force"]),
        ("elbow.msk", "exp3", vec!["theta"]),
        ("pendulum.msk", "release", vec!["theta"]),
        ("double_pendulum.msk", "", vec!["theta_a", "theta_b"]),
        ("hill_modified.msk", "step", vec!["x", "muscle.force"]),
        ("hill_classical.msk", "step", vec!["x", "muscle.force"]),
    ] {
        let c = common::load(file, None, (!exp.is_empty()).then_some(exp), &[]);
        let times = msk::sim::grid(0.0, 2.0, 0.005);
        let a = common::run(&c, DEFAULT_AUTO, 2.0, &times, &names);
        let d = common::run(
            &c,
            Method::Dopri5 {
                rtol: 1e-8,
                atol: 1e-10,
            },
            2.0,
            &times,
            &names,
        );
        assert_eq!(a, d, "{file} {exp}");
    }
}

fn python() -> std::path::PathBuf {
    match std::env::var_os("MSK_PYTHON") {
        Some(p) => std::path::PathBuf::from(p),
        None => {
            let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
            assert!(
                venv.is_file(),
                "set MSK_PYTHON to a Python with scipy (tests/python/requirements.txt), or run `bash .ci/setup`"
            );
            venv
        }
    }
}

/// Both stiff swings equal scipy's Radau (rtol 1e-10) on the Python
/// derivation to 1e-6 rad.
#[test]
#[ignore = "needs Python with scipy (MSK_PYTHON or .venv)"]
fn stiff_swings_equal_scipy_radau() {
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/stiff_reference.py");
    let out = std::process::Command::new(python())
        .arg(&script)
        .output()
        .expect("run stiff_reference.py");
    assert!(
        out.status.success(),
        "stiff_reference.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let col = |k: &str| -> Vec<f64> {
        v[k].as_array()
            .unwrap_or_else(|| panic!("no `{k}`"))
            .iter()
            .map(|x| x.as_f64().expect("number"))
            .collect()
    };
    let times = col("t");
    assert_eq!(times.len(), 201);
    for (name, text) in [
        ("compliant", compliant_text()),
        ("classical", classical_text()),
    ] {
        let (got, _) = msk_theta(&text, DEFAULT_AUTO, &times);
        let d = max_diff(&got, &col(name));
        assert!(
            d < 1e-6,
            "{name}: msk differs from scipy Radau by {d:.2e} rad"
        );
    }
}
