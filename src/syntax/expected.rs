//! What a syntax error expected, said in a few words: the tokens pest
//! tried at the farthest point it reached (its detailed error tracking,
//! switched on only to explain an error), with the keywords that start a
//! kind of statement named as that kind ("a joint property") instead of
//! listed one by one.

use super::{MskParser, Rule};
use pest::Parser;
use pest::error::Error as PestError;

/// Keywords that start one kind of statement, and how to name the kind.
const GROUPS: [(&str, &[&str]); 6] = [
    (
        "a declaration (param, estimate, segment, joint, muscle, input, output, ...)",
        &[
            "gravity",
            "param",
            "estimate",
            "let",
            "subject",
            "segment",
            "joint",
            "muscle",
            "input",
            "output",
            "sensor",
            "experiment",
        ],
    ),
    (
        "a segment property (mass, com, inertia, load, drag, check)",
        &["mass", "com", "check", "inertia", "load", "drag"],
    ),
    (
        "a joint property (coordinate, range, damping, friction, limit, torque, spring, ...)",
        &[
            "coordinate",
            "offset",
            "axis",
            "range",
            "damping",
            "friction",
            "limit",
            "torque",
            "spring",
            "passive",
            "flexion",
        ],
    ),
    (
        "a muscle property (path, tendon, rest, spring, damper, contractile, ...)",
        &[
            "path",
            "tendon",
            "rest",
            "spring",
            "series",
            "damper",
            "contractile",
            "tone",
            "flexes",
            "extends",
        ],
    ),
    (
        "a contractile option (max, force_length, force_velocity, activation)",
        &["max", "force_length", "force_velocity", "activation"],
    ),
    ("an operator", &["+", "-", "*", "/", "^"]),
];

/// Where the parse of `text` stopped and what would have let it go on,
/// each alternative readable (`->`, "a joint property (...)", "a name").
pub(super) fn expected(text: &str) -> Option<(usize, Vec<String>)> {
    pest::set_error_detail(true);
    let parsed = MskParser::parse(Rule::file, text);
    pest::set_error_detail(false);
    let e: PestError<Rule> = parsed.err()?;
    let attempts = e.parse_attempts()?;
    let mut tokens: Vec<String> = attempts
        .expected_tokens()
        .into_iter()
        .map(|t| t.to_string())
        .filter(|t| !is_class(t) && !is_layout(t))
        .collect();
    // Whole rules tried at that point (a name, a value) count too.
    let mut rules: Vec<String> = attempts
        .call_stacks()
        .iter()
        .filter_map(|c| c.deepest.get_rule().copied().or(c.parent))
        .filter_map(rule_name)
        .collect();
    tokens.sort();
    tokens.dedup();
    // The first characters of a number or a name, a parenthesis, a sign:
    // where a value may start.
    let starts_value = ["(", "-", ".", "_"];
    if tokens
        .iter()
        .filter(|t| starts_value.contains(&t.as_str()))
        .count()
        >= 2
    {
        tokens.retain(|t| !starts_value.contains(&t.as_str()));
        rules.push("a value".into());
    }
    let mut out = group(&tokens);
    rules.sort();
    rules.dedup();
    for r in rules {
        if !out.contains(&r) {
            out.push(r);
        }
    }
    // A unit word offered after a number is no alternative worth naming.
    let units: Vec<&str> = crate::units::atom_names().collect();
    out.retain(|s| !units.contains(&s.trim_matches('`')));
    // Where a value may start, `(`, `-` and a name are ways to write one.
    if out.iter().any(|s| s == "a value") {
        out.retain(|s| !matches!(s.as_str(), "`(`" | "`-`" | "a name"));
    }
    (!out.is_empty()).then_some((attempts.max_position, out))
}

/// A character class or built-in rule as pest prints it (`a..z`,
/// `BUILTIN_RULE`), not a token one could write.
fn is_class(t: &str) -> bool {
    let c: Vec<char> = t.chars().collect();
    t == "BUILTIN_RULE" || (c.len() == 4 && c[1] == '.' && c[2] == '.')
}

/// Whitespace and the comment sign: allowed everywhere, never missing.
fn is_layout(t: &str) -> bool {
    t.trim().is_empty() || t == "#"
}

/// The rules worth naming when they were tried whole.
fn rule_name(r: Rule) -> Option<String> {
    Some(
        match r {
            Rule::ident => "a name",
            Rule::number | Rule::quantity => "a value",
            Rule::string | Rule::string_inner => "a quoted string",
            Rule::EOI => "end of file",
            _ => return None,
        }
        .to_string(),
    )
}

/// Tokens with each group of keywords named as its kind; punctuation
/// first (it is most often what is missing).
fn group(tokens: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    let mut used = vec![false; tokens.len()];
    for (name, words) in GROUPS {
        let hits: Vec<usize> = (0..tokens.len())
            .filter(|&i| !used[i] && words.contains(&tokens[i].as_str()))
            .collect();
        if hits.len() >= 2 {
            for i in hits {
                used[i] = true;
            }
            out.push(name.to_string());
        }
    }
    let mut single: Vec<String> = (0..tokens.len())
        .filter(|&i| !used[i])
        .map(|i| format!("`{}`", tokens[i]))
        .collect();
    // Punctuation before keywords.
    single.sort_by_key(|t| t.chars().nth(1).is_some_and(|c| c.is_alphabetic()));
    single.extend(out);
    single
}

#[cfg(test)]
mod tests {
    use super::*;

    fn said(text: &str) -> (usize, Vec<String>) {
        expected(text).expect("a syntax error")
    }

    #[test]
    fn a_missing_arrow_is_the_one_token_expected() {
        let text = "model a\nsegment ground fixed\njoint j hinge ground b at 0 m { }\n";
        let (pos, what) = said(text);
        assert_eq!(&text[pos..pos + 1], "b");
        assert_eq!(what, vec!["`->`".to_string()]);
    }

    #[test]
    fn keywords_are_named_by_their_kind() {
        let text = "model a\nsegment b { mass 1 kg\njoint j hinge ground -> b { }\n";
        let (pos, what) = said(text);
        assert!(text[pos..].starts_with("joint"), "{}", &text[pos..]);
        assert!(what.contains(&"`}`".to_string()), "{what:?}");
        assert!(
            what.iter().any(|w| w.starts_with("a segment property")),
            "{what:?}"
        );
        assert!(!what.iter().any(|w| w == "`mass`"), "{what:?}");
    }
}
