//! Physical sanity over the whole joint range, outputs and start overrides.
//!
//! Geometry that is valid at the start can fail elsewhere in the range (a
//! muscle path through its wrapping circle, a tendon longer than its path),
//! so every geometric condition is evaluated on a grid over the declared
//! ranges of all coordinates, and the mass matrix is checked to be positive
//! definite there.

use super::lower::{Scope, show_dim};
use super::{Ctx, Override};
use crate::diag::Diagnostic;
use crate::eval::tape::{Program, Registers};
use crate::ir::InputKind;
use crate::ir::expr::{Leaves, NodeId};
use crate::syntax::ast::{JointKind, Span};
use crate::units::Dim;

/// Compiled switch functions and checks, to evaluate many samples fast.
pub(super) struct SampleTapes {
    zc: Program,
    zc_regs: Registers,
    chk: Program,
    chk_regs: Registers,
    x: Vec<f64>,
    u: Vec<f64>,
    modes: Vec<bool>,
}

impl SampleTapes {
    pub(super) fn new(cx: &Ctx, roots: &[NodeId]) -> SampleTapes {
        let p: Vec<f64> = cx.params.iter().map(|p| p.value).collect();
        let zc_roots: Vec<NodeId> = cx.switches.iter().map(|s| s.zero_crossing).collect();
        let zc = Program::new(&cx.dag, &zc_roots);
        let chk = Program::new(&cx.dag, roots);
        let mut zc_regs = zc.registers();
        zc.set_params(&mut zc_regs, &p);
        let mut chk_regs = chk.registers();
        chk.set_params(&mut chk_regs, &p);
        SampleTapes {
            zc,
            zc_regs,
            chk,
            chk_regs,
            x: vec![0.0; cx.states.len()],
            u: vec![0.0; cx.inputs.len()],
            modes: vec![false; cx.switches.len()],
        }
    }
}

/// A condition `expr > 0` that must hold over the whole range.
#[derive(Clone, Debug)]
pub struct GeomCheck {
    pub expr: NodeId,
    pub message: String,
    pub span: Span,
    pub help: String,
    /// Checks that must hold at a sample for this one to be evaluated there.
    pub requires: Vec<usize>,
}

/// A muscle's length and moment arms, which must be continuous over the range.
#[derive(Clone, Debug)]
pub struct PathCheck {
    pub muscle: String,
    pub span: Span,
    pub length: NodeId,
    pub arms: Vec<NodeId>,
}

impl Ctx<'_> {
    pub(super) fn coord_dim(&self, i: usize) -> Dim {
        if self.file.joints[self.coords[i].joint].kind == JointKind::Hinge {
            Dim::ANGLE
        } else {
            Dim::LENGTH
        }
    }

    pub(super) fn build_outputs(&mut self) {
        let n = self.mech.dof;
        for i in 0..n {
            let c = self.coords[i].name.clone();
            let d = self.coord_dim(i);
            let q = self.dag.state(i);
            let qd = self.dag.state(n + i);
            self.quantity(&c, d, q, "coordinate");
            self.quantity(
                &format!("{c}_dot"),
                d.div(Dim::TIME),
                qd,
                "coordinate velocity",
            );
        }
        for (i, st) in self.states.clone().iter().enumerate().skip(2 * n) {
            let node = self.dag.state(i);
            self.quantity(&st.name, st.unit.dim, node, "internal state");
        }
        for (i, u) in self.inputs.clone().iter().enumerate() {
            let node = self.dag.input(i);
            let dim = match u.kind {
                InputKind::Contractile(_) => Dim::FORCE,
                InputKind::Torque(_) => u.unit.dim,
            };
            self.quantity(&u.name, dim, node, "input");
        }
        self.build_sensors();
        let f = self.file;
        let mut outs = Vec::new();
        for o in &f.outputs {
            let name = o.as_name().unwrap_or_default();
            if self.quantities.iter().any(|q| q.name == name) {
                if !outs.contains(&name) {
                    outs.push(name);
                }
            } else {
                let hint =
                    super::names::closest(&name, self.quantities.iter().map(|q| q.name.as_str()));
                let mut d = Diagnostic::error(format!("unknown output `{name}`")).at(o.span);
                d = match hint {
                    Some(h) => d.help(format!("did you mean `{h}`?")),
                    None => d.help("outputs are coordinates, their `_dot`, sensors and quantities such as `biceps.force`, `energy.total`"),
                };
                self.push(d);
            }
        }
        if outs.is_empty() {
            for i in 0..n {
                outs.push(self.coords[i].name.clone());
            }
            for i in 0..n {
                outs.push(format!("{}_dot", self.coords[i].name));
            }
            for s in &f.sensors {
                outs.push(s.name.name.clone());
            }
        }
        self.outputs = outs;
    }

    fn override_value(
        &mut self,
        name: &str,
        dim: Dim,
        scope: Scope,
        what: &str,
    ) -> Option<(NodeId, Option<Span>)> {
        let (ov, span) = self.overrides.get(name).cloned()?;
        match ov {
            Override::Expr(e) => {
                if scope == Scope::Signal {
                    let (n, d) = self.lower(&e, scope)?;
                    if !d.compatible(dim) {
                        self.push(
                            Diagnostic::error(format!(
                                "unit mismatch: {what} `{name}` must be {}, found {}",
                                show_dim(dim),
                                show_dim(d)
                            ))
                            .at(e.span),
                        );
                        return None;
                    }
                    Some((n, span))
                } else {
                    self.lower_as(&e, scope, dim, what).map(|n| (n, span))
                }
            }
            Override::Value(v, unit, text) => {
                if let Some(u) = unit
                    && !u.dim.compatible(dim)
                {
                    self.push(Diagnostic::error(format!(
                        "--set {text}: unit mismatch: `{name}` is {}, the value is {}",
                        show_dim(dim),
                        show_dim(u.dim)
                    )));
                    return None;
                }
                Some((self.dag.constant(v), None))
            }
        }
    }

    pub(super) fn apply_start_overrides(&mut self) {
        let n = self.mech.dof;
        for i in 0..n {
            let c = self.coords[i].name.clone();
            let d = self.coord_dim(i);
            if let Some((node, _)) = self.override_value(&c, d, Scope::Static, "a start position") {
                self.states[i].start = node;
            }
            if let Some((node, _)) = self.override_value(
                &format!("{c}_dot"),
                d.div(Dim::TIME),
                Scope::Static,
                "a start velocity",
            ) {
                self.states[n + i].start = node;
            }
        }
    }

    pub(super) fn apply_input_overrides(&mut self) {
        for i in 0..self.inputs.len() {
            let name = self.inputs[i].name.clone();
            let dim = match &self.inputs[i].kind {
                // A force, or with `max` an activation (no unit).
                InputKind::Contractile(_) | InputKind::Torque(_) => self.inputs[i].unit.dim,
            };
            if let Some((node, _)) = self.override_value(&name, dim, Scope::Signal, "the input") {
                self.inputs[i].signal = node;
            }
        }
    }

    /// Leaves for a static evaluation at given coordinates (velocities and
    /// inputs zero), with every switch's mode taken from its sign there.
    pub(super) fn eval_at(&self, tapes: &mut SampleTapes, q: &[f64]) -> Vec<f64> {
        let SampleTapes {
            zc,
            zc_regs,
            chk,
            chk_regs,
            x,
            u,
            modes,
        } = tapes;
        x[..q.len()].copy_from_slice(q);
        // Two passes: a switch function may itself depend on another mode.
        for _ in 0..2 {
            zc.eval(zc_regs, 0.0, x, u, modes);
            for (k, m) in modes.iter_mut().enumerate() {
                *m = zc.root(zc_regs, k) > 0.0;
            }
        }
        chk.eval(chk_regs, 0.0, x, u, modes);
        (0..chk.n_roots()).map(|k| chk.root(chk_regs, k)).collect()
    }

    /// Sample points over the product of the coordinate ranges.
    pub(super) fn samples(&self) -> Vec<Vec<f64>> {
        let n = self.mech.dof;
        if n == 0 {
            return vec![vec![]];
        }
        let per: usize = match n {
            1 => 181,
            2 => 25,
            3 => 11,
            _ => 0,
        };
        let at = |i: usize, k: usize, m: usize| {
            let (lo, hi) = self.ranges[i];
            lo + (hi - lo) * k as f64 / (m - 1) as f64
        };
        if per > 0 {
            let total = per.pow(n as u32);
            (0..total)
                .map(|mut idx| {
                    (0..n)
                        .map(|i| {
                            let k = idx % per;
                            idx /= per;
                            at(i, k, per)
                        })
                        .collect()
                })
                .collect()
        } else {
            // Deterministic pseudo-random samples plus the corners' centre.
            let mut s: u64 = 0x9e3779b97f4a7c15;
            (0..2000)
                .map(|_| {
                    (0..n)
                        .map(|i| {
                            s ^= s << 13;
                            s ^= s >> 7;
                            s ^= s << 17;
                            let (lo, hi) = self.ranges[i];
                            lo + (hi - lo) * ((s >> 11) as f64 / (1u64 << 53) as f64)
                        })
                        .collect()
                })
                .collect()
        }
    }

    pub(super) fn show_coords(&self, q: &[f64]) -> String {
        q.iter()
            .enumerate()
            .map(|(i, v)| {
                if self.coord_dim(i) == Dim::ANGLE {
                    format!("{} = {:.1} deg", self.coords[i].name, v.to_degrees())
                } else {
                    format!("{} = {:.4} m", self.coords[i].name, v)
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    pub(super) fn sanity(&mut self) {
        let n = self.mech.dof;
        // Starts inside the declared ranges.
        let p: Vec<f64> = self.params.iter().map(|p| p.value).collect();
        let mut q0 = Vec::with_capacity(n);
        for i in 0..n {
            let v = self.dag.eval(
                self.states[i].start,
                &Leaves {
                    params: &p,
                    states: &[],
                    inputs: &[],
                    time: 0.0,
                    modes: &[],
                },
            );
            q0.push(v);
            let (lo, hi) = self.ranges[i];
            if !v.is_finite() || v < lo - 1e-12 || v > hi + 1e-12 {
                let name = self.coords[i].name.clone();
                let span = self.start_span(i);
                let (shown, unit, slo, shi) = if self.coord_dim(i) == Dim::ANGLE {
                    (v.to_degrees(), "deg", lo.to_degrees(), hi.to_degrees())
                } else {
                    (v, "m", lo, hi)
                };
                let mut msg = format!(
                    "the start of `{name}` ({shown:.4} {unit}) lies outside its range [{slo:.4}, {shi:.4}] {unit}"
                );
                // A start from the command line has no place in the file: name the argument.
                if let Some((Override::Value(_, _, text), _)) = self.overrides.get(&name) {
                    msg = format!("--set {text}: {msg}");
                }
                let mut d = Diagnostic::error(msg)
                    .help("start inside the joint's `range`, or widen the range");
                if let Some(s) = span {
                    d = d.at(s);
                }
                self.push(d);
            }
        }
        let mut limit_outside = Vec::new();
        for (ji, j) in self.file.joints.iter().enumerate() {
            for lim in &j.limits {
                if let Some((_, at)) = self.lower_value(&lim.at, self.coord_dim(ji), "a limit") {
                    let v = q0[ji];
                    let beyond = match lim.side {
                        crate::syntax::ast::LimitSide::Above => v > at + 1e-12,
                        crate::syntax::ast::LimitSide::Below => v < at - 1e-12,
                    };
                    if beyond && !j.coordinate.as_ref().is_some_and(|c| c.absolute) {
                        limit_outside.push((ji, lim.span));
                    }
                }
            }
        }
        for (ji, sp) in limit_outside {
            let name = self.coords[ji].name.clone();
            let d = Diagnostic::warning(format!("the start of `{name}` lies inside a soft joint limit, which pushes from the release on"))
                .at(self.start_span(ji).unwrap_or(sp))
                .help("intended for a protocol like thesis exp3 (45 deg, inside the 50 deg flexion limit); otherwise start within the limits");
            self.push(d);
        }
        if self.has_errors() {
            return;
        }
        // Geometry over the range.
        let checks = self.geometry.clone();
        let roots: Vec<NodeId> = checks
            .iter()
            .map(|c| c.expr)
            .chain(self.mass_check_roots().iter().copied())
            .collect();
        let mut failed = vec![false; checks.len()];
        let mut mass_failed = false;
        let mut tapes = SampleTapes::new(self, &roots);
        for q in self.samples() {
            let v = self.eval_at(&mut tapes, &q);
            for (k, c) in checks.iter().enumerate() {
                let meaningful = c.requires.iter().all(|&r| v[r] > 0.0);
                if !failed[k] && meaningful && !(v[k] > 0.0) {
                    failed[k] = true;
                    let at = self.show_coords(&q);
                    self.push(
                        Diagnostic::error(format!("{} (at {at})", c.message))
                            .at(c.span)
                            .help(c.help.clone()),
                    );
                }
            }
            if !mass_failed && n > 0 && !self.positive_definite(&v[checks.len()..]) {
                mass_failed = true;
                let at = self.show_coords(&q);
                let span = self
                    .file
                    .segments
                    .iter()
                    .find(|s| matches!(s.kind, crate::syntax::ast::SegmentKind::Moving(_)))
                    .map(|s| s.name.span)
                    .unwrap_or_default();
                self.push(
                        Diagnostic::error(format!("the mass matrix is not positive definite (at {at})"))
                            .at(span)
                            .help("a coordinate moves no mass or inertia there: give the segment an inertia, or check a slider's axis"),
                    );
            }
        }
        // Jumps only mean something where the geometry is valid.
        if !failed.contains(&true) {
            self.continuity();
            self.check_roles();
        }
    }

    /// What shows M positive definite: M itself, or the recursion's pivots.
    fn mass_check_roots(&self) -> &[NodeId] {
        if self.mech.pivots.is_empty() {
            &self.mech.mass_matrix
        } else {
            &self.mech.pivots
        }
    }

    fn positive_definite(&self, values: &[f64]) -> bool {
        let n = self.mech.dof;
        if !values.iter().all(|x| x.is_finite()) {
            return false;
        }
        if !self.mech.pivots.is_empty() {
            return values.iter().all(|&d| d > 0.0);
        }
        let mm = nalgebra::DMatrix::from_row_slice(n, n, values);
        nalgebra::linalg::Cholesky::new(mm).is_some()
    }

    fn start_span(&self, i: usize) -> Option<Span> {
        let name = &self.coords[i].name;
        match self.overrides.get(name) {
            Some((_, Some(span))) => Some(*span),
            Some((_, None)) => None,
            None => {
                let j = &self.file.joints[self.coords[i].joint];
                j.coordinate
                    .as_ref()
                    .and_then(|c| c.start.as_ref().map(|s| s.span).or(Some(c.span)))
            }
        }
    }
}
