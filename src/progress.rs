//! Progress of long computations (`fit`, `diagnose`), reported through a
//! callback that the caller provides: the library never draws. The command
//! line turns the updates into a spinner on a terminal's stderr.

use std::sync::Arc;

/// One change of the progress a computation reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Update<'a> {
    /// What it is doing now.
    Message(&'a str),
    /// How many units of work (simulations, refits) are done.
    Position(u64),
    /// That many more units are done.
    Inc(u64),
    /// It is over: a display may clear itself.
    Finished,
}

/// A receiver of updates, cheap to clone and shareable across threads.
#[derive(Clone)]
pub struct Progress(Arc<dyn Fn(Update<'_>) + Send + Sync>);

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Progress(..)")
    }
}

impl Progress {
    pub fn new(f: impl Fn(Update<'_>) + Send + Sync + 'static) -> Progress {
        Progress(Arc::new(f))
    }
    pub fn set_message(&self, message: impl AsRef<str>) {
        (self.0)(Update::Message(message.as_ref()))
    }
    pub fn set_position(&self, n: u64) {
        (self.0)(Update::Position(n))
    }
    pub fn inc(&self, n: u64) {
        (self.0)(Update::Inc(n))
    }
    pub fn finish_and_clear(&self) {
        (self.0)(Update::Finished)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn updates_reach_the_callback_in_order() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let log = seen.clone();
        let p = Progress::new(move |u| log.lock().unwrap().push(format!("{u:?}")));
        p.set_message("fit");
        p.set_position(3);
        p.clone().inc(2);
        p.finish_and_clear();
        assert_eq!(
            *seen.lock().unwrap(),
            ["Message(\"fit\")", "Position(3)", "Inc(2)", "Finished"]
        );
    }
}
