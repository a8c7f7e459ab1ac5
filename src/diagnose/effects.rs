//! The effect library: each effect is a language construct added to the
//! model's source text (with an `estimate` for its new parameter), so the
//! augmented model is an ordinary `.msk` file that differs from the input
//! only by the added lines or words.
//!
//! Offered here: coulomb_friction (`friction` in a hinge), viscous_damping
//! (`damping` in a hinge that has none), quadratic_drag (`drag` in a
//! moving segment), sensor_offset and time_delay (a `sensor` reading the
//! measured quantity, or `offset`/`delay` added to one), gravity_tilt
//! (`gravity ... angle`), inertia_scale (a factor on a segment's inertia
//! value) and activation_dynamics (`activation` on a driven contractile
//! input). The other names of docs/design.md's library (joint_limit,
//! tendon_compliance, nonlinear_passive_stiffness) are not offered: see
//! `NOT_OFFERED`.

use crate::syntax::ast::{File, GravityDir, InertiaSpec, SegmentKind};

/// Library names of docs/design.md that this library does not add, and why.
pub const NOT_OFFERED: &[(&str, &str)] = &[
    (
        "joint_limit",
        "a new soft limit needs its angle as well as its stiffness; not offered automatically",
    ),
    (
        "tendon_compliance",
        "a compliant tendon in series with the muscle damper has a time constant b/k of microseconds: the explicit integrator cannot take it",
    ),
    (
        "nonlinear_passive_stiffness",
        "the language has no exponential muscle spring yet",
    ),
];

/// A new estimated parameter of an effect (bounds and guess in SI).
#[derive(Clone, Debug)]
pub struct NewParam {
    pub name: String,
    /// The unit it is declared in, and its SI factor.
    pub unit: String,
    pub factor: f64,
    pub lower: f64,
    pub upper: f64,
    pub guess: f64,
}

/// A candidate effect: the edited source and what was added.
#[derive(Clone, Debug)]
pub struct Candidate {
    pub effect: &'static str,
    /// What it is attached to (joint, segment, measured column, muscle).
    pub target: String,
    pub params: Vec<NewParam>,
    pub text: String,
    pub description: String,
}

/// Sizes used to choose bounds: a torque (gravity's largest), an angular
/// speed (the largest measured) of the motion.
#[derive(Clone, Copy, Debug)]
pub struct Scales {
    pub torque: f64,
    pub speed: f64,
}

/// A measured quantity: its name, dimension and the largest offset a
/// reading of it can plausibly carry (its largest magnitude plus its span
/// in the data, SI).
#[derive(Clone, Debug)]
pub struct Measured {
    pub name: String,
    pub dim: crate::units::Dim,
    pub offset_bound: f64,
}

impl Measured {
    /// From the data column `name` of dimension `dim`.
    pub fn new(name: &str, dim: crate::units::Dim, values: &[f64]) -> Measured {
        let (lo, hi) = values
            .iter()
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let b = hi.abs().max(lo.abs()) + (hi - lo);
        Measured {
            name: name.to_string(),
            dim,
            offset_bound: if b.is_finite() && b > 0.0 { b } else { 1.0 },
        }
    }
}

/// A number as the language reads it, to 4 significant digits.
pub fn num_text(v: f64) -> String {
    let r: f64 = format!("{v:.3e}").parse().unwrap_or(v);
    let s = format!("{r}");
    if s.len() > 12 { format!("{r:e}") } else { s }
}

fn ident_ok(name: &str, text: &str) -> String {
    // A fresh name: append a number while the text already has the word.
    let taken = |n: &str| {
        text.match_indices(n).any(|(i, _)| {
            let before = text[..i].chars().next_back();
            let after = text[i + n.len()..].chars().next();
            let word = |c: Option<char>| c.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_');
            !word(before) && !word(after)
        })
    };
    if !taken(name) {
        return name.to_string();
    }
    (2..)
        .map(|k| format!("{name}{k}"))
        .find(|n| !taken(n))
        .unwrap_or_default()
}

/// Start of the line containing byte `pos`.
fn line_start(text: &str, pos: usize) -> usize {
    text[..pos].rfind('\n').map(|i| i + 1).unwrap_or(0)
}

fn estimate_line(effect: &str, target: &str, p: &NewParam) -> String {
    format!(
        "# added by msk diagnose: {effect} ({target})\nestimate {} : {} in [{}, {}] guess {}\n",
        p.name,
        p.unit,
        num_text(p.lower / p.factor),
        num_text(p.upper / p.factor),
        num_text(p.guess / p.factor)
    )
}

/// Edits applied back to front: (position, removed length, inserted text).
fn apply(text: &str, mut edits: Vec<(usize, usize, String)>) -> String {
    edits.sort_by_key(|e| std::cmp::Reverse(e.0));
    let mut out = text.to_string();
    for (pos, del, ins) in edits {
        out.replace_range(pos..pos + del, &ins);
    }
    out
}

/// Inserts an item before the closing brace of a block spanning [start, end).
fn before_brace(
    text: &str,
    start: usize,
    end: usize,
    item: &str,
) -> Option<(usize, usize, String)> {
    let close = start + text[start..end].rfind('}')?;
    let head = &text[..close];
    let trimmed = head.trim_end_matches([' ', '\t']);
    if trimmed.ends_with('\n') {
        Some((trimmed.len(), close - trimmed.len(), format!("  {item}\n")))
    } else {
        Some((close, 0, format!(" {item} ")))
    }
}

/// Every effect that can be added to `text` (parsed as `file`), for data
/// that measure `measured` (quantity names) and drive `driven` (inputs).
pub fn candidates(
    text: &str,
    file: &File,
    measured: &[Measured],
    driven: &[String],
    scales: Scales,
) -> Vec<Candidate> {
    let mut out = Vec::new();
    let tau = scales.torque.max(1e-9);
    let w = scales.speed.max(1e-3);
    for j in &file.joints {
        if j.kind != crate::syntax::ast::JointKind::Hinge {
            continue;
        }
        let jn = &j.name.name;
        let decl_at = line_start(text, j.span.start);
        let mut add = |effect: &'static str,
                       pname: &str,
                       unit: &str,
                       lo: f64,
                       hi: f64,
                       g: f64,
                       item: &str,
                       what: &str| {
            let p = NewParam {
                name: ident_ok(pname, text),
                unit: unit.to_string(),
                factor: 1.0,
                lower: lo,
                upper: hi,
                guess: g,
            };
            let item = item.replace("{}", &p.name);
            let Some(ins) = before_brace(text, j.span.start, j.span.end, &item) else {
                return;
            };
            let est = (
                decl_at,
                0,
                estimate_line(effect, &format!("joint {jn}"), &p),
            );
            out.push(Candidate {
                effect,
                target: jn.clone(),
                text: apply(text, vec![est, ins]),
                description: format!("{what} at joint `{jn}`: `{item}`"),
                params: vec![p],
            });
        };
        if j.friction.is_none() {
            add(
                "coulomb_friction",
                &format!("mu_{jn}"),
                "N m",
                0.0,
                0.5 * tau,
                1e-3 * tau,
                "friction {}",
                "dry (Coulomb) friction",
            );
        }
        if j.damping.is_none() {
            add(
                "viscous_damping",
                &format!("c_{jn}"),
                "N m s/rad",
                0.0,
                2.0 * tau / w,
                1e-3 * tau / w,
                "damping {}",
                "viscous damping",
            );
        }
    }
    for s in &file.segments {
        let SegmentKind::Moving(body) = &s.kind else {
            continue;
        };
        let sn = &s.name.name;
        let decl_at = line_start(text, s.span.start);
        if body.drag.is_none() {
            let p = NewParam {
                name: ident_ok(&format!("cd_{sn}"), text),
                unit: "kg m^2".into(),
                factor: 1.0,
                lower: 0.0,
                upper: 2.0 * tau / (w * w),
                guess: 1e-3 * tau / (w * w),
            };
            let item = format!("drag {}", p.name);
            if let Some(ins) = before_brace(text, s.span.start, s.span.end, &item) {
                let est = (
                    decl_at,
                    0,
                    estimate_line("quadratic_drag", &format!("segment {sn}"), &p),
                );
                out.push(Candidate {
                    effect: "quadratic_drag",
                    target: sn.clone(),
                    text: apply(text, vec![est, ins]),
                    description: format!("quadratic drag on segment `{sn}`: `{item}`"),
                    params: vec![p],
                });
            }
        }
        // Inertia scale: a factor on an inertia given as a value.
        if let Some(inr) = body.inertia.iter().find(|i| !i.check_only)
            && let InertiaSpec::Value(e) = &inr.spec
        {
            let p = NewParam {
                name: ident_ok(&format!("inertia_scale_{sn}"), text),
                unit: "percent".into(),
                factor: 0.01,
                lower: 0.5,
                upper: 2.0,
                guess: 1.0,
            };
            let old = &text[e.span.start..e.span.end];
            let new = format!("({old}) * {}", p.name);
            let est = (
                decl_at,
                0,
                estimate_line("inertia_scale", &format!("segment {sn}"), &p),
            );
            out.push(Candidate {
                effect: "inertia_scale",
                target: sn.clone(),
                text: apply(
                    text,
                    vec![est, (e.span.start, e.span.end - e.span.start, new.clone())],
                ),
                description: format!("a scale on the inertia of `{sn}`: `inertia {new}`"),
                params: vec![p],
            });
        }
    }
    // Sensors on each measured quantity.
    for m in measured {
        let q = &m.name;
        let existing = file
            .sensors
            .iter()
            .find(|s| s.value.as_name().as_deref() == Some(q.as_str()));
        let q_ident = q.replace('.', "_");
        let mk = |pn: String, unit: String, lo: f64, hi: f64, g: f64| NewParam {
            name: ident_ok(&pn, text),
            unit,
            factor: 1.0,
            lower: lo,
            upper: hi,
            guess: g,
        };
        // The offset is in the reading's own unit (an angle, a length...).
        let b = m.offset_bound;
        let unit = crate::units::si_name(m.dim);
        let off = mk(format!("{q_ident}_offset"), unit, -b, b, 0.0);
        let del = mk(format!("{q_ident}_delay"), "s".into(), 0.0, 0.1, 0.002);
        match existing {
            None => {
                let sname = ident_ok(&format!("{q_ident}_m"), text);
                for (effect, p, word) in [
                    ("sensor_offset", &off, "offset"),
                    ("time_delay", &del, "delay"),
                ] {
                    let mut t = text.to_string();
                    if !t.ends_with('\n') {
                        t.push('\n');
                    }
                    t.push_str(&estimate_line(effect, &format!("measured `{q}`"), p));
                    let line = format!("sensor {sname} = {q} {word} {}", p.name);
                    t.push_str(&line);
                    t.push('\n');
                    out.push(Candidate {
                        effect,
                        target: q.clone(),
                        text: t,
                        description: format!("a sensor for `{q}`: `{line}`"),
                        params: vec![p.clone()],
                    });
                }
            }
            Some(s) => {
                let decl_at = line_start(text, s.span.start);
                if s.offset.is_none() {
                    let p = &off;
                    let ins = (s.value.span.end, 0, format!(" offset {}", p.name));
                    let est = (
                        decl_at,
                        0,
                        estimate_line("sensor_offset", &format!("measured `{q}`"), p),
                    );
                    out.push(Candidate {
                        effect: "sensor_offset",
                        target: q.clone(),
                        text: apply(text, vec![est, ins]),
                        description: format!("an offset of sensor `{}`", s.name.name),
                        params: vec![p.clone()],
                    });
                }
                if s.delay.is_none() {
                    let p = &del;
                    let end = s
                        .offset
                        .as_ref()
                        .map(|o| o.span.end)
                        .unwrap_or(s.value.span.end);
                    let ins = (end, 0, format!(" delay {}", p.name));
                    let est = (
                        decl_at,
                        0,
                        estimate_line("time_delay", &format!("measured `{q}`"), p),
                    );
                    out.push(Candidate {
                        effect: "time_delay",
                        target: q.clone(),
                        text: apply(text, vec![est, ins]),
                        description: format!("a delay of sensor `{}`", s.name.name),
                        params: vec![p.clone()],
                    });
                }
            }
        }
    }
    // Gravity direction.
    if let Some(g) = file.gravity.first()
        && g.direction == GravityDir::Down
    {
        let after = g.magnitude.span.end;
        if let Some(k) = text[after..g.span.end.max(after)]
            .find("down")
            .map(|k| k + after)
        {
            let p = NewParam {
                name: ident_ok("gravity_tilt", text),
                unit: "rad".into(),
                factor: 1.0,
                lower: -0.5,
                upper: 0.5,
                guess: 0.0,
            };
            let est = (
                line_start(text, g.span.start),
                0,
                estimate_line("gravity_tilt", "gravity", &p),
            );
            out.push(Candidate {
                effect: "gravity_tilt",
                target: "gravity".into(),
                text: apply(text, vec![est, (k, 4, format!("angle {}", p.name))]),
                description: format!("a tilt of gravity: `gravity ... angle {}`", p.name),
                params: vec![p],
            });
        }
    }
    // Activation dynamics of driven contractile inputs.
    for m in &file.muscles {
        let Some(c) = &m.contractile else { continue };
        if c.activation.is_some() || !driven.contains(&c.input.name) {
            continue;
        }
        let p = NewParam {
            name: ident_ok(&format!("T_act_{}", m.name.name), text),
            unit: "s".into(),
            factor: 1.0,
            lower: 1e-3,
            upper: 0.3,
            guess: 0.02,
        };
        let est = (
            line_start(text, m.span.start),
            0,
            estimate_line(
                "activation_dynamics",
                &format!("muscle {}", m.name.name),
                &p,
            ),
        );
        let ins = (c.input.span.end, 0, format!(" activation {}", p.name));
        out.push(Candidate {
            effect: "activation_dynamics",
            target: m.name.name.clone(),
            text: apply(text, vec![est, ins]),
            description: format!("first-order activation of `{}`", c.input.name),
            params: vec![p],
        });
    }
    out
}
