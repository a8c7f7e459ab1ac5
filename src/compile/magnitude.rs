//! Warnings for values many orders of magnitude from anything physical (a
//! stiffness of 1e308 N/m, gravity of 1e29 m/s^2): the equations are then
//! so stiff that an integration crawls, and such a value is nearly always
//! a typing or unit mistake.

use super::Ctx;
use crate::diag::Diagnostic;
use crate::syntax::ast::Span;
use crate::units::Dim;

const SPRING: Dim = Dim::new(1, 0, -2, 0);
const DAMPER: Dim = Dim::new(1, 0, -1, 0);
const ROT_SPRING: Dim = Dim::new(1, 2, -2, -1);
const ROT_DAMPER: Dim = Dim::new(1, 2, -1, -1);

/// The largest plausible magnitude of a value of each kind, in SI: far
/// beyond the body (a 10 km limb, a 10^7 N muscle), well short of the
/// scales at which an integration of the body's motion stops making sense.
fn ceiling(d: Dim) -> Option<(f64, &'static str)> {
    Some(match d {
        d if d == Dim::LENGTH => (1e4, "m"),
        d if d == Dim::MASS => (1e6, "kg"),
        d if d == Dim::TIME => (1e8, "s"),
        d if d == Dim::FORCE => (1e7, "N"),
        d if d == Dim::TORQUE => (1e6, "N m"),
        d if d == Dim::INERTIA => (1e5, "kg m^2"),
        d if d == Dim::ACCELERATION => (1e4, "m/s^2"),
        d if d == Dim::VELOCITY => (1e4, "m/s"),
        d if d == SPRING => (1e10, "N/m"),
        d if d == DAMPER => (1e8, "N s/m"),
        d if d == ROT_SPRING => (1e8, "N m/rad"),
        d if d == ROT_DAMPER => (1e6, "N m s/rad"),
        _ => return None,
    })
}

/// Any value beyond this is out of scale whatever it measures.
const ANY: f64 = 1e30;

impl Ctx<'_> {
    /// Warns about parameters and gravity out of all physical scale.
    pub(super) fn warn_absurd_magnitudes(&mut self) {
        let f = self.file;
        for (i, p) in self.params.clone().iter().enumerate() {
            let span = self
                .param_decl
                .get(i)
                .copied()
                .flatten()
                .map(|d| f.params[d].name.span);
            self.warn_if_absurd(&format!("`{}`", p.name), p.value, p.unit.dim, span);
        }
        if let Some(g) = f.gravity.first()
            && let Some((node, _)) = self.lower_value(&g.magnitude, Dim::ACCELERATION, "gravity")
        {
            let v = self.eval_static(node);
            self.warn_if_absurd("gravity", v, Dim::ACCELERATION, Some(g.magnitude.span));
        }
    }

    fn warn_if_absurd(&mut self, what: &str, v: f64, dim: Dim, span: Option<Span>) {
        if !v.is_finite() {
            return;
        }
        let (limit, unit) = ceiling(dim).unwrap_or((ANY, ""));
        if v.abs() <= limit.min(ANY) {
            return;
        }
        let shown = crate::ir::print::fmt_num(v);
        let mut d = Diagnostic::warning(format!(
            "{what} is {shown} {unit}, beyond any physical scale (more than {limit:e} {unit})"
        ))
        .help("check the number and its unit: a value this large makes the equations so stiff that a simulation crawls or stops");
        if let Some(s) = span {
            d = d.at(s);
        }
        self.push(d);
    }
}
