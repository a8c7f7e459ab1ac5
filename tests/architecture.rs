//! The layering invariants of docs/architecture.md, checked on the source:
//! a module that breaks one fails here with the file and line.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("read src") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Each `.rs` file under src/ as (path relative to src/, its text up to
/// its unit tests: a `#[cfg(test)]` module may use anything).
fn files() -> Vec<(String, String)> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut paths = Vec::new();
    sources(&src, &mut paths);
    paths.sort();
    assert!(
        paths.len() > 20,
        "found only {} files under src/",
        paths.len()
    );
    paths
        .into_iter()
        .map(|p| {
            let rel = p
                .strip_prefix(&src)
                .expect("under src")
                .to_string_lossy()
                .replace('\\', "/");
            let text = std::fs::read_to_string(&p).expect("read");
            let code = text.split("#[cfg(test)]").next().unwrap_or("").to_string();
            (rel, code)
        })
        .collect()
}

/// Lines of `text` (1-based numbers) that are code, not comments, and
/// contain one of `needles`.
fn offending(text: &str, needles: &[&str]) -> Vec<(usize, String)> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim_start().starts_with("//"))
        .filter(|(_, l)| needles.iter().any(|n| l.contains(n)))
        .map(|(i, l)| (i + 1, l.trim().to_string()))
        .collect()
}

fn in_any(rel: &str, prefixes: &[&str]) -> bool {
    prefixes.iter().any(|p| rel.starts_with(p))
}

/// Calls of the `.msk` parser: `syntax::parse(` (and the grammar itself).
const PARSER: &[&str] = &["syntax::parse(", "MskParser", "pest::", "pest_derive"];

#[test]
fn only_the_compiler_parses_msk_text() {
    let mut bad = Vec::new();
    for (rel, text) in files() {
        if in_any(&rel, &["syntax/", "compile/"]) {
            continue;
        }
        for (line, code) in offending(&text, PARSER) {
            bad.push(format!("src/{rel}:{line}: {code}"));
        }
    }
    assert!(
        bad.is_empty(),
        "only src/compile (through compile::session::Session) may call the .msk parser; \
         take a Session or a Compiled instead:\n{}",
        bad.join("\n")
    );
}

/// Use of the syntax tree (anything of `syntax::ast` but its spans).
fn ast_uses(text: &str) -> Vec<(usize, String)> {
    offending(text, &["syntax::ast", "ast::"])
        .into_iter()
        .filter(|(_, l)| {
            let rest = l.replace("syntax::ast::Span", "").replace("ast::Span", "");
            rest.contains("ast::")
        })
        .collect()
}

#[test]
fn only_the_compiler_and_the_edits_see_the_syntax_tree() {
    // The edits of model text (diagnose's effects, the fitted curve that
    // `msk mvc --write` declares) read the parsed file a Session holds; the
    // command line reports on it. Nothing else sees the AST.
    let allowed = [
        "syntax/",
        "compile/",
        "cli/",
        "diagnose/effects.rs",
        // `mvc::write_fitted`, the edit that declares a fitted curve.
        "mvc/mod.rs",
    ];
    let mut bad = Vec::new();
    for (rel, text) in files() {
        if in_any(&rel, &allowed) {
            continue;
        }
        for (line, code) in ast_uses(&text) {
            bad.push(format!("src/{rel}:{line}: {code}"));
        }
    }
    assert!(
        bad.is_empty(),
        "downstream of the compiler only the IR is read:\n{}",
        bad.join("\n")
    );
}

#[test]
fn the_engine_layers_do_not_reach_up() {
    // ir, eval and sim are what the FMU runtime links: they read the IR
    // only, and know nothing of fitting, identifiability, data or the CLI.
    let upper = [
        "crate::cli",
        "crate::fit",
        "crate::ident",
        "crate::diagnose",
        "crate::mvc",
        "crate::report",
        "crate::data",
        "crate::compile",
        "crate::syntax",
        "crate::session",
        "indicatif",
        "plotters",
    ];
    let mut bad = Vec::new();
    for (rel, text) in files() {
        if !in_any(&rel, &["ir/", "eval/", "sim/"]) {
            continue;
        }
        for (line, code) in offending(&text, &upper) {
            bad.push(format!("src/{rel}:{line}: {code}"));
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn only_the_command_line_draws_or_shows_progress() {
    // Library stages return data; plots and progress bars are the CLI's
    // (and the demo report's, which lives under cli).
    let drawing = [
        "indicatif",
        "plotters",
        "report::plot",
        "eprintln!",
        "eprint!",
    ];
    let mut bad = Vec::new();
    for (rel, text) in files() {
        // fmi::package builds the FMU runtime with cargo and says so on
        // stderr (docs/architecture.md, invariant 4).
        if in_any(&rel, &["cli/", "report/", "main.rs", "fmi/package.rs"]) {
            continue;
        }
        for (line, code) in offending(&text, &drawing) {
            bad.push(format!("src/{rel}:{line}: {code}"));
        }
    }
    assert!(
        bad.is_empty(),
        "a library stage draws or prints; give it a callback from the CLI:\n{}",
        bad.join("\n")
    );
}

#[test]
fn the_checker_finds_a_violation() {
    // The scan itself: a parser call in a downstream module is caught.
    let text = "fn f() {\n    let file = crate::syntax::parse(&src)?;\n}\n";
    assert_eq!(offending(text, PARSER).len(), 1);
    assert!(offending("// crate::syntax::parse( in a comment\n", PARSER).is_empty());
    assert_eq!(ast_uses("use crate::syntax::ast::{File, Span};\n").len(), 1);
    assert!(ast_uses("use crate::syntax::ast::Span;\n").is_empty());
}
