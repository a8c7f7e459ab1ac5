//! Passive joint torques beyond damping, friction and limits: a constant
//! torque (resting muscle tone seen at the joint), a linear spring about a
//! rest position, and exponential passive torques past a position (Riener
//! and Edrich style: stiffness K at the position, growing as exp(C d)).

use super::Ctx;
use crate::diag::Diagnostic;
use crate::ir::Switch;
use crate::ir::expr::Func;
use crate::syntax::ast::{JointKind, LimitSide};
use crate::units::Dim;

impl Ctx<'_> {
    /// The constant torque, spring and passive torques of every joint,
    /// with their energies (so `energy.total` stays conserved).
    pub(super) fn build_passive_torques(&mut self) {
        let f = self.file;
        for (ji, j) in f.joints.iter().enumerate() {
            let Some(g) = self.mech.joints.get(ji).cloned() else {
                continue;
            };
            let (pos_dim, tq_dim) = if j.kind == JointKind::Hinge {
                (Dim::ANGLE, Dim::TORQUE)
            } else {
                (Dim::LENGTH, Dim::FORCE)
            };
            let stiff_dim = tq_dim.div(pos_dim);
            let name = &j.name.name;
            let zero = self.dag.constant(0.0);
            let mut total = zero;
            if let Some(te) = &j.torque
                && let Some((t, _)) = self.lower_value(te, tq_dim, "a constant joint torque")
            {
                total = self.dag.add(total, t);
                // Its potential: -tau q.
                let tq = self.dag.mul(t, g.rel);
                let e = self.dag.neg(tq);
                self.elastic.push(e);
            }
            if let Some((ke, re)) = &j.spring
                && let Some((k, kv)) = self.lower_value(ke, stiff_dim, "a joint stiffness")
                && let Some((rest, _)) = self.lower_value(re, pos_dim, "a rest position")
            {
                if kv < 0.0 {
                    self.push(
                        Diagnostic::error("a joint stiffness must not be negative").at(ke.span),
                    );
                }
                let d = self.dag.sub(g.rel, rest);
                let kd = self.dag.mul(k, d);
                let t = self.dag.neg(kd);
                total = self.dag.add(total, t);
                let e = self.spring_energy(k, d, None);
                self.elastic.push(e);
            }
            for (pi, p) in j.passive.iter().enumerate() {
                if let Some(t) = self.passive_torque(name, pi, p, &g.rel, pos_dim, stiff_dim) {
                    total = self.dag.add(total, t);
                }
            }
            self.add_generalized(total, &g.jac);
            self.quantity(
                &format!("{name}.passive_torque"),
                tq_dim,
                total,
                "constant, spring and exponential passive torque",
            );
        }
    }

    /// One exponential passive torque: -s K (exp(C d) - 1) / C inside
    /// (depth d = s (q - at) > 0, s = +1 above, -1 below), zero outside.
    fn passive_torque(
        &mut self,
        joint: &str,
        index: usize,
        p: &crate::syntax::ast::Passive,
        rel: &crate::ir::expr::NodeId,
        pos_dim: Dim,
        stiff_dim: Dim,
    ) -> Option<crate::ir::expr::NodeId> {
        let (at, _) = self.lower_value(&p.at, pos_dim, "a passive-torque position")?;
        let (k, kv) = self.lower_value(&p.stiffness, stiff_dim, "a passive stiffness")?;
        let (c, cv) = self.lower_value(&p.curvature, Dim::NONE.div(pos_dim), "a curvature")?;
        if kv < 0.0 {
            self.push(
                Diagnostic::error("a passive stiffness must not be negative").at(p.stiffness.span),
            );
        }
        if !(cv > 0.0) {
            self.push(
                Diagnostic::error("a passive curvature must be positive").at(p.curvature.span),
            );
            return None;
        }
        let (sign, label) = match p.side {
            LimitSide::Above => (1.0, "above"),
            LimitSide::Below => (-1.0, "below"),
        };
        let s = self.dag.constant(sign);
        let dq = self.dag.sub(*rel, at);
        let depth = self.dag.mul(s, dq);
        let inside = self.add_switch(Switch {
            name: format!(
                "{joint}.passive_{label}{}",
                if index > 0 {
                    format!("{index}")
                } else {
                    String::new()
                }
            ),
            zero_crossing: depth,
            guard: None,
            init_only: false,
            description: format!("past the {label} passive-torque position of `{joint}`"),
        });
        let one = self.dag.constant(1.0);
        let cd = self.dag.mul(c, depth);
        let ex = self.dag.func(Func::Exp, cd);
        let grow = self.dag.sub(ex, one);
        let kg = self.dag.mul(k, grow);
        let mag = self.dag.div(kg, c);
        let t = self.dag.mul(s, mag);
        let t = self.dag.neg(t);
        let zero = self.dag.constant(0.0);
        // Energy K (exp(C d) - 1 - C d) / C^2 inside.
        let g2 = self.dag.sub(grow, cd);
        let kg2 = self.dag.mul(k, g2);
        let c2 = self.dag.powi(c, 2);
        let e = self.dag.div(kg2, c2);
        let e = self.dag.select(inside, e, zero);
        self.elastic.push(e);
        Some(self.dag.select(inside, t, zero))
    }
}
