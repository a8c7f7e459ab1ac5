//! Muscle paths (straight lines, wrapping around a circle centred on a
//! joint, or ending on such an arc) and muscle force laws (modified and
//! classical Hill, rigid or compliant tendon, optional activation dynamics).
//!
//! Tension is positive; a muscle only pulls. Its generalized force is
//! -F dl/dq, so the moment arm about a coordinate is -dl/dq (the OpenSim
//! convention: positive when the muscle drives the coordinate up).

use super::Ctx;
use super::lower::{Binding, Scope};
use super::muscle_laws::{Law, SPRING, Springs};
use crate::diag::Diagnostic;
use crate::ir::expr::{Node, NodeId};
use crate::ir::{Input, InputKind, State, StateKind};
use crate::syntax::ast::*;
use crate::units::{Dim, Unit};

const DAMPER: Dim = Dim::new(1, 0, -1, 0);

impl Ctx<'_> {
    pub(super) fn build_muscles(&mut self) {
        let f = self.file;
        for m in &f.muscles {
            self.build_muscle(m);
        }
    }

    fn param_or(
        &mut self,
        e: &Option<Expr>,
        dim: Dim,
        what: &str,
        default: f64,
    ) -> Option<(NodeId, f64)> {
        match e {
            Some(e) => {
                let r = self.lower_value(e, dim, what)?;
                if r.1 < 0.0 {
                    self.push(Diagnostic::error(format!("{what} must not be negative")).at(e.span));
                    return None;
                }
                Some(r)
            }
            None => Some((self.dag.constant(default), default)),
        }
    }

    fn build_muscle(&mut self, m: &Muscle) {
        let name = m.name.name.clone();
        let Some(l) = self.path_length(m) else { return };
        let lpos = self.dag.constant(0.0);
        let lchk = self.dag.sub(l, lpos);
        self.check(
            lchk,
            format!("the path of `{name}` has zero length"),
            m.path_span.unwrap_or(m.name.span),
            "move the origin or insertion",
        );
        let Some(sp) = self.muscle_springs(m) else {
            return;
        };
        let Some(f_ce) = self.contractile_force(m) else {
            return;
        };
        let ldot = self.rate(l);
        if !self.contractile_supported(m, f_ce) {
            return;
        }
        let law = match (&m.tendon, m.kind) {
            (None | Some(Tendon::Rigid(_)), MuscleKind::ModifiedHill) => {
                self.modified_hill_rigid(m, &sp, l, ldot, f_ce)
            }
            (Some(Tendon::Compliant { slack, stiffness }), MuscleKind::ModifiedHill) => {
                self.modified_hill_compliant(m, &sp, l, f_ce, (slack, stiffness))
            }
            (tendon, MuscleKind::ClassicalHill) => self.classical_hill(m, &sp, l, f_ce, tendon),
        };
        let Some(law) = law else { return };
        self.apply_muscle(m, l, lpos, law);
    }

    /// The parallel spring, damper and rest length every muscle law uses.
    fn muscle_springs(&mut self, m: &Muscle) -> Option<Springs> {
        let (k, _) = self.param_or(&m.spring, SPRING, "a muscle spring", 0.0)?;
        let (b, bv) = self.param_or(&m.damper, DAMPER, "a muscle damper", 0.0)?;
        let Some(rest_e) = &m.rest else {
            self.push(
                Diagnostic::error(format!("muscle `{}` has no rest length", m.name.name))
                    .at(m.name.span)
                    .help("add `rest 150 mm`: the bulk muscle length at which its parallel spring is slack"),
            );
            return None;
        };
        let (x0, _) = self.lower_value(rest_e, Dim::LENGTH, "a rest length")?;
        Some(Springs { k, b, bv, x0 })
    }

    /// The contractile element's force before its force-length and
    /// force-velocity curves: an input (a force, or with `max` an
    /// activation), optionally through activation dynamics, plus the tone.
    fn contractile_force(&mut self, m: &Muscle) -> Option<NodeId> {
        let f_ce = match &m.contractile {
            Some(c) => self.contractile_drive(&m.name.name, c)?,
            None => self.dag.constant(0.0),
        };
        match &m.tone {
            Some(te) => {
                let (tone, _) = self.lower_value(te, Dim::FORCE, "a muscle tone")?;
                Some(self.dag.add(f_ce, tone))
            }
            None => Some(f_ce),
        }
    }

    fn contractile_drive(&mut self, name: &str, c: &Contractile) -> Option<NodeId> {
        let idx = self.inputs.len();
        let input_dim = if c.max.is_some() {
            Dim::NONE
        } else {
            Dim::FORCE
        };
        let zero = self.dag.constant(0.0);
        self.inputs.push(Input {
            name: c.input.name.clone(),
            unit: Unit::si(input_dim),
            kind: InputKind::Contractile(name.to_string()),
            signal: zero,
        });
        let u = self.dag.input(idx);
        self.bindings
            .insert(c.input.name.clone(), Binding::Dynamic(u, input_dim));
        let filtered = match &c.activation {
            Some(tau_e) => self.activation_state(name, u, input_dim, tau_e)?,
            None => u,
        };
        match &c.max {
            Some(max_e) => {
                let (fmax, _) =
                    self.lower_value(max_e, Dim::FORCE, "a maximum contractile force")?;
                let a = self.clamp_activation(name, filtered);
                Some(self.dag.mul(fmax, a))
            }
            None => Some(filtered),
        }
    }

    /// First-order activation dynamics: a' = (u - a) / tau, starting at u.
    fn activation_state(
        &mut self,
        name: &str,
        u: NodeId,
        input_dim: Dim,
        tau_e: &Expr,
    ) -> Option<NodeId> {
        let (tau, tv) = self.lower_value(tau_e, Dim::TIME, "an activation time constant")?;
        if !(tv > 0.0) {
            self.push(
                Diagnostic::error("an activation time constant must be positive").at(tau_e.span),
            );
            return None;
        }
        let si = self.states.len();
        self.states.push(State {
            name: format!("{name}.activation"),
            unit: Unit::si(input_dim),
            kind: StateKind::Activation(name.to_string()),
            start: u,
        });
        let a = self.dag.state(si);
        let d = self.dag.sub(u, a);
        let der = self.dag.div(d, tau);
        self.other_derivs.push(der);
        Some(a)
    }

    /// Laws other than the modified Hill muscle with a rigid tendon take
    /// only some contractile inputs; false when this one was refused.
    fn contractile_supported(&mut self, m: &Muscle, f_ce: NodeId) -> bool {
        let Some(c) = &m.contractile else {
            return true;
        };
        if matches!(
            (&m.tendon, m.kind),
            (None | Some(Tendon::Rigid(_)), MuscleKind::ModifiedHill)
        ) {
            return true;
        }
        self.ce_unsupported(m, c, c.span);
        if self.has_errors() {
            return false;
        }
        // Only `max`: the force is known here.
        if c.max.is_some() {
            self.quantity(
                &format!("{}.ce_force", m.name.name),
                Dim::FORCE,
                f_ce,
                "contractile-element force",
            );
        }
        true
    }

    /// The muscle's generalized forces, moment arms and reported quantities.
    fn apply_muscle(&mut self, m: &Muscle, l: NodeId, lpos: NodeId, law: Law) {
        let name = &m.name.name;
        let Law { force, x, xdot } = law;
        let xpos = self.dag.sub(x, lpos);
        if matches!(m.tendon, None | Some(Tendon::Rigid(_))) {
            self.check(
                xpos,
                format!("the bulk length of `{name}` (path minus tendon) is not positive"),
                m.path_span.unwrap_or(m.name.span),
                "the rigid tendon is longer than the path somewhere in the joint range",
            );
        }
        let grad = self.gradient_q(l);
        if grad.iter().all(|g| self.dag.as_const(*g) == Some(0.0)) {
            self.push(
                Diagnostic::warning(format!("muscle `{name}` spans no joint: its length never changes, so it exerts no torque"))
                    .at(m.path_span.unwrap_or(m.name.span))
                    .help("attach its origin and insertion to segments on either side of a joint"),
            );
        }
        let arms: Vec<NodeId> = grad.iter().map(|g| self.dag.neg(*g)).collect();
        self.check_continuity(m, l, arms);
        for (i, gi) in grad.iter().enumerate() {
            let t = self.dag.mul(force, *gi);
            self.forces[i] = self.dag.sub(self.forces[i], t);
        }
        let lengths = [
            ("length", Dim::LENGTH, l, "path length, origin to insertion"),
            (
                "muscle_length",
                Dim::LENGTH,
                x,
                "bulk muscle length (path minus tendon)",
            ),
            (
                "velocity",
                Dim::VELOCITY,
                xdot,
                "bulk muscle lengthening velocity",
            ),
            ("force", Dim::FORCE, force, "muscle tension (>= 0)"),
        ];
        for (what, dim, e, description) in lengths {
            self.quantity(&format!("{name}.{what}"), dim, e, description);
        }
        self.muscle_torques(name, force, grad);
    }

    /// Moment arm (-dl/dq) and torque of a muscle about each coordinate.
    fn muscle_torques(&mut self, name: &str, force: NodeId, grad: Vec<NodeId>) {
        let n = self.mech.dof;
        for (i, gi) in grad.into_iter().enumerate() {
            let arm = self.dag.neg(gi);
            let torque = self.dag.mul(force, arm);
            let cname = self.coords[i].name.clone();
            let hinge = self.file.joints[self.coords[i].joint].kind == JointKind::Hinge;
            let arm_dim = if hinge { Dim::LENGTH } else { Dim::NONE };
            let tq_dim = if hinge { Dim::TORQUE } else { Dim::FORCE };
            let suffix = if n == 1 {
                String::new()
            } else {
                format!(".{cname}")
            };
            self.quantity(
                &format!("{name}.moment_arm{suffix}"),
                arm_dim,
                arm,
                "moment arm, -dl/dq",
            );
            self.quantity(
                &format!("{name}.torque{suffix}"),
                tq_dim,
                torque,
                "muscle torque on the coordinate",
            );
        }
    }

    /// d/dt of an expression that may depend on internal states too.
    pub(super) fn rate_all(&mut self, e: NodeId) -> NodeId {
        let n = self.mech.dof;
        let mut terms = vec![self.rate(e)];
        for (k, der) in self.other_derivs.clone().into_iter().enumerate() {
            let d = self.dag.diff(e, Node::State((2 * n + k) as u32));
            terms.push(self.dag.mul(d, der));
        }
        self.dag.sum(terms)
    }

    /// Sensors: a quantity, an offset, a delay.
    pub(super) fn build_sensors(&mut self) {
        let f = self.file;
        for s in &f.sensors {
            self.pending_dynamic.insert(s.name.name.clone());
            let Some((v, d)) = self.lower(&s.value, Scope::Dynamic) else {
                continue;
            };
            let v = match &s.offset {
                Some(o) => {
                    let Some(on) = self.lower_as(o, Scope::Static, d, "a sensor offset") else {
                        continue;
                    };
                    self.dag.add(v, on)
                }
                None => v,
            };
            let delay = match &s.delay {
                Some(dl) => {
                    let Some((dn, dv)) = self.lower_value(dl, Dim::TIME, "a measurement delay")
                    else {
                        continue;
                    };
                    if dv < 0.0 {
                        self.push(
                            Diagnostic::error("a measurement delay must not be negative")
                                .at(dl.span),
                        );
                        continue;
                    }
                    Some(dn)
                }
                None => None,
            };
            self.pending_dynamic.remove(&s.name.name);
            self.quantities.push(crate::ir::Quantity {
                name: s.name.name.clone(),
                dim: d,
                expr: v,
                delay,
                description: "sensor".into(),
            });
            self.bindings
                .insert(s.name.name.clone(), Binding::Dynamic(v, d));
        }
    }
}
