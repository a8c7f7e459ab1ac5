//! Every integration is bounded: a run that crawls (a value out of scale,
//! extreme stiffness) ends with the time it reached and the likely cause,
//! `check` warns about such values, and a long run on a coarse grid keeps
//! only what its output needs.

mod common;

use common::*;
use msk::eval::Evaluator;
use msk::sim::{Inputs, Method, Stepper};

fn stepper_error(c: &msk::compile::Compiled, method: Method, t_end: f64) -> (String, u64) {
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, method).unwrap();
    let e = st.advance_to(t_end).expect_err("the run must fail");
    (e.render(), st.stats.steps)
}

#[test]
fn a_stiffness_of_1e308_fails_fast_naming_the_time_and_the_cause() {
    let c = load("hill_modified.msk", None, None, &["k_p=1e308N/m"]);
    assert!(
        c.render_warnings().contains("beyond any physical scale"),
        "{}",
        c.render_warnings()
    );
    assert!(
        c.render_warnings().contains("1e308"),
        "{}",
        c.render_warnings()
    );
    let (e, steps) = stepper_error(&c, dopri(1e-8), 10.0);
    assert!(e.contains("step size fell"), "{e}");
    assert!(e.contains("at t = "), "{e}");
    assert!(e.contains("out of scale"), "{e}");
    // Ended by the minimum step after about a thousand steps, not after millions.
    assert!(steps < 10_000, "{steps} steps");
}

#[test]
fn absurd_gravity_is_warned_about() {
    let text = std::fs::read_to_string(model("hill_modified.msk"))
        .unwrap()
        .replace(
            "gravity g down",
            "gravity 123456789012345678901234567890 m/s^2 down",
        );
    assert!(text.contains("123456789012345678901234567890"));
    let c = from_text(&text, &[]);
    let w = c.render_warnings();
    assert!(w.contains("gravity is 1.2345678901234568e29 m/s^2"), "{w}");
}

#[test]
fn rk4_refuses_a_run_beyond_its_step_budget_before_starting() {
    let c = load("pendulum.msk", None, None, &[]);
    for (step, t_end) in [(1e-3, 1e6), (1e-12, 1.0)] {
        let (e, steps) = stepper_error(&c, Method::Rk4 { step }, t_end);
        assert!(e.contains("RK4") && e.contains("budget"), "{e}");
        assert_eq!(steps, 0);
    }
}

#[test]
fn a_step_budget_ends_a_run_that_would_take_too_long() {
    let c = load("pendulum.msk", None, None, &[]);
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, dopri(1e-8)).unwrap();
    st.max_steps = 3_000;
    let e = st.advance_to(1e4).expect_err("over budget").render();
    assert!(e.contains("more than 3000 steps before t = "), "{e}");
    assert!(st.stats.steps <= 3_010, "{}", st.stats.steps);
}

#[test]
fn memory_of_a_long_run_on_a_coarse_grid_follows_the_grid() {
    // About 150,000 steps, sampled at 11 times: the simulator keeps a few
    // pieces of at most 20,000 steps, not the whole run.
    let c = load("pendulum.msk", None, None, &[]);
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, dopri(1e-10)).unwrap();
    let times: Vec<f64> = (0..=10).map(|k| k as f64 * 200.0).collect();
    let names = vec![c.model.states[0].name.clone()];
    let mut pieces = 0;
    let rows = st
        .run_sampled_observing(&times, &names, &mut |_| pieces += 1)
        .unwrap();
    assert_eq!(rows.len(), times.len());
    assert!(st.stats.steps > 100_000, "{} steps", st.stats.steps);
    assert!(pieces >= 5, "{pieces} pieces");
    assert!(st.segments.len() <= 2, "{} pieces kept", st.segments.len());
    // The same samples as a run that keeps everything.
    let mut full = Stepper::new(&ev, None, 0.0, None, Inputs::Model, dopri(1e-10)).unwrap();
    full.advance_to(2000.0).unwrap();
    let want = full.solution().sample(&times, &names).unwrap();
    for (a, b) in rows.iter().zip(&want) {
        assert!((a[0] - b[0]).abs() < 1e-12, "{a:?} vs {b:?}");
    }
}

#[test]
fn a_very_stiff_model_fails_after_a_fraction_of_its_budget_with_the_time_reached() {
    // k_p = 1e12 N/m holds the explicit step near 1e-6 s: 10 s would take
    // about 7e6 steps. The run ends when its steady rate projects past the
    // budget, after 100,000 steps, not after the budget's 2,000,000.
    let c = load("hill_modified.msk", None, None, &["k_p=1e12N/m"]);
    let (e, steps) = stepper_error(&c, dopri(1e-8), 10.0);
    assert!(e.contains("would need about"), "{e}");
    assert!(e.contains("reaching t = "), "{e}");
    assert!(e.contains("mean step of"), "{e}");
    assert!(e.contains("very stiff"), "{e}");
    assert!(steps <= 101_000, "{steps} steps");
}

#[test]
fn a_resting_elbow_simulates_to_ten_thousand_seconds() {
    let c = load("elbow.msk", None, None, &[]);
    let ev = Evaluator::new(c.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, Method::default()).unwrap();
    let times: Vec<f64> = (0..=10).map(|k| k as f64 * 1000.0).collect();
    let names = vec!["theta".to_string(), "theta_dot".to_string()];
    let rows = st
        .run_sampled_observing(&times, &names, &mut |_| {})
        .unwrap_or_else(|e| panic!("{}", e.render()));
    // At rest long before: the same angle at every sample, no motion.
    for r in &rows[1..] {
        assert!((r[0] - rows[1][0]).abs() < 1e-9, "{rows:?}");
        assert!(r[1].abs() < 1e-9, "{rows:?}");
    }
    // Resting costs few steps: the step grows with the time at rest.
    assert!(st.stats.steps < 200_000, "{} steps", st.stats.steps);
}

#[test]
fn a_fit_with_a_trial_that_cannot_be_simulated_names_it_and_why() {
    let dir = std::env::temp_dir().join(format!("msk-trialfail-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let msk = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_msk"))
            .args(args)
            .current_dir(&dir)
            .output()
            .expect("run msk")
    };
    let model = model("hill_modified.msk");
    let model = model.to_str().unwrap();
    let sim = msk(&[
        "simulate",
        model,
        "--experiment",
        "step",
        "--t-end",
        "2",
        "--dt",
        "10ms",
        "--outputs",
        "x",
        "-o",
        "h.csv",
    ]);
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    // The second trial's block weighs a picogram: no step size can follow it.
    std::fs::write(
        dir.join("trials.toml"),
        "[[trial]]\ndata = \"h.csv\"\nexperiment = \"step\"\n\n[[trial]]\ndata = \"h.csv\"\nexperiment = \"step\"\nset = [\"m=1e-12kg\"]\nlabel = \"feather\"\n",
    )
    .unwrap();
    let out = msk(&["fit", model, "--trials", "trials.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("every start failed: trial feather: simulation: "),
        "{err}"
    );
    assert!(err.contains("at t = "), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `check` of a file of many `param` lines follows the file, not its
/// square: the 6 MB file (200,000 lines) that once ran for more than ten
/// minutes is checked, every value right, within the bound any run here
/// has (a guard against the quadratic cost coming back, not a timing).
#[test]
fn a_six_megabyte_file_of_parameters_is_checked_within_its_bound() {
    let n = 200_000;
    let mut text = std::fs::read_to_string(model("pendulum.msk")).unwrap();
    for k in 0..n {
        text += &format!("param p{k} = {} kg\n", 1.0 + k as f64 * 1e-3);
    }
    assert!(text.len() > 5_000_000, "{} bytes", text.len());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let c = msk::compile::compile(
            &msk::diag::Source::new("many.msk", &text),
            &msk::compile::Options::default(),
        );
        let _ = tx.send(c.map(|c| c.model.params));
    });
    let params = rx
        .recv_timeout(std::time::Duration::from_secs(300))
        .expect("checking 200,000 parameter lines ran past its bound")
        .expect("the model compiles");
    let last = params
        .iter()
        .find(|p| p.name == format!("p{}", n - 1))
        .unwrap();
    assert!((last.value - (1.0 + (n - 1) as f64 * 1e-3)).abs() < 1e-9);
    assert!(params.len() > n);
}
