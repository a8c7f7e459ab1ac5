//! A compiled-model session: one model source, parsed once, and each
//! variant of it (subject, experiment, `--set` values) compiled once and
//! kept. `ident`, `fit`, `diagnose` and `mvc` take a session instead of
//! source text, so they read only the IR (and, for the text edits of
//! `diagnose` and `mvc --write`, the parsed file) and never drive the parser.

use super::{Compiled, Options};
use crate::diag::{Error, Result, Source};
use crate::syntax::{self, ast::File};
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// A model source with its parse and its compiled variants.
pub struct Session {
    source: Arc<Source>,
    file: File,
    /// Compiled variants by their options. Failures are not kept: they are
    /// reported once, by the caller that asked.
    compiled: Mutex<HashMap<Options, Arc<Compiled>>>,
}

impl std::fmt::Debug for Session {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Session")
            .field("source", &self.source.name)
            .finish_non_exhaustive()
    }
}

impl Session {
    /// Parses `source`; a syntax error is the error of the session.
    pub fn new(source: Arc<Source>) -> Result<Session> {
        let file = syntax::parse(&source)?;
        Ok(Session {
            source,
            file,
            compiled: Mutex::new(HashMap::new()),
        })
    }

    /// Parses source text named `name` (a path, shown in diagnostics).
    pub fn from_text(name: impl Into<String>, text: impl Into<String>) -> Result<Session> {
        Session::new(Source::new(name, text))
    }

    /// Reads and parses a `.msk` file.
    pub fn from_path(path: &Path) -> Result<Session> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::msg(format!("{}: cannot read: {e}", path.display())))?;
        Session::from_text(path.display().to_string(), text)
    }

    pub fn source(&self) -> &Arc<Source> {
        &self.source
    }

    /// The parsed file (for edits of the text: its spans index `source`).
    pub fn file(&self) -> &File {
        &self.file
    }

    /// The names of the subjects, in declaration order.
    pub fn subjects(&self) -> Vec<String> {
        self.file
            .subjects
            .iter()
            .map(|s| s.name.name.clone())
            .collect()
    }

    /// The names of the experiments, in declaration order.
    pub fn experiments(&self) -> Vec<String> {
        self.file
            .experiments
            .iter()
            .map(|e| e.name.name.clone())
            .collect()
    }

    /// The model compiled with `opts`, compiled on first use.
    pub fn compile(&self, opts: &Options) -> Result<Arc<Compiled>> {
        if let Some(c) = self.lock().get(opts) {
            return Ok(c.clone());
        }
        // Compiled outside the lock: variants compile in parallel, and a
        // race only compiles one twice.
        let c = Arc::new(super::compile_parsed(&self.source, &self.file, opts)?);
        Ok(self.lock().entry(opts.clone()).or_insert(c).clone())
    }

    /// The variant for a subject, an experiment and `--set` values.
    pub fn variant(
        &self,
        subject: Option<&str>,
        experiment: Option<&str>,
        sets: &[crate::syntax::Assignment],
    ) -> Result<Arc<Compiled>> {
        self.compile(&Options {
            subject: subject.map(str::to_string),
            experiment: experiment.map(str::to_string),
            sets: sets.to_vec(),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<Options, Arc<Compiled>>> {
        // A panic while holding the lock cannot leave the map half-written
        // (one insert), so a poisoned lock is still a good cache.
        self.compiled.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PENDULUM: &str = include_str!("../../models/pendulum.msk");

    #[test]
    fn a_variant_compiles_once() {
        let s = Session::from_text("pendulum.msk", PENDULUM).unwrap();
        let a = s.variant(None, None, &[]).unwrap();
        let b = s.variant(None, None, &[]).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
        let c = s
            .variant(
                None,
                None,
                &[crate::syntax::parse_assignment("l_com=0.1m").unwrap()],
            )
            .unwrap();
        assert!(!Arc::ptr_eq(&a, &c));
        assert_eq!(
            c.model.params[c.model.param_index("l_com").unwrap()].value,
            0.1
        );
    }

    #[test]
    fn a_syntax_error_is_the_session_error() {
        let e = Session::from_text("bad.msk", "model (").unwrap_err();
        assert_eq!(
            e.location().as_deref().map(|l| l.starts_with("bad.msk:1:")),
            Some(true)
        );
    }
}
