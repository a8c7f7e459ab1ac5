//! Muscle force laws: the modified Hill muscle with a rigid or compliant
//! tendon, and the classical Hill muscle (contractile element in series
//! with an elastic one). Each returns the tension, the bulk muscle length
//! and its rate, and adds the internal states it needs.

use super::Ctx;
use crate::diag::Diagnostic;
use crate::ir::expr::NodeId;
use crate::ir::{State, StateKind, Switch};
use crate::syntax::ast::*;
use crate::units::{Dim, Unit};

pub(super) const SPRING: Dim = Dim::new(1, 0, -2, 0);

/// The parallel elements every law uses: spring k about rest length x0,
/// damper b (bv its value).
pub(super) struct Springs {
    pub k: NodeId,
    pub b: NodeId,
    pub bv: f64,
    pub x0: NodeId,
}

/// What a force law gives: tension, bulk length and its rate.
pub(super) struct Law {
    pub force: NodeId,
    pub x: NodeId,
    pub xdot: NodeId,
}

/// A bulk length of the classical Hill muscle: the expression, its start,
/// and with a compliant tendon the tendon force, its taut switch and stiffness.
struct Bulk {
    x: NodeId,
    start: NodeId,
    tendon: Option<(NodeId, usize, NodeId)>,
}

impl Ctx<'_> {
    /// Modified Hill muscle, rigid tendon: F = F_ce + k (x - x0) + b l'
    /// while taut, with x the path minus the tendon.
    pub(super) fn modified_hill_rigid(
        &mut self,
        m: &Muscle,
        sp: &Springs,
        l: NodeId,
        ldot: NodeId,
        f_ce: NodeId,
    ) -> Option<Law> {
        let lt = self.tendon_length(m)?;
        let x = self.dag.sub(l, lt);
        let f_ce = match &m.contractile {
            Some(c) => self.ce_force(m, c, f_ce, x, ldot)?,
            None => f_ce,
        };
        let zero = self.dag.constant(0.0);
        let dx = self.dag.sub(x, sp.x0);
        let kx = self.dag.mul(sp.k, dx);
        let bx = self.dag.mul(sp.b, ldot);
        let s = self.dag.add(f_ce, kx);
        let raw = self.dag.add(s, bx);
        let sw = self.taut_switch(&m.name.name, raw);
        let e = self.spring_energy(sp.k, dx, Some(sw));
        self.elastic.push(e);
        let force = self.dag.select(sw, raw, zero);
        Some(Law {
            force,
            x,
            xdot: ldot,
        })
    }

    /// Modified Hill muscle, compliant tendon: the bulk length is a state,
    /// moved by the damper until tendon and muscle forces balance.
    pub(super) fn modified_hill_compliant(
        &mut self,
        m: &Muscle,
        sp: &Springs,
        l: NodeId,
        f_ce: NodeId,
        (slack, stiffness): (&Expr, &Expr),
    ) -> Option<Law> {
        let name = &m.name.name;
        let (kt, lts) = self.compliant_tendon(slack, stiffness)?;
        if !(sp.bv > 0.0) {
            self.push(
                Diagnostic::error(format!(
                    "muscle `{name}` has a compliant tendon but no damper"
                ))
                .at(m.name.span)
                .help(
                    "the bulk length is then undetermined; add `damper ...` with a positive value",
                ),
            );
            return None;
        }
        let zero = self.dag.constant(0.0);
        // Start at equilibrium with a taut tendon: kt (l - x - lts) = F_ce + k (x - x0).
        let lm = self.dag.sub(l, lts);
        let ktl = self.dag.mul(kt, lm);
        let kx0 = self.dag.mul(sp.k, sp.x0);
        let num = self.dag.sub(ktl, f_ce);
        let num = self.dag.add(num, kx0);
        let den = self.dag.add(kt, sp.k);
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
        let sw = self.tendon_switch(name, stretch);
        let ft = self.dag.mul(kt, stretch);
        let ft = self.dag.select(sw, ft, zero);
        let dx = self.dag.sub(x, sp.x0);
        let kx = self.dag.mul(sp.k, dx);
        let rest = self.dag.add(f_ce, kx);
        let num = self.dag.sub(ft, rest);
        let xdot = self.dag.div(num, sp.b);
        self.other_derivs.push(xdot);
        let et = self.spring_energy(kt, stretch, Some(sw));
        let em = self.spring_energy(sp.k, dx, None);
        self.elastic.extend([et, em]);
        Some(Law { force: ft, x, xdot })
    }

    /// Classical Hill muscle: a contractile element (length state xc, the
    /// damper) in series with an elastic element ks about ls0, the parallel
    /// spring across both, and a rigid or compliant tendon.
    pub(super) fn classical_hill(
        &mut self,
        m: &Muscle,
        sp: &Springs,
        l: NodeId,
        f_ce: NodeId,
        tendon: &Option<Tendon>,
    ) -> Option<Law> {
        let name = &m.name.name;
        let Some((ks_e, ls0_e)) = &m.series else {
            self.push(
                Diagnostic::error(format!("classical Hill muscle `{name}` needs a series spring"))
                    .at(m.name.span)
                    .help("add `series 2000 N/m rest 20 mm` (stiffness and rest length of the series element)"),
            );
            return None;
        };
        let (ks, ksv) = self.lower_value(ks_e, SPRING, "a series stiffness")?;
        let (ls0, _) = self.lower_value(ls0_e, Dim::LENGTH, "a series rest length")?;
        if !(ksv > 0.0) || !(sp.bv > 0.0) {
            self.push(
                Diagnostic::error(format!(
                    "classical Hill muscle `{name}` needs a positive series stiffness and damper"
                ))
                .at(m.name.span),
            );
            return None;
        }
        let xc = self.dag.state(self.states.len());
        let bulk = match tendon {
            None | Some(Tendon::Rigid(_)) => {
                let lt = self.tendon_length(m)?;
                let x = self.dag.sub(l, lt);
                Bulk {
                    x,
                    start: x,
                    tendon: None,
                }
            }
            Some(Tendon::Compliant { slack, stiffness }) => {
                self.classical_bulk(name, sp, (ks, ls0, xc), l, f_ce, (slack, stiffness))?
            }
        };
        let x = bulk.x;
        let fk = self.dag.div(f_ce, ks);
        let xc0 = self.dag.sub(bulk.start, ls0);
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
        let xcdot = self.dag.div(d, sp.b);
        self.other_derivs.push(xcdot);
        let dx = self.dag.sub(x, sp.x0);
        let fp = self.dag.mul(sp.k, dx);
        let total = self.dag.add(fs, fp);
        let force = match bulk.tendon {
            Some((ft, tsw, kt)) => {
                let lm = self.dag.sub(l, x);
                if let Some(stretch) = self.tendon_stretch(m, lm) {
                    let e = self.spring_energy(kt, stretch, Some(tsw));
                    self.elastic.push(e);
                }
                let es = self.spring_energy(ks, sl, None);
                let ep = self.spring_energy(sp.k, dx, None);
                self.elastic.extend([es, ep]);
                ft
            }
            None => {
                let zero = self.dag.constant(0.0);
                let sw = self.taut_switch(name, total);
                let es = self.spring_energy(ks, sl, Some(sw));
                let ep = self.spring_energy(sp.k, dx, Some(sw));
                self.elastic.extend([es, ep]);
                self.dag.select(sw, total, zero)
            }
        };
        let xdot = self.rate_all(x);
        Some(Law { force, x, xdot })
    }

    /// The classical Hill muscle's bulk length with a compliant tendon:
    /// algebraic, from the balance of tendon, series and parallel forces
    /// (taut tendon) or of series and parallel alone (slack).
    fn classical_bulk(
        &mut self,
        name: &str,
        sp: &Springs,
        (ks, ls0, xc): (NodeId, NodeId, NodeId),
        l: NodeId,
        f_ce: NodeId,
        (slack, stiffness): (&Expr, &Expr),
    ) -> Option<Bulk> {
        let (kt, lts) = self.compliant_tendon(slack, stiffness)?;
        let zero = self.dag.constant(0.0);
        let ksc = self.dag.add(xc, ls0);
        let ksc = self.dag.mul(ks, ksc);
        let kpx0 = self.dag.mul(sp.k, sp.x0);
        let base = self.dag.add(ksc, kpx0);
        let lm = self.dag.sub(l, lts);
        let ktl = self.dag.mul(kt, lm);
        let num_t = self.dag.add(ktl, base);
        let den_t = self.dag.add(kt, ks);
        let den_t = self.dag.add(den_t, sp.k);
        let x_t = self.dag.div(num_t, den_t);
        let den_s = self.dag.add(ks, sp.k);
        let x_s = self.dag.div(base, den_s);
        let stretch_t = self.dag.sub(lm, x_t);
        let sw = self.tendon_switch(name, stretch_t);
        let x = self.dag.select(sw, x_t, x_s);
        let ft = self.dag.mul(kt, stretch_t);
        let ft = self.dag.select(sw, ft, zero);
        // Start: equilibrium with taut tendon, xc' = 0.
        let kpx = self.dag.mul(sp.k, sp.x0);
        let n1 = self.dag.sub(ktl, f_ce);
        let n1 = self.dag.add(n1, kpx);
        let d1 = self.dag.add(kt, sp.k);
        let start = self.dag.div(n1, d1);
        Some(Bulk {
            x,
            start,
            tendon: Some((ft, sw, kt)),
        })
    }

    /// A compliant tendon's stiffness and slack length, the stiffness positive.
    fn compliant_tendon(&mut self, slack: &Expr, stiffness: &Expr) -> Option<(NodeId, NodeId)> {
        let (kt, ktv) = self.lower_value(stiffness, SPRING, "a tendon stiffness")?;
        let (lts, _) = self.lower_value(slack, Dim::LENGTH, "a tendon slack length")?;
        if !(ktv > 0.0) {
            self.push(
                Diagnostic::error("a compliant tendon needs a positive stiffness")
                    .at(stiffness.span),
            );
            return None;
        }
        Some((kt, lts))
    }

    fn tendon_switch(&mut self, name: &str, stretch: NodeId) -> usize {
        self.add_switch(Switch {
            name: format!("{name}.tendon_taut"),
            zero_crossing: stretch,
            guard: None,
            init_only: false,
            description: format!("the tendon of `{name}` is stretched"),
        })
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
}
