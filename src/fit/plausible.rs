//! Data values implausible for their unit: a column read in SI whose
//! values no joint, muscle or limb reaches (an angle beyond two turns in
//! rad, a position of tens of metres, ...) was most likely recorded in
//! another unit than its header says. Each such column gets a warning
//! that names the likely unit.

use crate::data::ColumnUnit;
use crate::units::Dim;

/// A kind of quantity: its SI unit, the largest magnitude plausible for a
/// musculoskeletal record in it, and the unit such values usually are in.
struct Scale {
    dim: Dim,
    si: &'static str,
    limit: f64,
    likely: &'static str,
    /// One `likely` unit in SI.
    likely_si: f64,
}

const SCALES: [Scale; 7] = [
    Scale {
        dim: Dim::ANGLE,
        si: "rad",
        limit: 4.0 * std::f64::consts::PI,
        likely: "deg",
        likely_si: std::f64::consts::PI / 180.0,
    },
    Scale {
        dim: Dim::ANGULAR_VELOCITY,
        si: "rad/s",
        // 100 rad/s is 5700 deg/s, beyond the fastest throwing motions.
        limit: 100.0,
        likely: "deg/s",
        likely_si: std::f64::consts::PI / 180.0,
    },
    Scale {
        dim: Dim::LENGTH,
        si: "m",
        limit: 10.0,
        likely: "mm",
        likely_si: 1e-3,
    },
    Scale {
        dim: Dim::VELOCITY,
        si: "m/s",
        limit: 50.0,
        likely: "mm/s",
        likely_si: 1e-3,
    },
    Scale {
        dim: Dim::ACCELERATION,
        si: "m/s^2",
        limit: 1e4,
        likely: "mm/s^2",
        likely_si: 1e-3,
    },
    Scale {
        dim: Dim::FORCE,
        si: "N",
        // Ten tonnes: more than any muscle or force plate of a limb.
        limit: 1e5,
        likely: "mN",
        likely_si: 1e-3,
    },
    Scale {
        dim: Dim::TORQUE,
        si: "N m",
        limit: 1e4,
        likely: "N mm",
        likely_si: 1e-3,
    },
];

/// The warnings for columns (name, kind, values in SI) of a record whose
/// header units are `units`.
pub fn unit_doubts<'a>(
    units: &[ColumnUnit],
    columns: impl IntoIterator<Item = (&'a str, Dim, &'a [f64])>,
) -> Vec<String> {
    let mut out = Vec::new();
    for (name, dim, values) in columns {
        // Exact kinds: a torque column is no angle, an angle no number.
        let Some(s) = SCALES.iter().find(|s| s.dim == dim) else {
            continue;
        };
        let top = values
            .iter()
            .filter(|v| v.is_finite())
            .map(|v| v.abs())
            .fold(0.0, f64::max);
        if top <= s.limit {
            continue;
        }
        let declared = units
            .iter()
            .find(|u| u.name == name)
            .and_then(|u| u.unit.as_ref());
        out.push(match declared {
            None => format!(
                "column `{name}` has no unit, so it is read in {}, but its values reach {top:.4} ({:.0} {}): if it is in {}, write `{name} [{}]` in the header",
                s.si,
                top / s.likely_si,
                s.likely,
                unit_word(s.likely),
                s.likely
            ),
            Some(u) => format!(
                "column `{name}` is in {}, and its values reach {top:.4e} {}, beyond any musculoskeletal scale: is `[{}]` the unit it was recorded in?",
                u.text, s.si, u.text
            ),
        });
    }
    out
}

fn unit_word(u: &str) -> &str {
    match u {
        "deg" => "degrees",
        "deg/s" => "degrees per second",
        "mm" => "millimetres",
        "mm/s" => "millimetres per second",
        _ => u,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doubts(name: &str, unit: Option<&str>, dim: Dim, values: &[f64]) -> Vec<String> {
        let units = vec![ColumnUnit {
            name: name.into(),
            unit: unit.map(|u| crate::syntax::parse_unit(u).unwrap()),
        }];
        unit_doubts(&units, [(name, dim, values)])
    }

    #[test]
    fn each_kind_of_column_is_doubted_beyond_its_scale_only() {
        for (dim, plausible, not) in [
            (Dim::ANGLE, 3.0, 150.0),
            (Dim::ANGULAR_VELOCITY, 20.0, 600.0),
            (Dim::LENGTH, 0.3, 300.0),
            (Dim::VELOCITY, 2.0, 900.0),
            (Dim::FORCE, 800.0, 4e5),
            (Dim::TORQUE, 60.0, 6e4),
        ] {
            assert!(doubts("c", None, dim, &[0.0, plausible]).is_empty());
            let w = doubts("c", None, dim, &[0.0, -not]);
            assert_eq!(w.len(), 1, "{dim:?}");
            assert!(w[0].contains("has no unit"), "{}", w[0]);
        }
    }

    #[test]
    fn a_length_in_millimetres_under_no_unit_names_millimetres() {
        let w = doubts("x", None, Dim::LENGTH, &[250.0, 310.0]);
        assert!(w[0].contains("reach 310.0000 (310000 mm)"), "{}", w[0]);
        assert!(w[0].contains("write `x [mm]`"), "{}", w[0]);
    }

    #[test]
    fn a_declared_unit_is_questioned_only_when_the_values_are_absurd() {
        assert!(doubts("x", Some("mm"), Dim::LENGTH, &[0.31]).is_empty());
        let w = doubts("x", Some("km"), Dim::LENGTH, &[310_000.0]);
        assert!(w[0].contains("is `[km]` the unit"), "{}", w[0]);
    }

    #[test]
    fn the_angle_message_keeps_its_degrees_hint() {
        let w = doubts("theta", None, Dim::ANGLE, &[146.9629]);
        assert!(
            w[0].contains("so it is read in rad, but its values reach 146.9629 (8420 deg): if it is in degrees, write `theta [deg]` in the header"),
            "{}",
            w[0]
        );
    }
}
