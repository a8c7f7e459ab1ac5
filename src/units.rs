//! Physical dimensions and units.
//!
//! A dimension is a vector of exponents over kg, m, s and rad. Radians are
//! tracked (so that `deg` displays as an angle and an FMU can declare
//! `rad="1"`), but two dimensions that differ only in the radian exponent are
//! compatible: an angle is a ratio of lengths, and `r theta'` (m rad/s) is a
//! velocity in m/s.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Exponents of the base units kg, m, s and rad.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Dim {
    pub kg: i8,
    pub m: i8,
    pub s: i8,
    pub rad: i8,
}

impl Dim {
    pub const NONE: Dim = Dim::new(0, 0, 0, 0);
    pub const MASS: Dim = Dim::new(1, 0, 0, 0);
    pub const LENGTH: Dim = Dim::new(0, 1, 0, 0);
    pub const TIME: Dim = Dim::new(0, 0, 1, 0);
    pub const ANGLE: Dim = Dim::new(0, 0, 0, 1);
    pub const ANGULAR_VELOCITY: Dim = Dim::new(0, 0, -1, 1);
    pub const FORCE: Dim = Dim::new(1, 1, -2, 0);
    pub const TORQUE: Dim = Dim::new(1, 2, -2, 0);
    pub const INERTIA: Dim = Dim::new(1, 2, 0, 0);
    pub const ACCELERATION: Dim = Dim::new(0, 1, -2, 0);
    pub const VELOCITY: Dim = Dim::new(0, 1, -1, 0);
    pub const ENERGY: Dim = Dim::new(1, 2, -2, 0);

    pub const fn new(kg: i8, m: i8, s: i8, rad: i8) -> Dim {
        Dim { kg, m, s, rad }
    }

    /// Compatible for addition and assignment: equal up to radians.
    pub fn compatible(self, other: Dim) -> bool {
        self.kg == other.kg && self.m == other.m && self.s == other.s
    }

    /// Dimensionless up to radians (valid argument of sin, exp, ...).
    pub fn is_dimensionless(self) -> bool {
        self.compatible(Dim::NONE)
    }

    /// Product; an exponent beyond the i8 range saturates (`checked_mul`
    /// tells when that happens, for a diagnostic).
    #[allow(clippy::should_implement_trait)] // named like `Unit::mul`
    pub fn mul(self, o: Dim) -> Dim {
        self.checked_mul(o).unwrap_or(Dim::new(
            self.kg.saturating_add(o.kg),
            self.m.saturating_add(o.m),
            self.s.saturating_add(o.s),
            self.rad.saturating_add(o.rad),
        ))
    }

    /// Quotient; saturates like `mul`.
    #[allow(clippy::should_implement_trait)] // named like `Unit::div`
    pub fn div(self, o: Dim) -> Dim {
        self.checked_div(o).unwrap_or(Dim::new(
            self.kg.saturating_sub(o.kg),
            self.m.saturating_sub(o.m),
            self.s.saturating_sub(o.s),
            self.rad.saturating_sub(o.rad),
        ))
    }

    /// Product, or `None` when an exponent leaves the i8 range.
    pub fn checked_mul(self, o: Dim) -> Option<Dim> {
        Some(Dim::new(
            self.kg.checked_add(o.kg)?,
            self.m.checked_add(o.m)?,
            self.s.checked_add(o.s)?,
            self.rad.checked_add(o.rad)?,
        ))
    }

    /// Quotient, or `None` when an exponent leaves the i8 range.
    pub fn checked_div(self, o: Dim) -> Option<Dim> {
        Some(Dim::new(
            self.kg.checked_sub(o.kg)?,
            self.m.checked_sub(o.m)?,
            self.s.checked_sub(o.s)?,
            self.rad.checked_sub(o.rad)?,
        ))
    }

    pub fn powi(self, n: i32) -> Option<Dim> {
        let f = |e: i8| i8::try_from(i32::from(e).checked_mul(n)?).ok();
        Some(Dim::new(f(self.kg)?, f(self.m)?, f(self.s)?, f(self.rad)?))
    }

    /// Square root; `None` when an exponent is odd.
    pub fn sqrt(self) -> Option<Dim> {
        let h = |e: i8| if e % 2 == 0 { Some(e / 2) } else { None };
        // An odd radian exponent is dropped rather than refused: radians are
        // dimensionless, so sqrt(rad) is simply a number.
        Some(Dim::new(h(self.kg)?, h(self.m)?, h(self.s)?, self.rad / 2))
    }

    /// The dimension with radians removed (what compatibility compares).
    pub fn without_angle(self) -> Dim {
        Dim { rad: 0, ..self }
    }
}

impl fmt::Display for Dim {
    /// Prints the dimension in SI base units, e.g. `kg m^2 s^-2`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = [
            ("kg", self.kg),
            ("m", self.m),
            ("s", self.s),
            ("rad", self.rad),
        ]
        .iter()
        .filter(|(_, e)| *e != 0)
        .map(|(n, e)| {
            if *e == 1 {
                n.to_string()
            } else {
                format!("{n}^{e}")
            }
        })
        .collect();
        if parts.is_empty() {
            write!(f, "1")
        } else {
            write!(f, "{}", parts.join(" "))
        }
    }
}

/// A unit: a dimension and the factor that converts a value in this unit to
/// SI (value_si = value * scale).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Unit {
    pub dim: Dim,
    pub scale: f64,
    /// How the user wrote it, for messages and display units.
    pub text: String,
}

impl Unit {
    pub fn si(dim: Dim) -> Unit {
        Unit {
            dim,
            scale: 1.0,
            text: si_name(dim),
        }
    }

    pub fn dimensionless() -> Unit {
        Unit {
            dim: Dim::NONE,
            scale: 1.0,
            text: String::new(),
        }
    }

    pub fn mul(&self, o: &Unit) -> Unit {
        Unit {
            dim: self.dim.mul(o.dim),
            scale: self.scale * o.scale,
            text: join(&self.text, " ", &o.text),
        }
    }

    pub fn div(&self, o: &Unit) -> Unit {
        let text = if o.text.contains(' ') || o.text.contains('/') {
            format!(
                "{}/({})",
                if self.text.is_empty() {
                    "1"
                } else {
                    &self.text
                },
                o.text
            )
        } else {
            format!(
                "{}/{}",
                if self.text.is_empty() {
                    "1"
                } else {
                    &self.text
                },
                o.text
            )
        };
        Unit {
            dim: self.dim.div(o.dim),
            scale: self.scale / o.scale,
            text,
        }
    }

    pub fn powi(&self, n: i32) -> Option<Unit> {
        Some(Unit {
            dim: self.dim.powi(n)?,
            scale: self.scale.powi(n),
            text: format!("{}^{n}", self.text),
        })
    }

    /// True for rad, deg and other pure angle units.
    pub fn is_angle(&self) -> bool {
        self.dim == Dim::ANGLE
    }
}

fn join(a: &str, sep: &str, b: &str) -> String {
    match (a.is_empty(), b.is_empty()) {
        (true, _) => b.to_string(),
        (_, true) => a.to_string(),
        _ => format!("{a}{sep}{b}"),
    }
}

/// The dimensions with a derived SI name that reads better than base
/// units: the one table msk names dimensions from (messages, `msk ode`,
/// and with `.` for the spaces, the FMU's unit definitions).
pub const NAMED_UNITS: &[(Dim, &str)] = &[
    (Dim::FORCE, "N"),
    (Dim::TORQUE, "N m"),
    (Dim::new(1, 2, -2, -1), "N m/rad"),
    (Dim::new(1, 2, -1, -1), "N m s/rad"),
    (Dim::new(1, 2, -1, 0), "N m s"),
    (Dim::new(1, 0, -2, 0), "N/m"),
    (Dim::new(1, 0, -1, 0), "N s/m"),
    (Dim::new(1, 2, -3, 0), "W"),
    (Dim::new(1, 1, -1, 0), "N s"),
];

/// The derived SI name of a dimension, if it has one.
pub fn named_unit(dim: Dim) -> Option<&'static str> {
    NAMED_UNITS.iter().find(|(d, _)| *d == dim).map(|(_, n)| *n)
}

/// The SI name of a dimension, using N, N m, W where they read naturally.
pub fn si_name(dim: Dim) -> String {
    named_unit(dim)
        .map(str::to_string)
        .unwrap_or_else(|| dim.to_string())
}

/// One named unit atom: name, factor to SI, dimension.
struct Atom {
    name: &'static str,
    scale: f64,
    dim: Dim,
}

const PI: f64 = std::f64::consts::PI;

const ATOMS: &[Atom] = &[
    Atom {
        name: "m",
        scale: 1.0,
        dim: Dim::LENGTH,
    },
    Atom {
        name: "mm",
        scale: 1e-3,
        dim: Dim::LENGTH,
    },
    Atom {
        name: "cm",
        scale: 1e-2,
        dim: Dim::LENGTH,
    },
    Atom {
        name: "km",
        scale: 1e3,
        dim: Dim::LENGTH,
    },
    Atom {
        name: "um",
        scale: 1e-6,
        dim: Dim::LENGTH,
    },
    Atom {
        name: "kg",
        scale: 1.0,
        dim: Dim::MASS,
    },
    Atom {
        name: "g",
        scale: 1e-3,
        dim: Dim::MASS,
    },
    Atom {
        name: "mg",
        scale: 1e-6,
        dim: Dim::MASS,
    },
    Atom {
        name: "s",
        scale: 1.0,
        dim: Dim::TIME,
    },
    Atom {
        name: "ms",
        scale: 1e-3,
        dim: Dim::TIME,
    },
    Atom {
        name: "us",
        scale: 1e-6,
        dim: Dim::TIME,
    },
    Atom {
        name: "min",
        scale: 60.0,
        dim: Dim::TIME,
    },
    Atom {
        name: "h",
        scale: 3600.0,
        dim: Dim::TIME,
    },
    Atom {
        name: "Hz",
        scale: 1.0,
        dim: Dim::new(0, 0, -1, 0),
    },
    Atom {
        name: "N",
        scale: 1.0,
        dim: Dim::FORCE,
    },
    Atom {
        name: "kN",
        scale: 1e3,
        dim: Dim::FORCE,
    },
    Atom {
        name: "mN",
        scale: 1e-3,
        dim: Dim::FORCE,
    },
    Atom {
        name: "J",
        scale: 1.0,
        dim: Dim::ENERGY,
    },
    Atom {
        name: "mJ",
        scale: 1e-3,
        dim: Dim::ENERGY,
    },
    Atom {
        name: "W",
        scale: 1.0,
        dim: Dim::new(1, 2, -3, 0),
    },
    Atom {
        name: "Pa",
        scale: 1.0,
        dim: Dim::new(1, -1, -2, 0),
    },
    Atom {
        name: "kPa",
        scale: 1e3,
        dim: Dim::new(1, -1, -2, 0),
    },
    Atom {
        name: "rad",
        scale: 1.0,
        dim: Dim::ANGLE,
    },
    Atom {
        name: "mrad",
        scale: 1e-3,
        dim: Dim::ANGLE,
    },
    Atom {
        name: "deg",
        scale: PI / 180.0,
        dim: Dim::ANGLE,
    },
    Atom {
        name: "rev",
        scale: 2.0 * PI,
        dim: Dim::ANGLE,
    },
    Atom {
        name: "rpm",
        scale: 2.0 * PI / 60.0,
        dim: Dim::ANGULAR_VELOCITY,
    },
    Atom {
        name: "percent",
        scale: 0.01,
        dim: Dim::NONE,
    },
    Atom {
        name: "1",
        scale: 1.0,
        dim: Dim::NONE,
    },
];

/// Looks up a unit atom by name.
pub fn atom(name: &str) -> Option<Unit> {
    ATOMS.iter().find(|a| a.name == name).map(|a| Unit {
        dim: a.dim,
        scale: a.scale,
        text: a.name.to_string(),
    })
}

/// Names of all unit atoms, for hints.
pub fn atom_names() -> impl Iterator<Item = &'static str> {
    ATOMS.iter().map(|a| a.name)
}

/// Formats a value given in SI in a unit for display, e.g. 0.785 rad in deg.
pub fn from_si(value: f64, unit: &Unit) -> f64 {
    value / unit.scale
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_is_compatible_with_dimensionless() {
        assert!(Dim::ANGLE.compatible(Dim::NONE));
        assert!(!Dim::MASS.compatible(Dim::new(1, 0, -2, 0)));
        let moment_arm_times_speed = Dim::LENGTH.mul(Dim::ANGULAR_VELOCITY);
        assert!(moment_arm_times_speed.compatible(Dim::VELOCITY));
    }

    #[test]
    fn deg_scale() {
        let d = atom("deg").unwrap();
        assert!((d.scale * 180.0 - PI).abs() < 1e-15);
        assert!(d.is_angle());
    }

    #[test]
    fn names() {
        assert_eq!(si_name(Dim::new(1, 2, -1, -1)), "N m s/rad");
        assert_eq!(Dim::new(0, 1, -2, 0).to_string(), "m s^-2");
    }
}
