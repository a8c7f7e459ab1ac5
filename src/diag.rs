//! Diagnostics: every error or warning msk reports, with where it happened.
//!
//! A diagnostic about a `.msk` file carries a byte span into that file and
//! is rendered rustc-style by miette (file:line:column, the source line, a
//! caret under the offending text, an optional hint). Diagnostics about
//! other inputs (a CSV row, a `--set` value, an FMU variable) name their
//! location in the message itself.

use crate::syntax::ast::Span;
use miette::{
    GraphicalReportHandler, GraphicalTheme, LabeledSpan, MietteDiagnostic, NamedSource,
    Severity as MSeverity,
};
use std::fmt;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    Error,
    Warning,
}

/// A source file as read: its name for messages and its text.
#[derive(Debug, PartialEq)]
pub struct Source {
    pub name: String,
    pub text: String,
}

impl Source {
    pub fn new(name: impl Into<String>, text: impl Into<String>) -> Arc<Source> {
        Arc::new(Source {
            name: name.into(),
            text: text.into(),
        })
    }

    /// 1-based line and column (in characters) of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text[..floor_char_boundary(&self.text, offset)];
        let line = before.matches('\n').count() + 1;
        let col = before
            .rsplit('\n')
            .next()
            .map(|l| l.chars().count())
            .unwrap_or(0)
            + 1;
        (line, col)
    }
}

fn floor_char_boundary(s: &str, mut i: usize) -> usize {
    while i > 0 && !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    pub severity: Severity,
    pub message: String,
    pub span: Option<Span>,
    /// Short text shown under the caret.
    pub label: Option<String>,
    pub help: Option<String>,
}

impl Diagnostic {
    pub fn error(message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            severity: Severity::Error,
            message: message.into(),
            span: None,
            label: None,
            help: None,
        }
    }
    pub fn warning(message: impl Into<String>) -> Diagnostic {
        Diagnostic {
            severity: Severity::Warning,
            ..Diagnostic::error(message)
        }
    }
    pub fn at(mut self, span: Span) -> Diagnostic {
        self.span = Some(span);
        self
    }
    pub fn label(mut self, label: impl Into<String>) -> Diagnostic {
        self.label = Some(label.into());
        self
    }
    pub fn help(mut self, help: impl Into<String>) -> Diagnostic {
        self.help = Some(help.into());
        self
    }
    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// A failure: one or more diagnostics, at least one an error, with the file
/// they refer to when there is one. This is the error type of the library.
#[derive(Clone, Debug)]
pub struct Error {
    pub source: Option<Arc<Source>>,
    pub diagnostics: Vec<Diagnostic>,
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An error about an input that is not a `.msk` file; `message` names
    /// the location itself.
    pub fn msg(message: impl Into<String>) -> Error {
        Error {
            source: None,
            diagnostics: vec![Diagnostic::error(message)],
        }
    }

    pub fn with_help(mut self, help: impl Into<String>) -> Error {
        if let Some(d) = self.diagnostics.last_mut() {
            d.help = Some(help.into());
        }
        self
    }

    pub fn in_source(source: &Arc<Source>, diagnostics: Vec<Diagnostic>) -> Error {
        Error {
            source: Some(source.clone()),
            diagnostics,
        }
    }

    /// The first error's message (what tests and one-line summaries use).
    pub fn message(&self) -> &str {
        self.diagnostics
            .iter()
            .find(|d| d.is_error())
            .map(|d| d.message.as_str())
            .unwrap_or("")
    }

    /// `file:line:column` of the first error, when it has a span.
    pub fn location(&self) -> Option<String> {
        let src = self.source.as_ref()?;
        let d = self.diagnostics.iter().find(|d| d.is_error())?;
        let (l, c) = src.line_col(d.span?.start);
        Some(format!("{}:{l}:{c}", src.name))
    }

    /// Renders all diagnostics for a terminal.
    pub fn render(&self) -> String {
        render_all(self.source.as_deref(), &self.diagnostics)
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.location() {
            Some(loc) => write!(f, "{loc}: {}", self.message()),
            None => write!(f, "{}", self.message()),
        }
    }
}

impl std::error::Error for Error {}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Error {
        Error::msg(e.to_string())
    }
}

/// Renders diagnostics rustc-style: a `severity: file:line:col: message`
/// headline (easy to grep), then miette's snippet with a caret and hint.
pub fn render_all(source: Option<&Source>, diagnostics: &[Diagnostic]) -> String {
    let handler =
        GraphicalReportHandler::new_themed(GraphicalTheme::unicode_nocolor()).with_context_lines(1);
    let mut out = String::new();
    for d in diagnostics {
        let kind = match d.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        match (source, d.span) {
            (Some(src), Some(span)) => {
                let (l, c) = src.line_col(span.start);
                out.push_str(&format!("{kind}: {}:{l}:{c}: {}\n", src.name, d.message));
                let mut md =
                    MietteDiagnostic::new(d.message.clone()).with_severity(match d.severity {
                        Severity::Error => MSeverity::Error,
                        Severity::Warning => MSeverity::Warning,
                    });
                let len = span.end.saturating_sub(span.start).max(1);
                let start = span.start.min(src.text.len());
                let len = len
                    .min(src.text.len().saturating_sub(start))
                    .max(usize::from(start < src.text.len()));
                // A label that only repeats the message says nothing new.
                let label = d.label.clone().filter(|l| *l != d.message);
                md = md.with_label(LabeledSpan::new(label, start, len));
                if let Some(h) = &d.help {
                    md = md.with_help(h.clone());
                }
                let report = miette::Report::new(md)
                    .with_source_code(NamedSource::new(src.name.clone(), src.text.clone()));
                let mut s = String::new();
                if handler.render_report(&mut s, report.as_ref()).is_ok() {
                    out.push_str(without_headline(&s));
                }
            }
            _ => {
                out.push_str(&format!("{kind}: {}\n", d.message));
                if let Some(h) = &d.help {
                    out.push_str(&format!("  help: {h}\n"));
                }
            }
        }
    }
    out
}

/// miette's report without its own headline (the message, wrapped, after
/// `×` or `⚠`): the `severity: file:line:col: message` line above already
/// says it, so the report starts at the snippet.
fn without_headline(report: &str) -> &str {
    match report.find('╭') {
        Some(i) => {
            let line_start = report[..i].rfind('\n').map_or(0, |j| j + 1);
            &report[line_start..]
        }
        None => report,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column() {
        let s = Source::new("a.msk", "model a\n  gravity 1 m\n");
        assert_eq!(s.line_col(0), (1, 1));
        assert_eq!(s.line_col(10), (2, 3));
    }

    #[test]
    fn renders_caret_and_location() {
        let s = Source::new("a.msk", "model a\nparam k = 3 kg\n");
        let d = Diagnostic::error("unit mismatch")
            .at(Span::new(18, 22))
            .label("kg")
            .help("use N/m");
        let text = render_all(Some(&s), &[d]);
        assert!(text.contains("a.msk:2:11"), "{text}");
        assert!(text.contains("help"), "{text}");
        assert_eq!(text.matches("unit mismatch").count(), 1, "{text}");
    }

    #[test]
    fn the_message_is_said_once_with_a_label_that_repeats_it() {
        let s = Source::new("a.msk", "model a\nparam k = 3 kg\n");
        let long = "a long message ".repeat(20);
        let d = Diagnostic::warning(long.trim())
            .at(Span::new(18, 22))
            .label(long.trim());
        let text = render_all(Some(&s), &[d]);
        assert_eq!(text.matches("a long message").count(), 20, "{text}");
        assert!(text.starts_with("warning: a.msk:2:11: a long"), "{text}");
        assert!(text.contains("param k = 3 kg"), "{text}");
    }
}
