//! The identifiability report as plain text, Markdown and JSON, built once
//! as a list of blocks.

use super::linearise::OpKind;
use super::poly::{RatFunc, fmt_sig};
use super::tf::Tf;
use super::verdict::{Analysis, ParamResult, Verdict};
use super::{Experiment, Report};
use serde_json::{Value, json};
use std::fmt::Write as _;

enum Block {
    Heading(usize, String),
    Text(String),
    List(Vec<String>),
    Table(Vec<String>, Vec<Vec<String>>),
    Code(String),
}

fn bound(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        fmt_sig(v)
    }
}

fn op_kind(e: &Experiment) -> String {
    match e.op.kind {
        OpKind::StartEquilibrium => "linearised at the start state, an equilibrium for every parameter value".into(),
        OpKind::Rest if e.op.rest_given => "linearised at the given rest state; the release from the start is an initial condition about it".into(),
        OpKind::Rest => "linearised at the rest state (the start is not an equilibrium): the equilibrium at the nominal parameter values, read as an observer would (0.01 deg, 0.01 mm), stands for the observed rest; the release from the start is an initial condition about it (the step in net moment of thesis 5.3)".into(),
        OpKind::Given => "a linear system given directly".into(),
    }
}

fn state_values(e: &Experiment, values: &[f64]) -> String {
    e.lin
        .state_names
        .iter()
        .zip(values)
        .zip(&e.state_units)
        .map(|((n, v), (k, u))| {
            format!("{n} = {} {u}", fmt_sig(v * k))
                .trim_end()
                .to_string()
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn tf_title(t: &Tf) -> String {
    match &t.input {
        Some(u) => format!("{} / {u}", t.output),
        None => format!("{}: release from the start (initial condition)", t.output),
    }
}

/// num(s)/den(s) with coefficient names in place of the coefficients.
fn tf_shape(t: &Tf) -> String {
    if t.is_zero() {
        return "0".into();
    }
    let named = t.named_coefficients();
    let term = |name: &str, k: usize| -> String {
        match k {
            0 => name.to_string(),
            1 => format!("{name} s"),
            _ => format!("{name} s^{k}"),
        }
    };
    let mut num: Vec<String> = Vec::new();
    let mut den: Vec<String> = Vec::new();
    let n = t.order();
    if n > 0 {
        den.push(if n == 1 { "s".into() } else { format!("s^{n}") });
    }
    for (name, k, c) in &named {
        if c.is_zero() {
            continue;
        }
        if name.starts_with("beta") {
            num.push(term(name, *k));
        } else {
            den.push(term(name, *k));
        }
    }
    let lhs = match &t.input {
        Some(u) => format!("{}(s)/{u}(s)", t.output),
        None => format!("{}(s)", t.output),
    };
    if n == 0 {
        return format!("{lhs} = {}", num.join(" + "));
    }
    let wrap = |v: &[String]| {
        if v.len() > 1 {
            format!("({})", v.join(" + "))
        } else {
            v.join("")
        }
    };
    format!("{lhs} = {} / {}", wrap(&num), wrap(&den))
}

fn coeff_value(r: &Report, c: &RatFunc) -> String {
    if c.as_constant().is_some() {
        return String::new();
    }
    let v = c.eval_f64(&r.syms.nominal_point());
    if v.is_finite() {
        fmt_sig(v)
    } else {
        String::new()
    }
}

fn verdict_cell(p: &ParamResult) -> String {
    match p.verdict {
        Verdict::Local => {
            let mut s = "local".to_string();
            if let Some(k) = p.solutions {
                let _ = write!(s, " ({k} solutions)");
            }
            if p.unique_within_bounds {
                s.push_str(", unique within its bounds");
            }
            s
        }
        Verdict::Unidentifiable if p.absent => "unidentifiable (enters no coefficient)".into(),
        v => v.as_str().into(),
    }
}

fn analysis_blocks(r: &Report, a: &Analysis, title: &str, out: &mut Vec<Block>) {
    out.push(Block::Heading(2, title.to_string()));
    out.push(Block::Text(format!(
        "Jacobian of the coefficient map: rank {} of {} parameters.",
        a.rank,
        a.params.len()
    )));
    let mut rows = Vec::new();
    for p in &a.params {
        let info = r.params.iter().find(|i| i.name == p.name);
        rows.push(vec![
            format!("`{}`", p.name),
            verdict_cell(p),
            info.map(|i| {
                format!(
                    "[{}, {}] {}",
                    bound(i.lower / i.scale),
                    bound(i.upper / i.scale),
                    i.unit
                )
            })
            .unwrap_or_default(),
        ]);
    }
    out.push(Block::Table(
        vec!["parameter".into(), "verdict".into(), "bounds".into()],
        rows,
    ));
    if !a.combinations.is_empty() {
        out.push(Block::Text(
            "Identifiable combinations of the unidentifiable parameters:".into(),
        ));
        out.push(Block::List(
            a.combinations
                .iter()
                .map(|c| {
                    let g = match c.global {
                        Some(true) => " (global)",
                        Some(false) => " (local)",
                        None => "",
                    };
                    format!("`{}`{g}", c.expr)
                })
                .collect(),
        ));
    }
    if !a.if_known.is_empty() {
        out.push(Block::Text(
            "Measuring any one of these sets (as many parameters as the rank falls short) makes the rest identifiable:"
                .into(),
        ));
        out.push(Block::List(
            a.if_known
                .iter()
                .map(|k| {
                    format!(
                        "{} -> the rest {}",
                        k.parameters.join(", "),
                        if k.checked {
                            k.then.as_str()
                        } else {
                            "locally identifiable (global not checked: the Groebner basis exceeded its limit)"
                        }
                    )
                })
                .collect(),
        ));
    }
    if !a.notes.is_empty() {
        out.push(Block::List(a.notes.clone()));
    }
}

fn blocks(r: &Report) -> Vec<Block> {
    let mut b = Vec::new();
    title_blocks(r, &mut b);
    for e in &r.experiments {
        experiment_blocks(r, e, &mut b);
    }
    let title = if r.experiments.len() > 1 {
        format!(
            "Verdicts: {} together (shared parameters, coefficients stacked)",
            r.experiments
                .iter()
                .map(|e| e.name.as_str())
                .collect::<Vec<_>>()
                .join(" + ")
        )
    } else {
        "Verdicts".to_string()
    };
    analysis_blocks(r, &r.verdicts, &title, &mut b);
    if !r.notes.is_empty() {
        b.push(Block::List(r.notes.clone()));
    }
    per_experiment_table(r, &mut b);
    if let Some(s) = &r.with_static {
        analysis_blocks(
            r,
            s,
            "With additional information: the static balance at the observed rest state(s)",
            &mut b,
        );
    }
    if let Some(p) = &r.practical {
        practical_blocks(r, p, &mut b);
    }
    method_blocks(r, &mut b);
    b
}

/// The report's title and what was analysed.
fn title_blocks(r: &Report, b: &mut Vec<Block>) {
    let subject = r
        .subject
        .as_ref()
        .map(|s| format!(", subject {s}"))
        .unwrap_or_default();
    b.push(Block::Heading(
        1,
        format!("Structural identifiability: model `{}`{subject}", r.model),
    ));
    let exps: Vec<&str> = r.experiments.iter().map(|e| e.name.as_str()).collect();
    b.push(Block::Text(format!(
        "{} ({}). Experiments analysed together: {}. Estimated parameters: {}.",
        r.title,
        r.model,
        exps.join(", "),
        r.params
            .iter()
            .map(|p| if p.made_unknown {
                format!("`{}` (declared known)", p.name)
            } else {
                format!("`{}`", p.name)
            })
            .collect::<Vec<_>>()
            .join(", ")
    )));
}

/// One experiment: its operating point, switch branches, notes, linear
/// model, transfer functions and static balance.
fn experiment_blocks(r: &Report, e: &Experiment, b: &mut Vec<Block>) {
    b.push(Block::Heading(2, format!("Experiment `{}`", e.name)));
    b.push(Block::Text(format!("{}.", op_kind(e))));
    if e.op.kind != OpKind::Given {
        let mut items = vec![format!(
            "operating point: {}",
            state_values(e, &e.op.states_f64)
        )];
        if e.lin.x0.is_some() {
            items.push(format!("start: {}", state_values(e, &e.op.start_f64)));
        }
        let inputs = if e.lin.input_names.is_empty() {
            "none (no input changes in time)".to_string()
        } else {
            e.lin.input_names.join(", ")
        };
        items.push(format!(
            "inputs: {inputs}; measured outputs: {}",
            e.lin.output_names.join(", ")
        ));
        b.push(Block::List(items));
    }
    if !e.op.switches.is_empty() {
        b.push(Block::Text(
            "Switch branches at the operating point:".into(),
        ));
        b.push(Block::Table(
            vec!["switch".into(), "branch".into(), "meaning".into()],
            e.op.switches
                .iter()
                .map(|s| {
                    vec![
                        format!("`{}`", s.name),
                        format!(
                            "{}{}",
                            if s.on { "on" } else { "off" },
                            if s.boundary { " (on its surface)" } else { "" }
                        ),
                        s.description.clone(),
                    ]
                })
                .collect(),
        ));
    }
    let mut notes: Vec<String> = e.op.notes.clone();
    notes.extend(e.notes.iter().cloned());
    if !e.op.approximated.is_empty() {
        let list: Vec<&str> =
            e.op.approximated
                .iter()
                .map(String::as_str)
                .take(8)
                .collect();
        notes.push(format!(
            "{} parameter-free transcendental constants at the operating point were evaluated in f64 and kept as exact rationals from there on: {}{}",
            e.op.approximated.len(),
            list.join(", "),
            if e.op.approximated.len() > 8 { ", ..." } else { "" }
        ));
    }
    if !notes.is_empty() {
        b.push(Block::List(notes));
    }
    b.push(Block::Text("The linearised model, E dx' = A dx + B du, dy = C dx + D du (E the identity unless shown; nonzero entries; known values as exact rationals, shown to 6 digits):".into()));
    b.push(Block::Code(linear_model_code(r, e)));
    b.push(Block::Text(
        "Transfer functions, normalised (monic denominator, common factors cancelled), with their coefficients as functions of the parameters and their values at the nominal parameters:".into(),
    ));
    for t in &e.tfs {
        b.push(Block::Code(tf_code(r, t)));
    }
    if !e.op.static_eqs.is_empty() {
        b.push(Block::Text(
            "If the rest state is observed, the static balance there is an additional equation (thesis 4.2.4.3):".into(),
        ));
        b.push(Block::Code(
            e.op.static_eqs
                .iter()
                .map(|(l, g)| format!("{l}: {} = 0\n", r.fmt(g)))
                .collect(),
        ));
    }
    if !e.op.static_readings.is_empty() {
        b.push(Block::Text(
            "The measured outputs read at rest (observed with the rest state; used with the static balance):".into(),
        ));
        b.push(Block::Code(
            e.op.static_readings
                .iter()
                .map(|(l, g)| format!("{l}: {}\n", r.fmt(g)))
                .collect(),
        ));
    }
}

/// The nonzero entries of the linearised model, one per line.
fn linear_model_code(r: &Report, e: &Experiment) -> String {
    let mut code = String::new();
    let mut mat = |name: &str, m: &[Vec<RatFunc>], rows: &[String], cols: &[String]| {
        for (i, row) in m.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                if !v.is_zero() {
                    let _ = writeln!(
                        code,
                        "{name}[{}, {}] = {}",
                        rows.get(i).map(String::as_str).unwrap_or("?"),
                        cols.get(j).map(String::as_str).unwrap_or("?"),
                        r.fmt(v)
                    );
                }
            }
        }
    };
    let l = &e.lin;
    if let Some(em) = &l.e {
        mat("E", em, &l.state_names, &l.state_names);
    }
    mat("A", &l.a, &l.state_names, &l.state_names);
    mat("B", &l.b, &l.state_names, &l.input_names);
    mat("C", &l.c, &l.output_names, &l.state_names);
    mat("D", &l.d, &l.output_names, &l.input_names);
    if let Some(x0) = &l.x0 {
        for (n, v) in l.state_names.iter().zip(x0) {
            if !v.is_zero() {
                let _ = writeln!(code, "x(0) - x_op [{n}] = {}", r.fmt(v));
            }
        }
    }
    code
}

/// One transfer function with its named coefficients and their values.
fn tf_code(r: &Report, t: &Tf) -> String {
    let mut code = format!("{}\n{}\n", tf_title(t), tf_shape(t));
    if t.num.is_empty() {
        code.push_str(
            "  (identically zero: this input does not reach this output at the operating point)\n",
        );
    }
    if let Some(c) = &t.cancelled {
        let _ = writeln!(
            code,
            "  (pole-zero cancellation: the factor {} of order {} cancels; order {} -> {})",
            r.fmt(&RatFunc::from_poly(c.clone())),
            t.full_order - t.order(),
            t.full_order,
            t.order()
        );
    }
    let rows: Vec<(String, String, String)> = t
        .named_coefficients()
        .into_iter()
        .map(|(name, _, c)| (name, r.fmt(&c), coeff_value(r, &c)))
        .collect();
    let w = rows.iter().map(|x| x.1.chars().count()).max().unwrap_or(0);
    for (name, expr, v) in rows {
        if v.is_empty() {
            let _ = writeln!(code, "  {name:<8} = {expr}");
        } else {
            let _ = writeln!(
                code,
                "  {name:<8} = {expr:<w$}  (= {v} at the nominal values)"
            );
        }
    }
    code
}

/// Each experiment's verdicts beside the joint ones.
fn per_experiment_table(r: &Report, b: &mut Vec<Block>) {
    if r.per_experiment.is_empty() {
        return;
    }
    b.push(Block::Heading(2, "Each experiment alone".into()));
    let mut header = vec!["parameter".to_string()];
    header.extend(r.per_experiment.iter().map(|(n, _)| format!("`{n}`")));
    header.push("together".into());
    let rows = r
        .verdicts
        .params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut row = vec![format!("`{}`", p.name)];
            for (_, a) in &r.per_experiment {
                row.push(a.params.get(i).map(verdict_cell).unwrap_or_default());
            }
            row.push(verdict_cell(p));
            row
        })
        .collect();
    b.push(Block::Table(header, rows));
}

fn method_blocks(r: &Report, b: &mut Vec<Block>) {
    b.push(Block::Heading(2, "Method".into()));
    b.push(Block::List(vec![
        "Exact linearisation of the compiled model (symbolic derivatives of its expression DAG), known parameters as exact rationals, estimated ones as symbols; the mass matrix kept in the descriptor matrix E, never inverted; transfer functions as ratios of determinants of sE - A and its bordered forms (fraction-free elimination), cancelled by a multivariate GCD where a common factor in s exists. A pure output delay T multiplies the responses by e^(-sT) and is observed as a coefficient of its own.".into(),
        format!(
            "Local identifiability: generic rank of the Jacobian of the coefficient map, exact modulo the prime 2^61 - 1 at two random points (seed {:#x}). Global identifiability and the number of solutions: c(p) = c(p*) solved at the random point p* with a Groebner basis over the same field (denominators saturated away). A wrong verdict needs the random point to be a root of a nonzero polynomial of degree <= {} (Schwartz-Zippel): probability <= {:.1e}; the Groebner step holds outside a proper algebraic subset of points as well.",
            r.seed, r.verdicts.degree_bound, r.verdicts.failure_probability
        ),
        "Sign constraints: a local parameter's minimal polynomial is computed over the rationals at a random point inside the bounds and its real roots inside the bounds are counted (Sturm).".into(),
    ]));
}

/// The structural verdict beside the interval on the data.
fn practical_blocks(r: &Report, p: &super::practical::Practical, b: &mut Vec<Block>) {
    b.push(Block::Heading(
        2,
        "Structural and practical identifiability side by side".into(),
    ));
    b.push(Block::Text(format!(
        "The same parameters fitted to the data ({}; RMSE {}{}): the 95 % interval from the Fisher matrix at the fit. \
         Structural verdicts hold for ideal, noise-free data of the linearisation; the data may separate what the linearisation ties \
         (a nonlinearity the experiments reach, such as a muscle going slack) or leave loose what it allows.",
        p.trials.join(", "),
        fmt_sig(p.rmse),
        if p.converged { "" } else { ", the fit did not converge" }
    )));
    let structural = |name: &str| {
        r.with_static
            .as_ref()
            .unwrap_or(&r.verdicts)
            .params
            .iter()
            .find(|q| q.name == name)
            .map(|q| q.verdict.as_str())
            .unwrap_or("")
    };
    let rows = p
        .params
        .iter()
        .map(|q| {
            vec![
                format!("`{}`", q.name),
                structural(&q.name).to_string(),
                fmt_sig(q.value),
                format!("[{}, {}]", fmt_sig(q.ci95[0]), fmt_sig(q.ci95[1])),
                if q.identifiable {
                    "pinned down"
                } else {
                    "loose"
                }
                .to_string(),
            ]
        })
        .collect();
    b.push(Block::Table(
        [
            "parameter",
            "structural",
            "fitted (SI)",
            "95 % interval",
            "on these data",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    ));
}

fn strip_ticks(s: &str) -> String {
    s.replace('`', "")
}

pub fn text(r: &Report) -> String {
    let mut o = String::new();
    for bl in blocks(r) {
        match bl {
            Block::Heading(1, t) => {
                let t = strip_ticks(&t);
                let _ = writeln!(o, "{t}\n{}\n", "=".repeat(t.chars().count()));
            }
            Block::Heading(_, t) => {
                let t = strip_ticks(&t);
                let _ = writeln!(o, "{t}\n{}\n", "-".repeat(t.chars().count()));
            }
            Block::Text(t) => {
                let _ = writeln!(o, "{}\n", strip_ticks(&t));
            }
            Block::List(items) => {
                for i in items {
                    let _ = writeln!(o, "  - {}", strip_ticks(&i));
                }
                o.push('\n');
            }
            Block::Code(c) => {
                for l in c.lines() {
                    let _ = writeln!(o, "    {l}");
                }
                o.push('\n');
            }
            Block::Table(h, rows) => {
                let h: Vec<String> = h.iter().map(|c| strip_ticks(c)).collect();
                let rows: Vec<Vec<String>> = rows
                    .iter()
                    .map(|r| r.iter().map(|c| strip_ticks(c)).collect())
                    .collect();
                let mut w: Vec<usize> = h.iter().map(|c| c.chars().count()).collect();
                for r in &rows {
                    for (k, c) in r.iter().enumerate() {
                        if k < w.len() {
                            w[k] = w[k].max(c.chars().count());
                        }
                    }
                }
                let line = |cells: &[String]| -> String {
                    let mut s = String::from("  ");
                    for (k, c) in cells.iter().enumerate() {
                        let pad = w
                            .get(k)
                            .copied()
                            .unwrap_or(0)
                            .saturating_sub(c.chars().count());
                        s.push_str(c);
                        if k + 1 < cells.len() {
                            s.push_str(&" ".repeat(pad + 2));
                        }
                    }
                    s.trim_end().to_string()
                };
                let _ = writeln!(o, "{}", line(&h));
                for r in &rows {
                    let _ = writeln!(o, "{}", line(r));
                }
                o.push('\n');
            }
        }
    }
    o
}

pub fn markdown(r: &Report) -> String {
    let mut o = String::new();
    for bl in blocks(r) {
        match bl {
            Block::Heading(k, t) => {
                let _ = writeln!(o, "{} {t}\n", "#".repeat(k));
            }
            Block::Text(t) => {
                let _ = writeln!(o, "{t}\n");
            }
            Block::List(items) => {
                for i in items {
                    let _ = writeln!(o, "- {i}");
                }
                o.push('\n');
            }
            Block::Code(c) => {
                let _ = writeln!(o, "```\n{}```\n", c);
            }
            Block::Table(h, rows) => {
                let esc = |c: &str| c.replace('|', "\\|");
                let _ = writeln!(
                    o,
                    "| {} |",
                    h.iter().map(|c| esc(c)).collect::<Vec<_>>().join(" | ")
                );
                let _ = writeln!(o, "|{}", "---|".repeat(h.len()));
                for r in rows {
                    let _ = writeln!(
                        o,
                        "| {} |",
                        r.iter().map(|c| esc(c)).collect::<Vec<_>>().join(" | ")
                    );
                }
                o.push('\n');
            }
        }
    }
    o
}

fn analysis_json(r: &Report, a: &Analysis) -> Value {
    let mut params = serde_json::Map::new();
    for p in &a.params {
        let info = r.params.iter().find(|i| i.name == p.name);
        let mut v = json!({
            "verdict": p.verdict.as_str(),
            "enters": !p.absent,
        });
        if let Some(k) = p.solutions {
            v["solutions"] = json!(k);
        }
        if let Some(k) = p.within_bounds {
            v["solutions_within_bounds"] = json!(k);
            v["unique_within_bounds"] = json!(p.unique_within_bounds);
        }
        if let Some(i) = info {
            v["bounds"] = json!([finite(i.lower), finite(i.upper)]);
            if i.nominal.is_finite() {
                v["nominal"] = json!(i.nominal);
            }
        }
        params.insert(p.name.clone(), v);
    }
    json!({
        "parameters": params,
        "rank": a.rank,
        "combinations": a.combinations.iter().map(|c| json!({
            "expr": c.expr, "parameters": c.parameters, "kind": c.kind, "global": c.global,
            "weights": c.weights,
        })).collect::<Vec<_>>(),
        "if_known": a.if_known.iter().map(|k| json!({
            "parameters": k.parameters, "then": k.then.as_str(), "checked": k.checked,
        })).collect::<Vec<_>>(),
        "notes": a.notes,
    })
}

fn finite(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

fn tf_json(r: &Report, t: &Tf) -> Value {
    json!({
        "input": t.input,
        "output": t.output,
        "kind": if t.input.is_some() { "transfer_function" } else { "initial_condition" },
        "form": tf_shape(t),
        "order": t.order(),
        "full_order": t.full_order,
        "cancelled": t.cancelled.as_ref().map(|c| r.fmt(&RatFunc::from_poly(c.clone()))),
        "numerator": t.num.iter().map(|c| r.fmt(c)).collect::<Vec<_>>(),
        "denominator": t.den.iter().map(|c| r.fmt(c)).collect::<Vec<_>>(),
        "coefficients": t.named_coefficients().iter().map(|(n, k, c)| json!({
            "name": n, "power": k, "expr": r.fmt(c),
            "value": c.eval_f64(&r.syms.nominal_point()),
        })).collect::<Vec<_>>(),
    })
}

pub fn json(r: &Report) -> Value {
    let main = analysis_json(r, &r.verdicts);
    let exps: Vec<Value> = r
        .experiments
        .iter()
        .map(|e| {
            let states = |vals: &[f64]| -> Value {
                let mut m = serde_json::Map::new();
                for (n, v) in e.lin.state_names.iter().zip(vals) {
                    m.insert(n.clone(), json!(v));
                }
                Value::Object(m)
            };
            let alone = r
                .per_experiment
                .iter()
                .find(|(n, _)| *n == e.name)
                .map(|(_, a)| {
                    let mut m = serde_json::Map::new();
                    for p in &a.params {
                        m.insert(p.name.clone(), json!(p.verdict.as_str()));
                    }
                    Value::Object(m)
                });
            json!({
                "name": e.name,
                "operating_point": {
                    "kind": e.op.kind,
                    "states": states(&e.op.states_f64),
                    "start": states(&e.op.start_f64),
                    "rest_given": e.op.rest_given,
                },
                "switches": e.op.switches,
                "inputs": e.lin.input_names,
                "outputs": e.lin.output_names,
                "transfer_functions": e.tfs.iter().map(|t| tf_json(r, t)).collect::<Vec<_>>(),
                "static_balance": e.op.static_eqs.iter().map(|(l, g)| json!({"what": l, "expr": r.fmt(g)})).collect::<Vec<_>>(),
                "static_readings": e.op.static_readings.iter().map(|(l, g)| json!({"what": l, "expr": r.fmt(g)})).collect::<Vec<_>>(),
                "side": e.lin.side,
                "delays": e.lin.output_names.iter().zip(&e.lin.delays).filter_map(|(o, d)| d.as_ref().map(|d| json!({"output": o, "expr": r.fmt(d)}))).collect::<Vec<_>>(),
                "notes": e.op.notes,
                "approximated_constants": e.op.approximated.len(),
                "verdicts_alone": alone,
            })
        })
        .collect();
    let mut parameters = main["parameters"].clone();
    if let Some(p) = &r.practical {
        for q in &p.params {
            if let Some(v) = parameters.get_mut(&q.name) {
                v["practical"] = json!({
                    "value": q.value, "ci95": q.ci95, "identifiable": q.identifiable, "at_bound": q.at_bound,
                });
            }
        }
    }
    json!({
        "model": r.model,
        "subject": r.subject,
        "parameters": parameters,
        "practical": r.practical.as_ref().map(|p| json!({"trials": p.trials, "rmse": p.rmse, "converged": p.converged})),
        "rank": main["rank"],
        "combinations": main["combinations"],
        "if_known": main["if_known"],
        "with_static_balance": r.with_static.as_ref().map(|a| analysis_json(r, a)),
        "experiments": exps,
        "method": {
            "local": "generic rank of the Jacobian of the transfer-function coefficients, exact modulo 2^61-1 at random points",
            "global": "Groebner basis of c(p) = c(p*) over the same prime field at a random point p*",
            "prime": super::field::P,
            "seed": r.seed,
            "degree_bound": r.verdicts.degree_bound,
            "failure_probability": r.verdicts.failure_probability,
        },
        "notes": r
            .notes
            .iter()
            .cloned()
            .chain(main["notes"].as_array().into_iter().flatten().filter_map(|v| v.as_str().map(String::from)))
            .collect::<Vec<String>>(),
    })
}
