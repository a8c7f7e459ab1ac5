//! Syntax errors that name what is really there: a non-breaking space is
//! not "end of file".

use msk::compile::{Options, compile};
use msk::diag::Source;

fn error_of(text: &str) -> String {
    compile(&Source::new("m.msk", text), &Options::default())
        .err()
        .map(|e| e.render())
        .unwrap_or_else(|| panic!("accepted:\n{text}"))
}

#[test]
fn a_non_breaking_space_is_named() {
    let e = error_of("model m\ngravity\u{a0}9.81 m/s^2 down\n");
    assert!(e.contains("a non-breaking space (U+00A0)"), "{e}");
    assert!(e.contains("m.msk:2:8"), "{e}");
    assert!(e.contains("replace it with a plain space"), "{e}");
    assert!(!e.contains("end of file"), "{e}");
}

#[test]
fn the_end_of_the_file_is_named_as_such() {
    let e = error_of("model m\ngravity");
    assert!(e.contains("found end of file"), "{e}");
}
