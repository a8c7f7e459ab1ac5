//! Circle wrapping against an independent computation from explicit
//! tangent points, and `check` refusing every configuration it cannot
//! represent (an arc of more than half the circle, a point inside it, a
//! jump in length).

mod common;

use common::*;
use msk::compile::{Options, compile};
use msk::diag::Source;
use msk::eval::Evaluator;
use msk::sim::{Inputs, Stepper};
use std::f64::consts::PI;

/// A point `at (D, E)` on a segment whose axis points at `phi` from straight down.
fn point(phi: f64, d: f64, e: f64) -> (f64, f64) {
    (
        d * phi.sin() + e * phi.cos(),
        -d * phi.cos() + e * phi.sin(),
    )
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

/// Distance from the origin to the segment a-b.
fn segment_distance(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (ex, ey) = (b.0 - a.0, b.1 - a.1);
    let s = (-(a.0 * ex + a.1 * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
    (a.0 + s * ex).hypot(a.1 + s * ey)
}

/// The tangent point on the circle of radius r (centred at the origin)
/// seen from p, on the side a path leaving p in direction sigma touches.
fn tangent_point(p: (f64, f64), r: f64, sigma: f64) -> (f64, f64) {
    let a = (r / p.0.hypot(p.1)).acos();
    let ang = p.1.atan2(p.0) + sigma * a;
    (r * ang.cos(), r * ang.sin())
}

/// Length of the path from p to q around the circle in direction sigma
/// (tangent, arc between the explicit tangent points, tangent), its arc
/// angle, and whether it is straight. The path keeps the centre on its
/// sigma side: it is straight only when the line p-q misses the circle
/// with the centre on that side.
fn independent(p: (f64, f64), q: (f64, f64), r: f64, sigma: f64) -> (f64, f64, bool) {
    let cross = p.0 * q.1 - p.1 * q.0;
    let misses = segment_distance(p, q) >= r;
    if misses && sigma * cross >= 0.0 {
        return (dist(p, q), 0.0, true);
    }
    let t1 = tangent_point(p, r, sigma);
    let t2 = tangent_point(q, r, -sigma);
    let arc = (sigma * (t2.1.atan2(t2.0) - t1.1.atan2(t1.0))).rem_euclid(2.0 * PI);
    (dist(p, t1) + r * arc + dist(t2, q), arc, false)
}

struct Config {
    origin: (f64, f64),
    insertion: (f64, f64),
    r: f64,
    sigma: f64,
    range: (f64, f64),
}

fn model_text(c: &Config) -> String {
    format!(
        r#"
model wrap "a muscle over a wrapping circle"
gravity 9.81 m/s^2 down
segment upper_arm fixed
segment forearm {{ mass 1 kg  com 0.15 m  inertia 0.02 kg m^2 about com }}
joint elbow hinge upper_arm -> forearm {{
  coordinate theta start {start} rad
  range {lo} rad .. {hi} rad
}}
muscle m modified_hill {{
  path upper_arm at ({d1} m, {e1} m) -> wrap elbow radius {r} m {dir} -> forearm at ({d2} m, {e2} m)
  rest 0.01 m
  spring 100 N/m
}}
output theta, m.length, m.moment_arm
"#,
        start = 0.5 * (c.range.0 + c.range.1),
        lo = c.range.0,
        hi = c.range.1,
        d1 = c.origin.0,
        e1 = c.origin.1,
        d2 = c.insertion.0,
        e2 = c.insertion.1,
        r = c.r,
        dir = if c.sigma > 0.0 { "ccw" } else { "cw" },
    )
}

/// msk's length and moment arm at theta.
fn msk_length(ev: &Evaluator, theta: f64) -> (f64, f64) {
    let idx = |n: &str| {
        ev.model
            .quantities
            .iter()
            .position(|q| q.name == n)
            .unwrap()
    };
    let mut ws = ev.workspace();
    let x = [theta, 0.0];
    let modes = modes_at(ev, &x, &[]);
    let mut out = vec![0.0; ev.n_quantity_roots()];
    ev.quantities(&mut ws, 0.0, &x, &[], &modes.switches, &mut out);
    (out[idx("m.length")], out[idx("m.moment_arm")])
}

fn geometry(c: &Config, theta: f64) -> ((f64, f64), (f64, f64)) {
    (
        point(0.0, c.origin.0, c.origin.1),
        point(theta, c.insertion.0, c.insertion.1),
    )
}

const ISSUE_CASE: Config = Config {
    origin: (0.25, -0.02),
    insertion: (0.03, 0.025),
    r: 0.02,
    sigma: -1.0,
    range: (100.0 * PI / 180.0, 170.0 * PI / 180.0),
};

#[test]
fn an_arc_past_half_a_circle_between_the_points_stays_wrapped() {
    // Origin and insertion subtend more than 180 deg at the joint over
    // most of the range; the true arc runs from 71 deg down to 1 deg, and
    // the straight line passes as close as 3 mm to the centre of the 20 mm
    // circle. An atan2 principal value used to snap the path to that line.
    let c = ISSUE_CASE;
    let compiled = from_text(&model_text(&c), &[]);
    assert!(
        compiled.warnings.is_empty(),
        "{}",
        compiled.render_warnings()
    );
    let ev = Evaluator::new(compiled.model.clone());
    let mut crossed = false;
    for k in 0..=700 {
        let th = c.range.0 + (c.range.1 - c.range.0) * k as f64 / 700.0;
        let (p, q) = geometry(&c, th);
        let (want, arc, straight) = independent(p, q, c.r, c.sigma);
        let (got, arm) = msk_length(&ev, th);
        assert!(
            !straight && arc > 0.0 && arc < 72f64.to_radians(),
            "arc {arc}"
        );
        assert!((got - want).abs() < 1e-12, "theta {th}: {got} vs {want}");
        // Wrapped: the moment arm is the radius, an extensor's sign (-dl/dq > 0 for cw here).
        assert!((arm - c.r).abs() < 1e-12, "moment arm {arm}");
        let (px, py) = p;
        let (qx, qy) = q;
        let subtended = (c.sigma * (px * qy - py * qx)).atan2(px * qx + py * qy);
        crossed |= subtended < 0.0;
    }
    assert!(crossed, "the sweep reaches points more than 180 deg apart");
}

#[test]
fn the_simulated_length_is_continuous_and_right_along_the_motion() {
    let c = ISSUE_CASE;
    // A weak spring: gravity swings the forearm down through the range.
    let text = model_text(&c).replace("rest 0.01 m", "rest 0.3 m");
    let compiled = from_text(&text, &["theta=168deg"]);
    let ev = Evaluator::new(compiled.model.clone());
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, dopri(1e-10)).unwrap();
    let times: Vec<f64> = (0..=1500).map(|k| k as f64 * 0.001).collect();
    let names = ["theta", "m.length", "m.moment_arm"].map(String::from);
    let rows = st.run_sampled(&times, &names).unwrap();
    let mut min_theta = f64::INFINITY;
    // Down to 95 deg, where the forearm has left the declared range.
    let in_range = rows
        .iter()
        .take_while(|r| r[0] > 95f64.to_radians())
        .count();
    for w in rows[..in_range].windows(2) {
        let (th, l) = (w[1][0], w[1][1]);
        min_theta = min_theta.min(th);
        let (p, q) = geometry(&c, th);
        let (want, _, _) = independent(p, q, c.r, c.sigma);
        assert!((l - want).abs() < 1e-9, "theta {th}: length {l} vs {want}");
        // No jump: the change is the moment arm times the angle moved.
        let moved = (w[1][0] - w[0][0]).abs();
        let arm = w[0][2].abs().max(w[1][2].abs());
        assert!(
            (w[1][1] - w[0][1]).abs() <= 1.01 * arm * moved + 1e-12,
            "{:?} -> {:?}",
            w[0],
            w[1]
        );
    }
    assert!(
        min_theta < 100f64.to_radians(),
        "the forearm falls through the whole range ({min_theta})"
    );
}

fn try_compile(text: &str) -> Result<Evaluator, String> {
    compile(&Source::new("wrap.msk", text), &Options::default())
        .map(|c| Evaluator::new(c.model))
        .map_err(|e| e.render())
}

#[test]
fn a_randomised_sweep_agrees_with_tangent_points_or_is_refused() {
    let mut rng = common::Noise::from_state(0x2545_f491_4f6c_dd1d);
    let (mut accepted, mut refused, mut wrapped, mut long_arcs) = (0, 0, 0, 0);
    for case in 0..300 {
        let lo = rng.range(0.0, 2.6);
        let c = Config {
            origin: (rng.range(0.05, 0.35), rng.range(-0.06, 0.06)),
            insertion: (rng.range(0.0, 0.12), rng.range(-0.06, 0.06)),
            r: rng.range(0.005, 0.05),
            sigma: if rng.uniform() < 0.5 { 1.0 } else { -1.0 },
            range: (lo, lo + rng.range(0.2, 1.2)),
        };
        let samples: Vec<f64> = (0..=90)
            .map(|k| c.range.0 + (c.range.1 - c.range.0) * k as f64 / 90.0)
            .collect();
        // What the independent geometry says must be refused somewhere.
        let mut must_refuse = false;
        for &th in &samples {
            let (p, q) = geometry(&c, th);
            let inside = p.0.hypot(p.1) <= c.r * 1.001 || q.0.hypot(q.1) <= c.r * 1.001;
            if inside || independent(p, q, c.r, c.sigma).1 > PI + 0.02 {
                must_refuse = true;
            }
        }
        let text = model_text(&c);
        let ev = match try_compile(&text) {
            Ok(ev) => ev,
            Err(e) => {
                assert!(e.contains("error"), "case {case}: {e}");
                refused += 1;
                continue;
            }
        };
        assert!(!must_refuse, "case {case} was accepted:\n{text}");
        accepted += 1;
        for &th in &samples {
            let (p, q) = geometry(&c, th);
            let (want, arc, straight) = independent(p, q, c.r, c.sigma);
            let (got, _) = msk_length(&ev, th);
            if !straight && arc > 0.0 {
                wrapped += 1;
                if segment_distance(p, q) < c.r {
                    long_arcs += 1;
                }
            }
            // Near the lift-off the two branches meet; elsewhere they differ.
            assert!(
                (got - want).abs() < 1e-9,
                "case {case}, theta {th}: msk {got}, tangent points {want} (straight {straight}, arc {arc})\n{text}"
            );
        }
    }
    assert!(
        accepted > 50 && refused > 20,
        "{accepted} accepted, {refused} refused"
    );
    assert!(
        wrapped > 1000 && long_arcs > 100,
        "{wrapped} wrapped, {long_arcs} through the circle"
    );
}

#[test]
fn check_refuses_a_path_that_jumps_or_wraps_past_half_the_circle() {
    // The same muscle down to -40 deg: the arc grows past 180 deg at -9 deg.
    let mut c = ISSUE_CASE;
    c.range = ((-40f64).to_radians(), 170f64.to_radians());
    let e = try_compile(&model_text(&c))
        .map(|_| ())
        .expect_err("refused");
    assert!(e.contains("more than half of the circle"), "{e}");
    // A via point on the forearm whose straight part crosses the circle.
    let text = model_text(&ISSUE_CASE).replace(
        "-> forearm at (0.03 m, 0.025 m)",
        "-> forearm at (0.03 m, 0.025 m) -> forearm at (-0.03 m, -0.025 m)",
    );
    assert!(text.contains("(-0.03 m, -0.025 m)"), "{text}");
    let e = try_compile(&text).map(|_| ()).expect_err("refused");
    assert!(e.contains("passes through the wrapping circle"), "{e}");
}
