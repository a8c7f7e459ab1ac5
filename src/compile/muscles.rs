//! Muscle paths (straight lines, wrapping around a circle centred on a
//! joint, or ending on such an arc) and muscle force laws (modified and
//! classical Hill, rigid or compliant tendon, optional activation dynamics).
//!
//! Tension is positive; a muscle only pulls. Its generalized force is
//! -F dl/dq, so the moment arm about a coordinate is -dl/dq (the OpenSim
//! convention: positive when the muscle drives the coordinate up).

use super::Ctx;
use super::lower::{Binding, Scope};
use crate::diag::Diagnostic;
use crate::ir::expr::{Node, NodeId};
use crate::ir::{Input, InputKind, State, StateKind, Switch};
use crate::syntax::ast::*;
use crate::units::{Dim, Unit};

const SPRING: Dim = Dim::new(1, 0, -2, 0);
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
        let Some((k, _)) = self.param_or(&m.spring, SPRING, "a muscle spring", 0.0) else {
            return;
        };
        let Some((b, bv)) = self.param_or(&m.damper, DAMPER, "a muscle damper", 0.0) else {
            return;
        };
        let Some(rest_e) = &m.rest else {
            self.push(
                Diagnostic::error(format!("muscle `{name}` has no rest length"))
                    .at(m.name.span)
                    .help("add `rest 150 mm`: the bulk muscle length at which its parallel spring is slack"),
            );
            return;
        };
        let Some((x0, _)) = self.lower_value(rest_e, Dim::LENGTH, "a rest length") else {
            return;
        };
        // Contractile element: an input (a force, or with `max` an
        // activation), optionally through activation dynamics; scaled by
        // its force-length and force-velocity curves below.
        let zero = self.dag.constant(0.0);
        let f_ce = match &m.contractile {
            Some(c) => {
                let idx = self.inputs.len();
                let input_dim = if c.max.is_some() {
                    Dim::NONE
                } else {
                    Dim::FORCE
                };
                self.inputs.push(Input {
                    name: c.input.name.clone(),
                    unit: Unit::si(input_dim),
                    kind: InputKind::Contractile(name.clone()),
                    signal: zero,
                });
                let u = self.dag.input(idx);
                self.bindings
                    .insert(c.input.name.clone(), Binding::Dynamic(u, input_dim));
                let filtered = match &c.activation {
                    Some(tau_e) => {
                        let Some((tau, tv)) =
                            self.lower_value(tau_e, Dim::TIME, "an activation time constant")
                        else {
                            return;
                        };
                        if !(tv > 0.0) {
                            self.push(
                                Diagnostic::error("an activation time constant must be positive")
                                    .at(tau_e.span),
                            );
                            return;
                        }
                        let si = self.states.len();
                        self.states.push(State {
                            name: format!("{name}.activation"),
                            unit: Unit::si(input_dim),
                            kind: StateKind::Activation(name.clone()),
                            start: u,
                        });
                        let a = self.dag.state(si);
                        let d = self.dag.sub(u, a);
                        let der = self.dag.div(d, tau);
                        self.other_derivs.push(der);
                        a
                    }
                    None => u,
                };
                match &c.max {
                    Some(max_e) => {
                        let Some((fmax, _)) =
                            self.lower_value(max_e, Dim::FORCE, "a maximum contractile force")
                        else {
                            return;
                        };
                        let a = self.clamp_activation(&name, filtered);
                        self.dag.mul(fmax, a)
                    }
                    None => filtered,
                }
            }
            None => zero,
        };
        // Resting tone: a constant contractile force.
        let f_ce = match &m.tone {
            Some(te) => {
                let Some((tone, _)) = self.lower_value(te, Dim::FORCE, "a muscle tone") else {
                    return;
                };
                self.dag.add(f_ce, tone)
            }
            None => f_ce,
        };
        let ldot = self.rate(l);
        if let Some(c) = &m.contractile
            && !matches!(
                (&m.tendon, m.kind),
                (None | Some(Tendon::Rigid(_)), MuscleKind::ModifiedHill)
            )
        {
            self.ce_unsupported(m, c, c.span);
            if self.has_errors() {
                return;
            }
            // Only `max`: the force is known here.
            if c.max.is_some() {
                self.quantity(
                    &format!("{name}.ce_force"),
                    Dim::FORCE,
                    f_ce,
                    "contractile-element force",
                );
            }
        }
        let (force, x, xdot) = match (&m.tendon, m.kind) {
            (None | Some(Tendon::Rigid(_)), MuscleKind::ModifiedHill) => {
                let Some(lt) = self.tendon_length(m) else {
                    return;
                };
                let x = self.dag.sub(l, lt);
                let f_ce = match &m.contractile {
                    Some(c) => match self.ce_force(m, c, f_ce, x, ldot) {
                        Some(f) => f,
                        None => return,
                    },
                    None => f_ce,
                };
                let dx = self.dag.sub(x, x0);
                let kx = self.dag.mul(k, dx);
                let bx = self.dag.mul(b, ldot);
                let s = self.dag.add(f_ce, kx);
                let raw = self.dag.add(s, bx);
                let sw = self.taut_switch(&name, raw);
                let e = self.spring_energy(k, dx, Some(sw));
                self.elastic.push(e);
                (self.dag.select(sw, raw, zero), x, ldot)
            }
            (Some(Tendon::Compliant { slack, stiffness }), MuscleKind::ModifiedHill) => {
                let Some((kt, ktv)) = self.lower_value(stiffness, SPRING, "a tendon stiffness")
                else {
                    return;
                };
                let Some((lts, _)) = self.lower_value(slack, Dim::LENGTH, "a tendon slack length")
                else {
                    return;
                };
                if !(ktv > 0.0) {
                    self.push(
                        Diagnostic::error("a compliant tendon needs a positive stiffness")
                            .at(stiffness.span),
                    );
                    return;
                }
                if !(bv > 0.0) {
                    self.push(
                        Diagnostic::error(format!("muscle `{name}` has a compliant tendon but no damper"))
                            .at(m.name.span)
                            .help("the bulk length is then undetermined; add `damper ...` with a positive value"),
                    );
                    return;
                }
                // Start at equilibrium with a taut tendon: kt (l - x - lts) = F_ce + k (x - x0).
                let lm = self.dag.sub(l, lts);
                let ktl = self.dag.mul(kt, lm);
                let kx0 = self.dag.mul(k, x0);
                let num = self.dag.sub(ktl, f_ce);
                let num = self.dag.add(num, kx0);
                let den = self.dag.add(kt, k);
                let x_taut = self.dag.div(num, den);
                let si = self.states.len();
                self.states.push(State {
                    name: format!("{name}.muscle_length"),
                    unit: Unit::si(Dim::LENGTH),
                    kind: StateKind::MuscleLength(name.clone()),
                    start: x_taut,
                });
                let x = self.dag.state(si);
                let lt = self.dag.sub(l, x);
                let stretch = self.dag.sub(lt, lts);
                let sw = self.add_switch(Switch {
                    name: format!("{name}.tendon_taut"),
                    zero_crossing: stretch,
                    guard: None,
                    init_only: false,
                    description: format!("the tendon of `{name}` is stretched"),
                });
                let ft = self.dag.mul(kt, stretch);
                let ft = self.dag.select(sw, ft, zero);
                let dx = self.dag.sub(x, x0);
                let kx = self.dag.mul(k, dx);
                let rest = self.dag.add(f_ce, kx);
                let num = self.dag.sub(ft, rest);
                let xdot = self.dag.div(num, b);
                self.other_derivs.push(xdot);
                let et = self.spring_energy(kt, stretch, Some(sw));
                let em = self.spring_energy(k, dx, None);
                self.elastic.extend([et, em]);
                (ft, x, xdot)
            }
            (tendon, MuscleKind::ClassicalHill) => {
                let Some((ks_e, ls0_e)) = &m.series else {
                    self.push(
                        Diagnostic::error(format!("classical Hill muscle `{name}` needs a series spring"))
                            .at(m.name.span)
                            .help("add `series 2000 N/m rest 20 mm` (stiffness and rest length of the series element)"),
                    );
                    return;
                };
                let Some((ks, ksv)) = self.lower_value(ks_e, SPRING, "a series stiffness") else {
                    return;
                };
                let Some((ls0, _)) = self.lower_value(ls0_e, Dim::LENGTH, "a series rest length")
                else {
                    return;
                };
                if !(ksv > 0.0) || !(bv > 0.0) {
                    self.push(
                        Diagnostic::error(format!("classical Hill muscle `{name}` needs a positive series stiffness and damper"))
                            .at(m.name.span),
                    );
                    return;
                }
                let si = self.states.len();
                let xc = self.dag.state(si);
                // Bulk muscle length: path minus a rigid tendon, or algebraic
                // from the force balance with a compliant one.
                let (x, x_start, force_out, tendon_sw) = match tendon {
                    None | Some(Tendon::Rigid(_)) => {
                        let Some(lt) = self.tendon_length(m) else {
                            return;
                        };
                        let x = self.dag.sub(l, lt);
                        (x, x, None, None)
                    }
                    Some(Tendon::Compliant { slack, stiffness }) => {
                        let Some((kt, ktv)) =
                            self.lower_value(stiffness, SPRING, "a tendon stiffness")
                        else {
                            return;
                        };
                        let Some((lts, _)) =
                            self.lower_value(slack, Dim::LENGTH, "a tendon slack length")
                        else {
                            return;
                        };
                        if !(ktv > 0.0) {
                            self.push(
                                Diagnostic::error("a compliant tendon needs a positive stiffness")
                                    .at(stiffness.span),
                            );
                            return;
                        }
                        let ksc = self.dag.add(xc, ls0);
                        let ksc = self.dag.mul(ks, ksc);
                        let kpx0 = self.dag.mul(k, x0);
                        let base = self.dag.add(ksc, kpx0);
                        let lm = self.dag.sub(l, lts);
                        let ktl = self.dag.mul(kt, lm);
                        let num_t = self.dag.add(ktl, base);
                        let den_t = self.dag.add(kt, ks);
                        let den_t = self.dag.add(den_t, k);
                        let x_t = self.dag.div(num_t, den_t);
                        let den_s = self.dag.add(ks, k);
                        let x_s = self.dag.div(base, den_s);
                        let stretch_t = self.dag.sub(lm, x_t);
                        let sw = self.add_switch(Switch {
                            name: format!("{name}.tendon_taut"),
                            zero_crossing: stretch_t,
                            guard: None,
                            init_only: false,
                            description: format!("the tendon of `{name}` is stretched"),
                        });
                        let x = self.dag.select(sw, x_t, x_s);
                        let ft = self.dag.mul(kt, stretch_t);
                        let ft = self.dag.select(sw, ft, zero);
                        // Start: equilibrium with taut tendon, xc' = 0.
                        let kpx = self.dag.mul(k, x0);
                        let n1 = self.dag.sub(ktl, f_ce);
                        let n1 = self.dag.add(n1, kpx);
                        let d1 = self.dag.add(kt, k);
                        let xs = self.dag.div(n1, d1);
                        (x, xs, Some(ft), Some(sw))
                    }
                };
                let fk = self.dag.div(f_ce, ks);
                let xc0 = self.dag.sub(x_start, ls0);
                let xc0 = self.dag.sub(xc0, fk);
                self.states.push(State {
                    name: format!("{name}.ce_length"),
                    unit: Unit::si(Dim::LENGTH),
                    kind: StateKind::MuscleLength(name.clone()),
                    start: xc0,
                });
                let sl = self.dag.sub(x, xc);
                let sl = self.dag.sub(sl, ls0);
                let fs = self.dag.mul(ks, sl);
                let d = self.dag.sub(fs, f_ce);
                let xcdot = self.dag.div(d, b);
                self.other_derivs.push(xcdot);
                let dx = self.dag.sub(x, x0);
                let fp = self.dag.mul(k, dx);
                let total = self.dag.add(fs, fp);
                let force = match (force_out, tendon_sw) {
                    (Some(ft), Some(tsw)) => {
                        let lm = self.dag.sub(l, x);
                        let stretch = self.tendon_stretch(m, lm);
                        if let (Some(stretch), Some(Tendon::Compliant { stiffness, .. })) =
                            (stretch, &m.tendon)
                            && let Some((kt, _)) =
                                self.lower_value(stiffness, SPRING, "a tendon stiffness")
                        {
                            let e = self.spring_energy(kt, stretch, Some(tsw));
                            self.elastic.push(e);
                        }
                        let es = self.spring_energy(ks, sl, None);
                        let ep = self.spring_energy(k, dx, None);
                        self.elastic.extend([es, ep]);
                        ft
                    }
                    _ => {
                        let sw = self.taut_switch(&name, total);
                        let es = self.spring_energy(ks, sl, Some(sw));
                        let ep = self.spring_energy(k, dx, Some(sw));
                        self.elastic.extend([es, ep]);
                        self.dag.select(sw, total, zero)
                    }
                };
                let xdot = self.rate_all(x);
                (force, x, xdot)
            }
        };
        let xpos = self.dag.sub(x, lpos);
        if matches!(m.tendon, None | Some(Tendon::Rigid(_))) {
            self.check(
                xpos,
                format!("the bulk length of `{name}` (path minus tendon) is not positive"),
                m.path_span.unwrap_or(m.name.span),
                "the rigid tendon is longer than the path somewhere in the joint range",
            );
        }
        // Generalized force and per-coordinate moment arms.
        let grad = self.gradient_q(l);
        let n = self.mech.dof;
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
        self.quantity(
            &format!("{name}.length"),
            Dim::LENGTH,
            l,
            "path length, origin to insertion",
        );
        self.quantity(
            &format!("{name}.muscle_length"),
            Dim::LENGTH,
            x,
            "bulk muscle length (path minus tendon)",
        );
        self.quantity(
            &format!("{name}.velocity"),
            Dim::VELOCITY,
            xdot,
            "bulk muscle lengthening velocity",
        );
        self.quantity(
            &format!("{name}.force"),
            Dim::FORCE,
            force,
            "muscle tension (>= 0)",
        );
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
    fn rate_all(&mut self, e: NodeId) -> NodeId {
        let n = self.mech.dof;
        let mut terms = vec![self.rate(e)];
        for (k, der) in self.other_derivs.clone().into_iter().enumerate() {
            let d = self.dag.diff(e, Node::State((2 * n + k) as u32));
            terms.push(self.dag.mul(d, der));
        }
        self.dag.sum(terms)
    }

    /// Stretch of a compliant tendon given its current length.
    fn tendon_stretch(&mut self, m: &Muscle, lt: NodeId) -> Option<NodeId> {
        match &m.tendon {
            Some(Tendon::Compliant { slack, .. }) => {
                let (lts, _) = self.lower_value(slack, Dim::LENGTH, "a tendon slack length")?;
                Some(self.dag.sub(lt, lts))
            }
            _ => None,
        }
    }

    fn taut_switch(&mut self, name: &str, raw: NodeId) -> usize {
        self.add_switch(Switch {
            name: format!("{name}.taut"),
            zero_crossing: raw,
            guard: None,
            init_only: false,
            description: format!("`{name}` is in tension (otherwise slack)"),
        })
    }

    fn tendon_length(&mut self, m: &Muscle) -> Option<NodeId> {
        match &m.tendon {
            Some(Tendon::Rigid(e)) => {
                let (n, v) = self.lower_value(e, Dim::LENGTH, "a tendon length")?;
                if v < 0.0 {
                    self.push(Diagnostic::error("a tendon length must not be negative").at(e.span));
                    return None;
                }
                Some(n)
            }
            _ => Some(self.dag.constant(0.0)),
        }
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
