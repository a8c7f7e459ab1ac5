//! Running `msk` commands inside another program (the Python API): the
//! command's standard output is captured instead of printed, and the model
//! file may be given as text (a model shipped to a worker that lacks the
//! file), so results and errors are exactly those of the command line. The
//! caller may also receive the progress of long commands (`fit`,
//! `diagnose`) to draw it its own way.

use super::Cli;
use crate::diag::{Error, Result, Source};
use crate::progress::Progress;
use clap::Parser;
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::Arc;

thread_local! {
    /// Standard output of the command running on this thread, when captured.
    static CAPTURED: RefCell<Option<String>> = const { RefCell::new(None) };
    /// The model text to use for this path instead of reading the file.
    static MODEL: RefCell<Option<(PathBuf, String)>> = const { RefCell::new(None) };
    /// Where the running command's progress goes instead of a spinner.
    static PROGRESS: RefCell<Option<Progress>> = const { RefCell::new(None) };
}

/// Restores the thread's state when the command returns or unwinds.
struct Reset;

impl Drop for Reset {
    fn drop(&mut self) {
        CAPTURED.with(|c| c.borrow_mut().take());
        MODEL.with(|m| m.borrow_mut().take());
        PROGRESS.with(|p| p.borrow_mut().take());
    }
}

/// Runs `msk ARGS...` (without the program name) and returns what it wrote
/// to standard output. `model` gives the text of the model file named in
/// the arguments; without it the file is read. `progress` receives the
/// progress of a `fit` or `diagnose` (whatever stderr is).
pub fn run_captured(
    args: &[String],
    model: Option<(PathBuf, String)>,
    progress: Option<Progress>,
) -> Result<String> {
    let cli = parse(args)?;
    with_model(model, || {
        PROGRESS.with(|p| *p.borrow_mut() = progress);
        CAPTURED.with(|c| *c.borrow_mut() = Some(String::new()));
        super::run(cli)?;
        Ok(CAPTURED.with(|c| c.borrow_mut().take()).unwrap_or_default())
    })
}

/// Parses `msk ARGS...` (without the program name); a usage error is an
/// error carrying clap's message.
pub fn parse(args: &[String]) -> Result<Cli> {
    let argv = std::iter::once("msk".to_string()).chain(args.iter().cloned());
    Cli::try_parse_from(argv).map_err(|e| Error::msg(e.render().to_string().trim_end().to_string()))
}

/// Runs `f` with `model` as the text of its model file (see `read_model`).
pub fn with_model<T>(model: Option<(PathBuf, String)>, f: impl FnOnce() -> Result<T>) -> Result<T> {
    let _reset = Reset;
    MODEL.with(|m| *m.borrow_mut() = model);
    f()
}

/// The `msk` program: parses `argv` (program name first), runs the command
/// and returns the exit status, printing errors to stderr (design.md: every
/// error, command-line misuse included, exits with 1).
pub fn main<I, T>(argv: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(argv) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 1 } else { 0 };
        }
    };
    match super::run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprint!("{}", e.render());
            1
        }
    }
}

/// The progress receiver `run_captured` was given, if any.
pub(super) fn progress() -> Option<Progress> {
    PROGRESS.with(|p| p.borrow().clone())
}

/// Appends to the captured output; false when output is not captured.
pub(super) fn capture(text: &str) -> bool {
    CAPTURED.with(|c| match c.borrow_mut().as_mut() {
        Some(buf) => {
            buf.push_str(text);
            true
        }
        None => false,
    })
}

/// The model file as a source: the text given to `run_captured` for this
/// path, else the file's contents.
pub fn read_model(path: &Path) -> Result<Arc<Source>> {
    let given = MODEL.with(|m| {
        m.borrow()
            .as_ref()
            .filter(|(p, _)| p == path)
            .map(|(_, t)| t.clone())
    });
    let text = match given {
        Some(t) => t,
        None => std::fs::read_to_string(path)
            .map_err(|e| Error::msg(format!("{}: cannot read: {e}", path.display())))?,
    };
    Ok(Source::new(path.display().to_string(), text))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    fn repo(path: &str) -> String {
        format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))
    }

    #[test]
    fn a_fit_reports_its_progress_to_the_receiver_and_prints_nothing_else() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let log = seen.clone();
        let p = Progress::new(move |u| log.lock().unwrap().push(format!("{u:?}")));
        let args: Vec<String> = [
            "fit",
            &repo("models/elbow.msk"),
            "--subject",
            "P2",
            "--estimate",
            "k_m1",
            "--data",
            &format!("{}@exp2", repo("models/data/elbow_P2_exp2.csv")),
            "--json",
        ]
        .map(String::from)
        .to_vec();
        let out = run_captured(&args, None, Some(p)).unwrap();
        let fit: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(fit["parameters"]["k_m1"]["value"].as_f64().unwrap() > 0.0);
        let seen = seen.lock().unwrap();
        assert!(
            seen.iter().any(|u| u.contains("simulations")),
            "no progress message in {seen:?}"
        );
        assert_eq!(seen.last().map(String::as_str), Some("Finished"));
        // The receiver is the command's only: the next command has none.
        assert!(progress().is_none());
    }
}
