//! The plots of `msk mvc` and `msk fes` (and of the demo's MVC and FES
//! steps), drawn from the reports the library returns.

use crate::mvc::{self, Analysis, fes::FesReport};
use crate::report::plot::{Panel, Series};

/// Force against length, raw and normalised (thesis Figs 6.16-6.17),
/// with the fitted curve when there is one.
pub fn analysis_panels(an: &Analysis, label: &str) -> Vec<Panel> {
    let mut idx: Vec<usize> = (0..an.rows.len()).collect();
    idx.sort_by(|&a, &b| an.rows[a].length_m.total_cmp(&an.rows[b].length_m));
    let pts = |f: &dyn Fn(&mvc::Row) -> f64, flagged: bool| -> Vec<(f64, f64)> {
        idx.iter()
            .map(|&i| &an.rows[i])
            .filter(|r| r.flags.is_empty() != flagged)
            .map(|r| (r.length_m, f(r)))
            .collect()
    };
    let mut raw = vec![Series {
        label: format!("{label} F_ce"),
        points: pts(&|r| r.force_n, false),
    }];
    let mut norm = vec![Series {
        label: format!("{label} F_ce / max"),
        points: pts(&|r| r.normalised, false),
    }];
    let flagged = pts(&|r| r.force_n, true);
    if !flagged.is_empty() {
        // Each flagged point as its own short vertical tick, so that no
        // line joins it to the others.
        for (k, &(x, y)) in flagged.iter().enumerate() {
            let lbl = if k == 0 {
                format!("{label} flagged")
            } else {
                String::new()
            };
            raw.push(Series {
                label: lbl.clone(),
                points: vec![(x, y * 0.97), (x, y * 1.03)],
            });
            let yn = y / an.max_force_n;
            norm.push(Series {
                label: lbl,
                points: vec![(x, yn * 0.97), (x, yn * 1.03)],
            });
        }
    }
    if let Some(f) = &an.fit {
        let (lo, hi) = idx
            .iter()
            .map(|&i| an.rows[i].length_m)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
        let curve: Vec<(f64, f64)> = (0..=100)
            .map(|k| {
                let x = lo + (hi - lo) * k as f64 / 100.0;
                (x, f.force(x))
            })
            .collect();
        norm.push(Series {
            label: format!("fitted {}", f.curve.name()),
            points: curve
                .iter()
                .map(|&(x, y)| (x, y / an.max_force_n))
                .collect(),
        });
        raw.push(Series {
            label: format!("fitted {}", f.curve.name()),
            points: curve,
        });
    }
    vec![
        Panel {
            title: format!(
                "{} CE force against muscle length ({})",
                an.muscle,
                an.direction.name()
            ),
            x_label: format!("{} bulk length (m)", an.muscle),
            y_label: "F_ce (N)".into(),
            series: raw,
            refs: Vec::new(),
        },
        Panel {
            title: format!("{} normalised CE force against muscle length", an.muscle),
            x_label: format!("{} bulk length (m)", an.muscle),
            y_label: "F_ce / max".into(),
            series: norm,
            refs: vec![(1.0, "max".into())],
        },
    ]
}

/// The time courses as one panel.
pub fn fes_panel(r: &FesReport) -> Panel {
    let mut refs = Vec::new();
    if let Some(sd) = r.measured_steady_deg {
        refs.push((sd[0], "measured under FES".to_string()));
    }
    if let Some(st) = r.measured_start_deg {
        refs.push((st[0], "measured start".to_string()));
    }
    Panel {
        title: format!(
            "FES elbow flexion{}",
            r.subject
                .as_ref()
                .map(|s| format!(", {s}"))
                .unwrap_or_default()
        ),
        x_label: "time (s)".into(),
        y_label: "theta (deg)".into(),
        series: r
            .predictions
            .iter()
            .map(|p| Series {
                label: p.label.clone(),
                points: r
                    .time_s
                    .iter()
                    .copied()
                    .zip(p.theta_deg.iter().copied())
                    .collect(),
            })
            .collect(),
        refs,
    }
}
