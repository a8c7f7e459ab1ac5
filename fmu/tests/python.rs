//! The Python interoperability checks of tests/python/interop.py, run with
//! the interpreter in MSK_PYTHON (the repository's .venv, set by .ci/test):
//! fmpy validation of every bundled model's FMU, fmpy simulation against
//! msk's simulator, `fmutool -check`, and the Rust client `fmi-sim`.

mod common;

use msk::eval::Evaluator;
use msk::sim::{self, Inputs, Method, Stepper};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const T_END: f64 = 2.0;
const DT: f64 = 0.005;

/// The FMUs and the references of msk's own simulator, made once per run.
fn prepared() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("msk-fmu-interop");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for model in common::MODELS {
            common::build(&dir, model, None, None);
        }
        let times = sim::grid(0.0, T_END, DT);
        for (model, names) in [
            ("pendulum", vec!["theta"]),
            ("double_pendulum", vec!["theta_a", "theta_b"]),
            ("elbow_free", vec!["theta", "theta_dot"]),
        ] {
            let c = common::compile(
                &format!("{}.msk", model.trim_end_matches("_free")),
                None,
                None,
            );
            let names: Vec<String> = names.into_iter().map(String::from).collect();
            let run =
                msk::sim::run_on_grid(&c.model, Method::default(), T_END, DT, &names).unwrap();
            write(
                &dir.join(format!("{model}.ref.csv")),
                &names,
                &run.times,
                &run.rows,
            );
        }
        // The elbow with F_ce1 = 30 N on [0.3, 1.2) s, held (as the FMU holds inputs).
        let c = common::compile("elbow.msk", None, None);
        let ev = Evaluator::new(c.model.clone());
        let table = Inputs::Table {
            times: vec![0.0, 0.3, 1.2],
            rows: vec![vec![0.0, 0.0], vec![30.0, 0.0], vec![0.0, 0.0]],
            hold: true,
        };
        let mut st = Stepper::new(&ev, None, 0.0, None, table, Method::default()).unwrap();
        st.advance_to(T_END).unwrap();
        let names = vec!["theta".to_string(), "biceps.force".to_string()];
        let rows = st.solution().sample(&times, &names).unwrap();
        write(&dir.join("elbow.ref.csv"), &names, &times, &rows);
        // A ramp of F_ce1 (0 -> 40 N at 1 s -> 0 at 2 s) sampled at each
        // communication point and held over the step (Inputs::Held per
        // step: an Inputs::Table with hold would let the last Dopri5 stage
        // of each step see the next row).
        let ramp = |t: f64| 40.0 * (1.0 - (t - 1.0).abs());
        let mut st = Stepper::new(
            &ev,
            None,
            0.0,
            None,
            Inputs::Held(vec![0.0, 0.0]),
            Method::default(),
        )
        .unwrap();
        let mut rows = vec![vec![st.state()[0]]];
        for w in times.windows(2) {
            st.set_inputs(Inputs::Held(vec![ramp(w[0]), 0.0]));
            st.advance_to(w[1]).unwrap();
            rows.push(vec![st.state()[0]]);
        }
        let names = vec!["theta".to_string()];
        write(&dir.join("elbow_ramp.ref.csv"), &names, &times, &rows);
        dir
    })
}

fn write(path: &Path, names: &[String], times: &[f64], rows: &[Vec<f64>]) {
    let mut f = std::fs::File::create(path).unwrap();
    sim::csv::write(&mut f, names, times, rows).unwrap();
}

fn interop(check: &str, envs: &[(&str, &Path)]) {
    let py = common::python();
    let script = common::root().join("tests/python/interop.py");
    let mut cmd = Command::new(&py);
    cmd.arg(&script).arg(check).arg(prepared());
    for (k, v) in envs {
        cmd.env(k, v);
    }
    let out = cmd.output().expect("run python");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "interop.py {check} failed:\n{text}");
}

#[test]
#[ignore = "needs fmpy"]
fn fmpy_validate_reports_no_problem() {
    interop("validate", &[]);
}

#[test]
#[ignore = "needs fmpy"]
fn fmpy_calls_all_return_ok_and_start_values_written_back_change_nothing() {
    interop("calls", &[]);
}

#[test]
#[ignore = "needs fmpy"]
fn fmpy_simulate_matches_msk_simulate() {
    interop("simulate", &[]);
}

#[test]
#[ignore = "needs fmu-manipulation-toolbox"]
fn fmutool_check_reports_no_error() {
    interop("fmutool", &[]);
}

/// fmi-sim is installed by .ci/setup into ~/.cache/msk-tools (MSK_FMI_SIM, set by .ci/test).
#[test]
#[ignore = "needs fmi-sim"]
fn fmi_sim_simulates_the_elbow() {
    let exe = std::env::var_os("MSK_FMI_SIM")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(std::env::var("HOME").unwrap_or_default())
                .join(".cache/msk-tools/bin/fmi-sim")
        });
    assert!(
        exe.is_file(),
        "fmi-sim is missing at {} (.ci/setup installs it)",
        exe.display()
    );
    interop("fmisim", &[("MSK_FMI_SIM", &exe)]);
}
