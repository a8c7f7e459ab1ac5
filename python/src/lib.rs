//! `msk._msk`: the compiled part of the `msk` Python package. Every call
//! runs the library code of the matching `msk` command (src/cli) with the
//! model text handed over from Python, so results and error messages are
//! those of the command line. The Python layer (python/msk) turns them into
//! result objects and numpy arrays.

use msk::cli::{self, Command, inproc};
use msk::diag::Error;
use msk::fmi::package;
use msk::progress::{Progress, Update};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

/// The model file as Python holds it: the name it is known by (used in
/// messages and to match the arguments) and its text.
type ModelText = Option<(String, String)>;

fn model_arg(model: ModelText) -> Option<(PathBuf, String)> {
    model.map(|(name, text)| (PathBuf::from(name), text))
}

/// An msk error as `msk.MskError(rendered diagnostic, location)`.
fn to_py(py: Python<'_>, e: &Error) -> PyErr {
    let rendered = e.render();
    let rendered = if rendered.trim().is_empty() {
        e.to_string()
    } else {
        rendered
    };
    let made = py
        .import("msk._errors")
        .and_then(|m| m.getattr("MskError"))
        .and_then(|cls| cls.call1((rendered.trim_end().to_string(), e.location())));
    match made {
        Ok(obj) => PyErr::from_value(obj),
        Err(err) => err,
    }
}

/// A fit's progress as calls of the Python callable `f(kind, value)`:
/// ("message", str), ("position", int), ("inc", int), ("finished", None).
/// An exception in `f` is printed and otherwise ignored: drawing progress
/// must not end the computation.
fn progress_to(f: Py<PyAny>) -> Progress {
    Progress::new(move |u| {
        Python::attach(|py| {
            let called = match u {
                Update::Message(m) => f.call1(py, ("message", m)),
                Update::Position(n) => f.call1(py, ("position", n)),
                Update::Inc(n) => f.call1(py, ("inc", n)),
                Update::Finished => f.call1(py, ("finished", py.None())),
            };
            if let Err(e) = called {
                e.print(py);
            }
        })
    })
}

/// Runs `msk ARGS...` and returns its standard output (the `--json` text
/// for the commands that have it). The GIL is released meanwhile; a
/// `progress` callable receives the progress of `fit` and `diagnose`.
#[pyfunction]
#[pyo3(signature = (args, model=None, progress=None))]
fn run(
    py: Python<'_>,
    args: Vec<String>,
    model: ModelText,
    progress: Option<Py<PyAny>>,
) -> PyResult<String> {
    let progress = progress.map(progress_to);
    py.detach(|| inproc::run_captured(&args, model_arg(model), progress))
        .map_err(|e| to_py(py, &e))
}

/// `msk simulate ARGS...` without the CSV: (column names, times, values with
/// one row per time, warnings).
#[pyfunction]
#[pyo3(signature = (args, model=None))]
#[allow(clippy::type_complexity)]
fn simulate<'py>(
    py: Python<'py>,
    args: Vec<String>,
    model: ModelText,
) -> PyResult<(
    Vec<String>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Vec<String>,
)> {
    let mut argv = vec!["simulate".to_string()];
    argv.extend(args);
    let out = py.detach(|| {
        let Command::Simulate(a) = inproc::parse(&argv)?.command else {
            return Err(Error::msg(
                "simulate: the arguments are not a simulate command",
            ));
        };
        inproc::with_model(model_arg(model), || cli::simulate_table(&a))
    });
    let (names, run) = out.map_err(|e| to_py(py, &e))?;
    let times = PyArray1::from_vec(py, run.times);
    let values = if run.rows.is_empty() {
        PyArray2::zeros(py, [0, names.len()], false)
    } else {
        PyArray2::from_vec2(py, &run.rows)
            .map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?
    };
    Ok((names, times, values, run.warnings))
}

/// `msk build`: writes the FMU and returns what was written (guid,
/// model_identifier, n_variables, bytes, warnings).
#[pyfunction]
#[pyo3(signature = (file, out, subject=None, experiment=None, model=None))]
fn build_fmu<'py>(
    py: Python<'py>,
    file: String,
    out: PathBuf,
    subject: Option<String>,
    experiment: Option<String>,
    model: ModelText,
) -> PyResult<Bound<'py, PyDict>> {
    let built = py
        .detach(|| {
            inproc::with_model(model_arg(model), || {
                let opts = msk::compile::Options {
                    subject,
                    experiment,
                    sets: vec![],
                };
                let c = cli::compile_file(file.as_ref(), &opts)?;
                package::build_with(&c.model, &package::load_runtime()?, &out)
            })
        })
        .map_err(|e| to_py(py, &e))?;
    let d = PyDict::new(py);
    d.set_item("path", out)?;
    d.set_item("guid", built.guid)?;
    d.set_item("model_identifier", built.model_identifier)?;
    d.set_item("n_variables", built.n_variables)?;
    d.set_item("bytes", built.bytes)?;
    d.set_item("warnings", built.warnings)?;
    Ok(d)
}

/// The model's subjects, experiments and compiled sizes, as JSON (what
/// `msk check` counts in its summary line).
#[pyfunction]
#[pyo3(signature = (file, subject=None, model=None))]
fn model_info(
    py: Python<'_>,
    file: String,
    subject: Option<String>,
    model: ModelText,
) -> PyResult<String> {
    py.detach(|| {
        inproc::with_model(model_arg(model), || {
            let c = msk::compile::compile(
                &inproc::read_model(file.as_ref())?,
                &msk::compile::Options {
                    subject,
                    ..Default::default()
                },
            )?;
            let m = &c.model;
            let names = |v: Vec<String>| serde_json::Value::from(v);
            let info = serde_json::json!({
                "model": m.name,
                "subjects": names(c.subjects.clone()),
                "experiments": names(c.experiments.clone()),
                "states": names(m.states.iter().map(|s| s.name.clone()).collect()),
                "inputs": m.inputs.len(),
                "params": names(m.params.iter().map(|p| p.name.clone()).collect()),
                "outputs": names(m.outputs.clone()),
                "switches": m.switches.len(),
                "warnings": names(c.warnings.iter().map(|w| w.message.clone()).collect()),
            });
            Ok(info.to_string())
        })
    })
    .map_err(|e| to_py(py, &e))
}

/// Whether this build carries the FMU runtime inside it.
#[pyfunction]
fn fmu_runtime_bytes() -> PyResult<usize> {
    Ok(package::load_runtime().map(|b| b.len()).unwrap_or(0))
}

/// The `msk` command line (the `msk` script of the wheel): returns the exit status.
#[pyfunction]
fn main(py: Python<'_>, argv: Vec<String>) -> i32 {
    py.detach(|| inproc::main(argv))
}

#[pymodule]
fn _msk(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // The runtime of the wheel, linked for its glibc floor (python/build.rs).
    #[cfg(msk_wheel_runtime)]
    package::provide_runtime(include_bytes!(concat!(env!("OUT_DIR"), "/libmsk_fmu.so")));
    m.add("__version__", msk::VERSION)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(build_fmu, m)?)?;
    m.add_function(wrap_pyfunction!(model_info, m)?)?;
    m.add_function(wrap_pyfunction!(fmu_runtime_bytes, m)?)?;
    m.add_function(wrap_pyfunction!(main, m)?)?;
    Ok(())
}
