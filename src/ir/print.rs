//! Readable text of the compiled equations (`msk ode`).
//!
//! Subexpressions used more than once are printed once as named
//! intermediates (`v3 = sin(theta)`), so the text has the size of the DAG,
//! not of the expanded trees.

use super::expr::{Dag, Node, NodeId};
use super::{Model, Role, StateKind};
use crate::units::{from_si, si_name};
use std::collections::HashMap;
use std::fmt::Write;

/// Names of the leaves and of the shared intermediates.
pub struct Namer<'a> {
    model: &'a Model,
    shared: HashMap<NodeId, String>,
}

impl<'a> Namer<'a> {
    /// Chooses intermediates among the nodes reachable from `roots`.
    pub fn new(model: &'a Model, roots: &[NodeId]) -> Namer<'a> {
        let dag = &model.dag;
        let reach = dag.reachable(roots);
        let mut uses: HashMap<NodeId, usize> = HashMap::new();
        for id in &reach {
            for c in dag.node(*id).children() {
                *uses.entry(c).or_default() += 1;
            }
        }
        let mut shared = HashMap::new();
        let mut k = 0;
        for id in &reach {
            let n = dag.node(*id);
            let trivial = n.is_leaf() || matches!(n, Node::Neg(a) if dag.node(a).is_leaf());
            if !trivial && uses.get(id).copied().unwrap_or(0) > 1 {
                shared.insert(*id, format!("v{k}"));
                k += 1;
            }
        }
        Namer { model, shared }
    }

    /// The shared intermediates in dependency order, as `name = expr` lines.
    pub fn definitions(&self) -> Vec<(String, String)> {
        let mut ids: Vec<&NodeId> = self.shared.keys().collect();
        ids.sort();
        ids.iter()
            .map(|id| (self.shared[id].clone(), self.body(**id)))
            .collect()
    }

    fn leaf(&self, n: Node) -> Option<String> {
        let m = self.model;
        Some(match n {
            Node::Const(b) => fmt_num(f64::from_bits(b)),
            Node::Param(i) => m
                .params
                .get(i as usize)
                .map(|p| p.name.clone())
                .unwrap_or_else(|| format!("p{i}")),
            Node::State(i) => m
                .states
                .get(i as usize)
                .map(|s| s.name.clone())
                .unwrap_or_else(|| format!("x{i}")),
            Node::Input(i) => m
                .inputs
                .get(i as usize)
                .map(|s| s.name.clone())
                .unwrap_or_else(|| format!("u{i}")),
            Node::Time => "t".into(),
            _ => return None,
        })
    }

    /// Text of a node, using intermediate names for shared children.
    pub fn expr(&self, id: NodeId) -> String {
        self.text(id, 0, true)
    }

    fn body(&self, id: NodeId) -> String {
        self.text(id, 0, false)
    }

    fn text(&self, id: NodeId, parent_prec: u8, use_name: bool) -> String {
        let dag: &Dag = &self.model.dag;
        if use_name && let Some(name) = self.shared.get(&id) {
            return name.clone();
        }
        let n = dag.node(id);
        if let Some(l) = self.leaf(n) {
            if matches!(n, Node::Const(_)) && l.starts_with('-') && parent_prec > 0 {
                return format!("({l})");
            }
            return l;
        }
        let (prec, s) = match n {
            Node::Add(a, b) => (
                1,
                format!("{} + {}", self.text(a, 1, true), self.text(b, 1, true)),
            ),
            Node::Sub(a, b) => (
                1,
                format!("{} - {}", self.text(a, 1, true), self.text(b, 2, true)),
            ),
            Node::Mul(a, b) => (
                2,
                format!("{} * {}", self.text(a, 2, true), self.text(b, 2, true)),
            ),
            Node::Div(a, b) => (
                2,
                format!("{} / {}", self.text(a, 2, true), self.text(b, 3, true)),
            ),
            Node::Neg(a) => (3, format!("-{}", self.text(a, 3, true))),
            Node::Powi(a, k) => (
                4,
                format!(
                    "{}^{}",
                    self.text(a, 5, true),
                    if k < 0 {
                        format!("({k})")
                    } else {
                        k.to_string()
                    }
                ),
            ),
            Node::Pow(a, b) => (
                4,
                format!("{}^{}", self.text(a, 5, true), self.text(b, 5, true)),
            ),
            Node::Func(f, a) => (5, format!("{}({})", f.name(), self.text(a, 0, true))),
            Node::Atan2(a, b) => (
                5,
                format!(
                    "atan2({}, {})",
                    self.text(a, 0, true),
                    self.text(b, 0, true)
                ),
            ),
            Node::Select(s, a, b) => {
                let sw = self
                    .model
                    .switches
                    .get(s as usize)
                    .map(|s| s.name.as_str())
                    .unwrap_or("?");
                (
                    5,
                    format!(
                        "(if {sw} then {} else {})",
                        self.text(a, 0, true),
                        self.text(b, 0, true)
                    ),
                )
            }
            _ => (5, "?".into()),
        };
        if prec < parent_prec
            || (prec == parent_prec && matches!(n, Node::Pow(..) | Node::Powi(..)))
        {
            format!("({s})")
        } else {
            s
        }
    }
}

pub fn fmt_num(v: f64) -> String {
    if v == std::f64::consts::PI {
        "pi".into()
    } else if v != 0.0 && v.is_finite() && !(1e-6..1e16).contains(&v.abs()) {
        // 1e308 as such, not as 309 digits.
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A number to 6 significant digits without trailing zeros.
pub fn fmt_sig(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if (1e-4..1e7).contains(&a) {
        let digits = (5 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{v:.5e}");
        match s.split_once('e') {
            Some((m, e)) => {
                let m = if m.contains('.') {
                    m.trim_end_matches('0').trim_end_matches('.')
                } else {
                    m
                };
                format!("{m}e{e}")
            }
            None => s,
        }
    }
}

/// The whole compiled model as readable text (`msk ode`).
pub fn model_text(m: &Model) -> String {
    let mut roots = m.dynamics.roots();
    roots.extend(m.switches.iter().map(|s| s.zero_crossing));
    roots.extend(m.frictions.iter().map(|f| f.torque));
    let namer = Namer::new(m, &roots);
    let mut o = String::new();
    write_header(&mut o, m);
    write_params(&mut o, m);
    write_states_and_inputs(&mut o, m, &Namer::new(m, &[]));
    write_switches(&mut o, m, &namer);
    write_equations(&mut o, m, &namer);
    write_outputs(&mut o, m);
    o
}

fn write_header(o: &mut String, m: &Model) {
    let _ = writeln!(
        o,
        "model {}{}",
        m.name,
        if m.title.is_empty() {
            String::new()
        } else {
            format!(" \"{}\"", m.title)
        }
    );
    if let Some(s) = &m.subject {
        let _ = writeln!(o, "subject {s}");
    }
    if let Some(e) = &m.experiment {
        let _ = writeln!(o, "experiment {e}");
    }
}

fn write_params(o: &mut String, m: &Model) {
    let _ = writeln!(o, "\nparameters ({}):", m.params.len());
    for p in &m.params {
        let shown = from_si(p.value, &p.unit);
        let unit = if p.unit.text.is_empty() {
            String::new()
        } else {
            format!(" {}", p.unit.text)
        };
        let role = match &p.role {
            Role::Known => "known".to_string(),
            Role::Estimated {
                lower,
                upper,
                guess,
            } => format!(
                "estimated in [{}, {}], guess {}",
                fmt_num(from_si(*lower, &p.unit)),
                fmt_num(from_si(*upper, &p.unit)),
                fmt_num(from_si(*guess, &p.unit))
            ),
        };
        let _ = writeln!(o, "  {:<10} = {}{unit}   ({role})", p.name, fmt_num(shown));
    }
}

/// Each state with its kind and start, each input with its default signal.
fn write_states_and_inputs(o: &mut String, m: &Model, start_namer: &Namer) {
    let _ = writeln!(o, "\nstates ({}):", m.states.len());
    for (i, s) in m.states.iter().enumerate() {
        let kind = match &s.kind {
            StateKind::Position(_) => "coordinate".to_string(),
            StateKind::Velocity(_) => "velocity".to_string(),
            StateKind::MuscleLength(mu) => format!("internal length of {mu}"),
            StateKind::Activation(mu) => format!("activation of {mu}"),
        };
        let _ = writeln!(
            o,
            "  x{i} {:<12} [{}]  {kind}, start {}",
            s.name,
            si_name(s.unit.dim),
            start_namer.expr(s.start)
        );
    }
    if !m.inputs.is_empty() {
        let _ = writeln!(o, "\ninputs ({}):", m.inputs.len());
        for u in &m.inputs {
            let _ = writeln!(
                o,
                "  {:<10} [{}]  default {}",
                u.name,
                si_name(u.unit.dim),
                start_namer.expr(u.signal)
            );
        }
    }
}

/// The switches and the Coulomb frictions.
fn write_switches(o: &mut String, m: &Model, namer: &Namer) {
    if !m.switches.is_empty() {
        let _ = writeln!(
            o,
            "\nswitches ({}), each on while its function is positive:",
            m.switches.len()
        );
        for s in &m.switches {
            let guard = match s.guard {
                Some((g, on)) => format!(
                    "   (only while {} is {})",
                    m.switches[g].name,
                    if on { "on" } else { "off" }
                ),
                None => String::new(),
            };
            let _ = writeln!(
                o,
                "  {:<22} {}   # {}{guard}",
                s.name,
                namer.expr(s.zero_crossing),
                s.description
            );
        }
    }
    if !m.frictions.is_empty() {
        let _ = writeln!(
            o,
            "\nCoulomb friction (stick-slip, solved as a constraint while stuck):"
        );
        for f in &m.frictions {
            let _ = writeln!(o, "  {}: |torque| <= {}", f.joint, namer.expr(f.torque));
        }
    }
}

/// The intermediates, then x' = f: M(q) q'' = f and the other states.
fn write_equations(o: &mut String, m: &Model, namer: &Namer) {
    let d = &m.dynamics;
    let defs = namer.definitions();
    if !defs.is_empty() {
        let _ = writeln!(o, "\nintermediates:");
        for (n, e) in defs {
            let _ = writeln!(o, "  {n} = {e}");
        }
    }
    let _ = writeln!(o, "\nequations:");
    for i in 0..d.dof {
        let _ = writeln!(o, "  {}' = {}", m.states[i].name, m.states[d.dof + i].name);
    }
    if d.dof == 1 {
        let _ = writeln!(
            o,
            "  {}' = ({}) / ({})",
            m.states[1].name,
            namer.expr(d.forces[0]),
            namer.expr(d.mass_matrix[0])
        );
    } else if d.dof > 1 {
        let _ = writeln!(o, "  M(q) q'' = f, with");
        for r in 0..d.dof {
            for c in r..d.dof {
                let _ = writeln!(
                    o,
                    "    M[{r},{c}] = {}",
                    namer.expr(d.mass_matrix[r * d.dof + c])
                );
            }
        }
        for r in 0..d.dof {
            let _ = writeln!(o, "    f[{r}] = {}", namer.expr(d.forces[r]));
        }
    }
    for (k, e) in d.other.iter().enumerate() {
        let _ = writeln!(
            o,
            "  {}' = {}",
            m.states[2 * d.dof + k].name,
            namer.expr(*e)
        );
    }
}

/// The outputs, with their own intermediates.
fn write_outputs(o: &mut String, m: &Model) {
    let _ = writeln!(o, "\noutputs:");
    let out_roots: Vec<NodeId> = m
        .outputs
        .iter()
        .filter_map(|n| m.quantity(n))
        .map(|q| q.expr)
        .collect();
    let onamer = Namer::new(m, &out_roots);
    for (n, e) in onamer.definitions() {
        let _ = writeln!(o, "  {n} = {e}");
    }
    for name in &m.outputs {
        if let Some(q) = m.quantity(name) {
            let delay = q
                .delay
                .map(|dl| format!("  (delayed by {})", onamer.expr(dl)))
                .unwrap_or_default();
            let _ = writeln!(
                o,
                "  {name} [{}] = {}{delay}",
                si_name(q.dim),
                onamer.expr(q.expr)
            );
        }
    }
}
