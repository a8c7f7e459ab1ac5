//! The effect library: each effect is a language construct added to the
//! model's source text (with an `estimate` for its new parameter), so the
//! augmented model is an ordinary `.msk` file that differs from the input
//! only by the added lines or words.
//!
//! Offered here: coulomb_friction (`friction` in a hinge), viscous_damping
//! (`damping` in a hinge that has none), baseline_torque (`torque`),
//! joint_stiffness (`spring K rest A`), nonlinear_passive_stiffness
//! (`passive above|below A stiffness K curvature C`, C fixed), joint_limit
//! (`limit above|below A stiffness K`), quadratic_drag (`drag` in a
//! moving segment), inertia_scale (a factor on a segment's inertia, value
//! or shape), sensor_offset and time_delay (a `sensor` reading the
//! measured quantity, or `offset`/`delay` added to one), gravity_tilt
//! (`gravity ... angle`), activation_dynamics (`activation` on a driven
//! contractile input), muscle_tone (`tone` in a muscle) and
//! tendon_compliance (a rigid tendon made `compliant`, integrated by BDF
//! where it is stiff).

use crate::syntax::ast::{File, GravityDir, InertiaSpec, MuscleKind, SegmentKind, Tendon};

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
    /// The value at which the effect vanishes (zero friction, a scale of
    /// one), if it has one: an interval containing it means no effect.
    pub null: Option<f64>,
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
    /// The smallest and largest reading (SI).
    pub lo: f64,
    pub hi: f64,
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
            lo: if lo.is_finite() { lo } else { 0.0 },
            hi: if hi.is_finite() { hi } else { 0.0 },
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

/// What every candidate of one model text shares.
struct Edit<'a> {
    text: &'a str,
    out: Vec<Candidate>,
}

impl Edit<'_> {
    /// A new parameter with a fresh name (SI bounds and guess).
    #[allow(clippy::too_many_arguments)]
    fn param(
        &self,
        name: &str,
        unit: &str,
        factor: f64,
        lo: f64,
        hi: f64,
        g: f64,
        null: Option<f64>,
    ) -> NewParam {
        NewParam {
            name: ident_ok(name, self.text),
            unit: unit.to_string(),
            factor,
            lower: lo,
            upper: hi,
            guess: g,
            null,
        }
    }

    /// Adds a candidate: `edits` of the text plus an `estimate` line for
    /// each parameter before the line at `decl_at`.
    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        effect: &'static str,
        target: &str,
        what: &str,
        decl_at: usize,
        params: Vec<NewParam>,
        mut edits: Vec<(usize, usize, String)>,
        description: String,
    ) {
        let est: String = params
            .iter()
            .map(|p| estimate_line(effect, what, p))
            .collect();
        edits.push((decl_at, 0, est));
        self.out.push(Candidate {
            effect,
            target: target.to_string(),
            text: apply(self.text, edits),
            description,
            params,
        });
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
    estimated: Option<&[String]>,
) -> Vec<Candidate> {
    let mut e = Edit {
        text,
        out: Vec::new(),
    };
    joint_effects(&mut e, file, scales);
    for j in &file.joints {
        if j.kind == crate::syntax::ast::JointKind::Hinge {
            stiffness_effects(&mut e, j, measured, scales);
        }
    }
    segment_effects(&mut e, file, scales);
    for m in measured {
        sensor_effects(&mut e, file, m);
    }
    gravity_effects(&mut e, file);
    muscle_effects(&mut e, file, driven);
    tone_effects(&mut e, file, scales);
    tendon_effects(&mut e, file, estimated);
    e.out
}

/// Friction and damping in each hinge that lacks them.
fn joint_effects(e: &mut Edit, file: &File, scales: Scales) {
    let tau = scales.torque.max(1e-9);
    let w = scales.speed.max(1e-3);
    for j in &file.joints {
        if j.kind != crate::syntax::ast::JointKind::Hinge {
            continue;
        }
        let jn = &j.name.name;
        let decl_at = line_start(e.text, j.span.start);
        let what = format!("joint {jn}");
        let item = |e: &mut Edit, effect: &'static str, p: NewParam, word: &str, desc: &str| {
            let it = format!("{word} {}", p.name);
            let Some(ins) = before_brace(e.text, j.span.start, j.span.end, &it) else {
                return;
            };
            let d = format!("{desc} at joint `{jn}`: `{it}`");
            e.push(effect, jn, &what, decl_at, vec![p], vec![ins], d);
        };
        if j.friction.is_none() {
            let p = e.param(
                &format!("mu_{jn}"),
                "N m",
                1.0,
                0.0,
                0.5 * tau,
                1e-3 * tau,
                Some(0.0),
            );
            item(
                e,
                "coulomb_friction",
                p,
                "friction",
                "dry (Coulomb) friction",
            );
        }
        if j.damping.is_none() {
            let p = e.param(
                &format!("c_{jn}"),
                "N m s/rad",
                1.0,
                0.0,
                2.0 * tau / w,
                1e-3 * tau / w,
                Some(0.0),
            );
            item(e, "viscous_damping", p, "damping", "viscous damping");
        }
    }
}

/// Drag on each moving segment, and a scale on its inertia.
fn segment_effects(e: &mut Edit, file: &File, scales: Scales) {
    let tau = scales.torque.max(1e-9);
    let w = scales.speed.max(1e-3);
    for s in &file.segments {
        let SegmentKind::Moving(body) = &s.kind else {
            continue;
        };
        let sn = &s.name.name;
        let decl_at = line_start(e.text, s.span.start);
        let what = format!("segment {sn}");
        if body.drag.is_none() {
            let p = e.param(
                &format!("cd_{sn}"),
                "kg m^2",
                1.0,
                0.0,
                2.0 * tau / (w * w),
                1e-3 * tau / (w * w),
                Some(0.0),
            );
            let it = format!("drag {}", p.name);
            if let Some(ins) = before_brace(e.text, s.span.start, s.span.end, &it) {
                let d = format!("quadratic drag on segment `{sn}`: `{it}`");
                e.push("quadratic_drag", sn, &what, decl_at, vec![p], vec![ins], d);
            }
        }
        // Inertia scale: a factor on an inertia given as a value; for a
        // shape, each of its lengths times the factor's square root (every
        // shape's inertia is quadratic in its lengths).
        let Some(inr) = body.inertia.iter().find(|i| !i.check_only) else {
            continue;
        };
        let p = e.param(
            &format!("inertia_scale_{sn}"),
            "percent",
            0.01,
            0.5,
            2.0,
            1.0,
            Some(1.0),
        );
        let (edits, d) = match &inr.spec {
            InertiaSpec::Value(v) => {
                let old = &e.text[v.span.start..v.span.end];
                let new = format!("({old}) * {}", p.name);
                let d = format!("a scale on the inertia of `{sn}`: `inertia {new}`");
                (vec![(v.span.start, v.span.end - v.span.start, new)], d)
            }
            InertiaSpec::Shape { args, .. } => {
                let edits = args
                    .iter()
                    .map(|(_, v)| {
                        let old = &e.text[v.span.start..v.span.end];
                        (
                            v.span.start,
                            v.span.end - v.span.start,
                            format!("({old}) * sqrt({})", p.name),
                        )
                    })
                    .collect();
                let d = format!(
                    "a scale {} on the shape inertia of `{sn}` (each length times its square root)",
                    p.name
                );
                (edits, d)
            }
        };
        e.push("inertia_scale", sn, &what, decl_at, vec![p], edits, d);
    }
}

/// An offset and a delay of the reading of measured quantity `m`.
fn sensor_effects(e: &mut Edit, file: &File, m: &Measured) {
    let q = &m.name;
    let existing = file
        .sensors
        .iter()
        .find(|s| s.value.as_name().as_deref() == Some(q.as_str()));
    let q_ident = q.replace('.', "_");
    // The offset is in the reading's own unit (an angle, a length...).
    let b = m.offset_bound;
    let unit = crate::units::si_name(m.dim);
    let off = e.param(
        &format!("{q_ident}_offset"),
        &unit,
        1.0,
        -b,
        b,
        0.0,
        Some(0.0),
    );
    let del = e.param(
        &format!("{q_ident}_delay"),
        "s",
        1.0,
        0.0,
        0.1,
        0.002,
        Some(0.0),
    );
    let what = format!("measured `{q}`");
    match existing {
        None => {
            let sname = ident_ok(&format!("{q_ident}_m"), e.text);
            let end = e.text.len();
            let nl = if e.text.ends_with('\n') { "" } else { "\n" };
            for (effect, p, word) in [
                ("sensor_offset", &off, "offset"),
                ("time_delay", &del, "delay"),
            ] {
                let line = format!("sensor {sname} = {q} {word} {}", p.name);
                let est = estimate_line(effect, &what, p);
                let ins = (end, 0, format!("{nl}{est}{line}\n"));
                let d = format!("a sensor for `{q}`: `{line}`");
                // The estimate goes with the sensor line, at the end.
                e.out.push(Candidate {
                    effect,
                    target: q.clone(),
                    text: apply(e.text, vec![ins]),
                    description: d,
                    params: vec![p.clone()],
                });
            }
        }
        Some(s) => {
            let decl_at = line_start(e.text, s.span.start);
            let sn = &s.name.name;
            if s.offset.is_none() {
                let ins = (s.value.span.end, 0, format!(" offset {}", off.name));
                e.push(
                    "sensor_offset",
                    q,
                    &what,
                    decl_at,
                    vec![off.clone()],
                    vec![ins],
                    format!("an offset of sensor `{sn}`"),
                );
            }
            if s.delay.is_none() {
                let end = s
                    .offset
                    .as_ref()
                    .map(|o| o.span.end)
                    .unwrap_or(s.value.span.end);
                let ins = (end, 0, format!(" delay {}", del.name));
                e.push(
                    "time_delay",
                    q,
                    &what,
                    decl_at,
                    vec![del],
                    vec![ins],
                    format!("a delay of sensor `{sn}`"),
                );
            }
        }
    }
}

/// A tilt of gravity declared `down`.
fn gravity_effects(e: &mut Edit, file: &File) {
    let Some(g) = file.gravity.first() else {
        return;
    };
    if g.direction != GravityDir::Down {
        return;
    }
    let after = g.magnitude.span.end;
    let Some(k) = e.text[after..g.span.end.max(after)]
        .find("down")
        .map(|k| k + after)
    else {
        return;
    };
    let p = e.param("gravity_tilt", "rad", 1.0, -0.5, 0.5, 0.0, Some(0.0));
    let d = format!("a tilt of gravity: `gravity ... angle {}`", p.name);
    let ins = (k, 4, format!("angle {}", p.name));
    e.push(
        "gravity_tilt",
        "gravity",
        "gravity",
        line_start(e.text, g.span.start),
        vec![p],
        vec![ins],
        d,
    );
}

/// Activation dynamics of driven contractile inputs.
fn muscle_effects(e: &mut Edit, file: &File, driven: &[String]) {
    for m in &file.muscles {
        let Some(c) = &m.contractile else { continue };
        if c.activation.is_some() || !driven.contains(&c.input.name) {
            continue;
        }
        let mn = &m.name.name;
        let p = e.param(&format!("T_act_{mn}"), "s", 1.0, 1e-3, 0.3, 0.02, Some(0.0));
        let ins = (c.input.span.end, 0, format!(" activation {}", p.name));
        let d = format!("first-order activation of `{}`", c.input.name);
        e.push(
            "activation_dynamics",
            mn,
            &format!("muscle {mn}"),
            line_start(e.text, m.span.start),
            vec![p],
            vec![ins],
            d,
        );
    }
}

/// Typical curvature of exponential passive joint moments (1/rad, the
/// scale of Riener and Edrich's knee and elbow exponents): fixed, since a
/// short excursion past the position cannot separate it from the stiffness.
const PASSIVE_CURVATURE: f64 = 10.0;

/// A constant torque, a linear spring, exponential passive torques and
/// soft limits at hinge `j` (those past a position need its coordinate
/// measured, for the position's bounds).
fn stiffness_effects(
    e: &mut Edit,
    j: &crate::syntax::ast::Joint,
    measured: &[Measured],
    scales: Scales,
) {
    let tau = scales.torque.max(1e-9);
    let jn = &j.name.name;
    let decl_at = line_start(e.text, j.span.start);
    let what = format!("joint {jn}");
    let deg = std::f64::consts::PI / 180.0;
    let add = |e: &mut Edit,
               effect: &'static str,
               target: String,
               ps: Vec<NewParam>,
               item: String,
               desc: &str| {
        let Some(ins) = before_brace(e.text, j.span.start, j.span.end, &item) else {
            return;
        };
        let d = format!("{desc} at joint `{jn}`: `{item}`");
        e.push(effect, &target, &what, decl_at, ps, vec![ins], d);
    };
    if j.torque.is_none() {
        let p = e.param(
            &format!("tau0_{jn}"),
            "N m",
            1.0,
            -0.5 * tau,
            0.5 * tau,
            0.0,
            Some(0.0),
        );
        let item = format!("torque {}", p.name);
        let d = "a constant torque (muscle tone seen at the joint)";
        add(e, "baseline_torque", jn.clone(), vec![p], item, d);
    }
    let coord = j.coordinate.as_ref().map(|c| c.name.name.clone());
    let m = coord.and_then(|c| measured.iter().find(|m| m.name == c));
    if j.spring.is_none() {
        let pi = std::f64::consts::PI;
        let (lo, hi) = m.map(|m| (m.lo, m.hi)).unwrap_or((-pi, pi));
        let span = (hi - lo).max(10.0 * deg);
        let k = e.param(
            &format!("k_{jn}"),
            "N m/rad",
            1.0,
            0.0,
            10.0 * tau,
            1e-2 * tau,
            Some(0.0),
        );
        let r = e.param(
            &format!("rest_{jn}"),
            "deg",
            deg,
            lo - span,
            hi + span,
            0.5 * (lo + hi),
            None,
        );
        let item = format!("spring {} rest {}", k.name, r.name);
        let d = "a linear spring about an estimated rest angle";
        add(e, "joint_stiffness", jn.clone(), vec![k, r], item, d);
    }
    let Some(m) = m else { return };
    let span = (m.hi - m.lo).max(deg);
    for (side, at) in [("above", m.hi - 0.25 * span), ("below", m.lo + 0.25 * span)] {
        let (lo, hi) = (m.lo, m.hi);
        if j.passive.is_empty() {
            let th = e.param(
                &format!("th_p_{jn}"),
                "deg",
                deg,
                lo,
                hi,
                0.5 * (lo + hi),
                None,
            );
            // Estimated: the stiffness at the deepest measured angle (a
            // torque up to ten times gravity's there), not at the position:
            // the torque the data see grows as K exp(C d), so a stiffness
            // at the position trades off exponentially against it (a
            // curved valley, correlation 0.9999, that LM crawls along),
            // while the one at the measured extreme is nearly orthogonal
            // to the position.
            let k = e.param(
                &format!("k_p_{jn}"),
                "N m/rad",
                1.0,
                0.0,
                10.0 * PASSIVE_CURVATURE * tau,
                0.1 * PASSIVE_CURVATURE * tau,
                Some(0.0),
            );
            let (sign, extreme) = if side == "above" { ("", hi) } else { ("-", lo) };
            let shift = if extreme < 0.0 {
                format!("+ {:.6} rad", -extreme)
            } else {
                format!("- {extreme:.6} rad")
            };
            let item = format!(
                "passive {side} {} stiffness {} * exp({sign}{PASSIVE_CURVATURE} rad^-1 * ({} {shift})) curvature {PASSIVE_CURVATURE} rad^-1",
                th.name, k.name, th.name
            );
            let d = "an exponential passive torque (curvature fixed; its stiffness estimated at the deepest measured angle)";
            add(
                e,
                "nonlinear_passive_stiffness",
                format!("{jn} {side}"),
                vec![th, k],
                item,
                d,
            );
        }
        let above = side == "above";
        let taken = j
            .limits
            .iter()
            .any(|l| (l.side == crate::syntax::ast::LimitSide::Above) == above);
        if !taken {
            let th = e.param(&format!("th_lim_{jn}"), "deg", deg, lo, hi, at, None);
            let k = e.param(
                &format!("k_lim_{jn}"),
                "N m/rad",
                1.0,
                0.0,
                100.0 * tau,
                tau,
                Some(0.0),
            );
            let item = format!("limit {side} {} stiffness {}", th.name, k.name);
            add(
                e,
                "joint_limit",
                format!("{jn} {side}"),
                vec![th, k],
                item,
                "a soft limit",
            );
        }
    }
}

/// A constant contractile force in each muscle that has none.
fn tone_effects(e: &mut Edit, file: &File, scales: Scales) {
    // A force scale: the torque scale over a 5 cm moment arm.
    let f = scales.torque.max(1e-9) / 0.05;
    for m in &file.muscles {
        if m.tone.is_some() {
            continue;
        }
        let mn = &m.name.name;
        let p = e.param(&format!("tone_{mn}"), "N", 1.0, 0.0, f, 1e-2 * f, Some(0.0));
        let item = format!("tone {}", p.name);
        let Some(ins) = before_brace(e.text, m.span.start, m.span.end, &item) else {
            continue;
        };
        let d = format!("a resting tone of muscle `{mn}`: `{item}`");
        let at = line_start(e.text, m.span.start);
        e.push(
            "muscle_tone",
            mn,
            &format!("muscle {mn}"),
            at,
            vec![p],
            vec![ins],
            d,
        );
    }
}

/// Tendon stiffness bounds (N/m): from far more compliant than a muscle's
/// passive spring (where the series tendon halves it) to physiological
/// tendons (1e5-1e6 N/m), indistinguishable from rigid in joint motion.
const TENDON_STIFFNESS: (f64, f64, f64) = (10.0, 1e6, 1e4);

/// Whether a fit moves parameter `name`: named in the `--estimate` list,
/// or without one declared `estimate` (in the model or a subject).
fn may_be_fitted(file: &File, estimated: Option<&[String]>, name: &str) -> bool {
    match estimated {
        Some(list) => list.iter().any(|n| n == name),
        None => {
            file.params
                .iter()
                .any(|p| p.name.name == name && p.estimate.is_some())
                || file
                    .subjects
                    .iter()
                    .flat_map(|s| &s.estimates)
                    .any(|s| s.name.name == name)
        }
    }
}

/// A compliant tendon in place of each rigid one of a modified Hill muscle
/// with a damper: `tendon rigid L` becomes `tendon compliant slack L
/// stiffness K`. Not where the damper is itself fitted: the fit may take it
/// to zero (it is often not pinned down), where the bulk length in series
/// with a compliant tendon is undetermined.
fn tendon_effects(e: &mut Edit, file: &File, estimated: Option<&[String]>) {
    for m in &file.muscles {
        let Some(Tendon::Rigid(len)) = &m.tendon else {
            continue;
        };
        let Some(damper) = &m.damper else { continue };
        let fitted = damper
            .as_name()
            .is_some_and(|n| may_be_fitted(file, estimated, &n));
        if m.kind != MuscleKind::ModifiedHill || fitted {
            continue;
        }
        let Some(rigid) = e.text[m.span.start..len.span.start].rfind("rigid") else {
            continue;
        };
        let rigid = m.span.start + rigid;
        let mn = &m.name.name;
        let (lo, hi, guess) = TENDON_STIFFNESS;
        let p = e.param(&format!("k_tendon_{mn}"), "N/m", 1.0, lo, hi, guess, None);
        let edits = vec![
            (rigid, "rigid".len(), "compliant slack".to_string()),
            (len.span.end, 0, format!(" stiffness {}", p.name)),
        ];
        let d = format!(
            "a compliant tendon in muscle `{mn}`: `tendon compliant slack {} stiffness {}`",
            &e.text[len.span.start..len.span.end],
            p.name
        );
        let at = line_start(e.text, m.span.start);
        e.push(
            "tendon_compliance",
            mn,
            &format!("muscle {mn}"),
            at,
            vec![p],
            edits,
            d,
        );
    }
}
