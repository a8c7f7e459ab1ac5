//! The demo's MVC and FES step: thesis chapters 6 and 7 on the bundled
//! elbow with the thesis's own data (tests/data/mvc).

use super::demo::{Ctx, Outcome};
use crate::diag::{Error, Result};
use crate::mvc::{self, CurveKind, Direction, Rig, fes};
use crate::report::Section;
use crate::report::plot;
use std::path::{Path, PathBuf};

/// The thesis's MVC data beside the bundled model.
fn data_dir(cx: &Ctx) -> Result<PathBuf> {
    let root = cx
        .model_path
        .parent()
        .and_then(Path::parent)
        .unwrap_or(Path::new("."));
    let d = root.join("tests/data/mvc");
    if d.is_dir() {
        Ok(d)
    } else {
        Err(Error::msg(format!(
            "the thesis's MVC data are not at {}",
            d.display()
        )))
    }
}

/// Rows of a CSV file after its header, comment lines skipped.
fn rows(path: &Path) -> Result<Vec<Vec<String>>> {
    let err = |e: csv::Error| Error::msg(format!("{}: {e}", path.display()));
    let mut reader = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(path)
        .map_err(err)?;
    reader
        .records()
        .map(|r| {
            r.map(|r| r.iter().map(str::to_string).collect())
                .map_err(err)
        })
        .collect()
}

fn num(r: &[String], i: usize) -> Result<f64> {
    r.get(i)
        .and_then(|s| s.parse::<f64>().ok())
        .ok_or_else(|| Error::msg(format!("bad number in column {} of {r:?}", i + 1)))
}

pub fn mvc_step(cx: &mut Ctx) -> Result<Outcome> {
    let dir = data_dir(cx)?;
    let mut sec = Section::new("");
    sec.text(
        "Isometric MVC (thesis chapter 6): `msk mvc` turns each force-plate reading into the hand force \
         (Eqn 6.8), the joint moment and the contractile-element force F_ce = M / |r(theta)| with the \
         moment arm and bulk length of the compiled model (`biceps.moment_arm`, `biceps.muscle_length`), \
         propagating the force SD and the 1.87 deg angle SD of thesis 6.4. A sarcomere force-length curve \
         (Fig 2.7) is fitted to each table and declared in the model (`msk mvc --fit sarcomere --write`). \
         Rows the model cannot explain are flagged.",
    );
    let n_flags = mvc_tables(cx, &dir, &mut sec)?;
    fes_section(cx, &dir, &mut sec)?;
    Ok(Outcome {
        section: sec,
        summary: format!("5 subjects x 2 directions, {n_flags} flagged rows, FES P1 and P3"),
        error: None,
    })
}

/// One subject's MVC table in one direction, with the thesis's rig.
fn mvc_analysis(
    cx: &Ctx,
    dir: &Path,
    rig_rows: &[Vec<String>],
    s: &str,
    d: Direction,
) -> Result<mvc::Analysis> {
    let c = cx.session.variant(Some(s), None, &[])?;
    let r = rig_rows
        .iter()
        .find(|r| r.first().is_some_and(|x| x == s) && r.get(1).is_some_and(|x| x == d.name()))
        .ok_or_else(|| Error::msg(format!("rig.csv has no row for {s} {}", d.name())))?;
    let rig = Rig {
        d_load: num(r, 2)? * 1e-3,
        d_cross_a: num(r, 3)? * 1e-3,
        d_cross_b: mvc::D_CROSS_B,
    };
    let data = mvc::read_csv(&dir.join(format!("{}_{}.csv", s.to_lowercase(), d.name())))?;
    let mut opts = mvc::Options::new(d, rig);
    opts.angle_sd = 1.87f64.to_radians();
    opts.fit = Some(CurveKind::Sarcomere);
    mvc::analyse(&c, &data, &opts)
}

/// The summary row of one analysis.
fn mvc_row(s: &str, d: Direction, an: &mvc::Analysis) -> Vec<String> {
    let fit = an.fit.as_ref();
    let (lo, hi) = an
        .rows
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), r| {
            (a.min(r.length_m), b.max(r.length_m))
        });
    vec![
        s.to_string(),
        format!("{} ({})", d.name(), an.muscle),
        format!("{:.3} .. {:.3}", lo, hi),
        format!("{:.0}", an.max_force_n),
        fit.map(|f| mvc::estimate_text(f.f_max_n, f.f_max_sd_n, 0))
            .unwrap_or_default(),
        fit.map(mvc::CurveFit::optimal_text).unwrap_or_default(),
        fit.map(|f| format!("{:.2} ({} rows)", f.chi2, f.rows.len()))
            .unwrap_or_default(),
    ]
}

/// Every subject's MVC tables: CSVs, plots, the summary table and the
/// flagged rows; returns how many rows were flagged.
fn mvc_tables(cx: &Ctx, dir: &Path, sec: &mut Section) -> Result<usize> {
    let rig_rows = rows(&dir.join("rig.csv"))?;
    let mut table = Vec::new();
    let mut flags = Vec::new();
    std::fs::create_dir_all(cx.out.join("mvc"))
        .map_err(|e| Error::msg(format!("cannot create mvc folder: {e}")))?;
    for s in ["P1", "P2", "P3", "P6", "P7"] {
        let mut panels = Vec::new();
        for d in [Direction::Flexion, Direction::Extension] {
            let an = mvc_analysis(cx, dir, &rig_rows, s, d)?;
            table.push(mvc_row(s, d, &an));
            for r in &an.rows {
                for f in &r.flags {
                    flags.push(format!(
                        "{s} {} at {:.1} deg: {}: {}",
                        d.name(),
                        r.angle_deg,
                        f.kind,
                        f.reason
                    ));
                }
            }
            let csv = format!("mvc/{}_{}.csv", s.to_lowercase(), d.name());
            crate::report::write_file(&cx.out.join(&csv), &an.csv())?;
            panels.extend(super::mvc_plot::analysis_panels(&an, s));
        }
        let file = format!("plots/mvc_{}.svg", s.to_lowercase());
        plot::write_svg(&cx.out.join(&file), &panels)?;
        sec.figure(
            file,
            format!(
                "{s}: biceps (flexion) and triceps (extension) CE force against bulk length, raw and \
                 normalised to the largest unflagged force, with the fitted sarcomere curve (thesis Figs 6.16-6.17)."
            ),
        );
    }
    sec.table(
        [
            "subject",
            "direction (muscle)",
            "length range (m)",
            "max F_ce (N)",
            "fitted F_max (N)",
            "optimal length (mm)",
            "chi^2 (rows)",
        ]
        .map(String::from)
        .to_vec(),
        table,
    );
    let n_flags = flags.len();
    if flags.is_empty() {
        sec.text("No row was flagged.");
    } else {
        sec.text("Rows the model does not explain:");
        sec.list(flags);
    }
    Ok(n_flags)
}

/// The FES options of one row of fes.csv (Tables 7.4-7.5 and the thesis's
/// fitted scale and simulated angles).
fn fes_options(r: &[String]) -> Result<fes::Options> {
    let mut opts = fes::Options {
        isometric: Some(fes::Isometric {
            angle: num(r, 3)?.to_radians(),
            measured: num(r, 4)?,
            measured_sd: num(r, 5)?,
            rig: Rig {
                d_load: num(r, 8)? * 1e-3,
                d_cross_a: num(r, 9)? * 1e-3,
                d_cross_b: mvc::D_CROSS_B,
            },
        }),
        measured: Some(fes::Measured {
            start: num(r, 10)?.to_radians(),
            start_sd: num(r, 11)?.to_radians(),
            steady: num(r, 12)?.to_radians(),
            steady_sd: num(r, 13)?.to_radians(),
        }),
        ..fes::Options::default()
    };
    let thesis_scale = num(r, 15)?;
    opts.compare = vec![(
        format!("the thesis's fitted scale {thesis_scale}"),
        thesis_scale,
    )];
    // The thesis's own simulated angles (an empty cell: not printed).
    for (scale, col) in [(1.0, 16), (thesis_scale, 17)] {
        if r.get(col).is_some_and(|c| !c.is_empty()) {
            opts.thesis.push((scale, num(r, col)?.to_radians()));
        }
    }
    Ok(opts)
}

/// The FES summary row of one subject.
fn fes_row(r: &[String], rep: &fes::FesReport) -> Vec<String> {
    let cell = |i: usize| r.get(i).cloned().unwrap_or_default();
    let pred = |i: usize| {
        rep.predictions
            .get(i)
            .map(|p| format!("{:.1}", p.steady_deg))
            .unwrap_or_default()
    };
    vec![
        cell(0),
        pred(0),
        format!("{:.1} N: {}", rep.experiment_force_n, pred(1)),
        rep.isometric
            .as_ref()
            .map(|i| format!("{:.1} N: {}", i.force_n, pred(2)))
            .unwrap_or_default(),
        format!("{} +- {}", cell(12), cell(13)),
        rep.fit_steady
            .as_ref()
            .map(|f| format!("{:.3} ({:.3} .. {:.3})", f.scale, f.ci95[0], f.ci95[1]))
            .unwrap_or_default(),
        rep.fit_flexion
            .as_ref()
            .map(|f| format!("{:.3}", f.scale))
            .unwrap_or_default(),
        cell(15),
        rep.thesis_simulated
            .iter()
            .map(|t| format!("{:.3}: {} (msk {:.1})", t.scale, t.thesis_deg, t.msk_deg))
            .collect::<Vec<_>>()
            .join("; "),
    ]
}

/// FES (thesis chapter 7): each subject of fes.csv simulated and fitted.
fn fes_section(cx: &Ctx, dir: &Path, sec: &mut Section) -> Result<()> {
    sec.text(
        "FES (thesis chapter 7): `msk fes` simulates the FES flexion experiment of the model \
         (`fes_p1`, `fes_p3`: upper-arm tilt 54 deg and 60 deg, re-measured arm mass, start at the measured \
         starting angle, a step of biceps CE force) and fits the force scale that brings the steady angle to \
         the measured one (Table 7.5).",
    );
    let mut fes_table = Vec::new();
    for r in &rows(&dir.join("fes.csv"))? {
        let s = r
            .first()
            .ok_or_else(|| Error::msg("fes.csv: a row without a subject"))?;
        let c = cx
            .session
            .variant(Some(s), Some(&format!("fes_{}", s.to_lowercase())), &[])?;
        let rep = fes::run(&c, &fes_options(r)?)?;
        let file = format!("plots/fes_{}.svg", s.to_lowercase());
        plot::write_svg(&cx.out.join(&file), &[super::mvc_plot::fes_panel(&rep)])?;
        sec.code(rep.text());
        sec.figure(
            file,
            format!("{s}: simulated FES elbow flexion; dashed: the measured angles of Table 7.5."),
        );
        fes_table.push(fes_row(r, &rep));
    }
    sec.table(
        [
            "subject",
            "passive (deg)",
            "Table 7.4 force (deg)",
            "Eqn 6.10 force (deg)",
            "measured (deg)",
            "scale to measured angle",
            "scale to measured flexion",
            "thesis scale",
            "thesis simulated, scale: deg (msk)",
        ]
        .map(String::from)
        .to_vec(),
        fes_table,
    );
    sec.text(
        "msk's steady angles differ from the thesis's own simulations (Figs 7.8-7.9). Not through the inertia: \
         the FES experiments take J from Eqn 5.4 where Table 7.3 prints other values, but a settled angle is a \
         static balance of gravity, the passive springs and the limits, and a 47 % longer forearm cylinder \
         (J about doubled) or reading at 8 s instead of 10 s moves it by under 0.1 deg (tests/mvc.rs). The \
         thesis does not print the moments of its simulation, so the rest of the gap is not established here.",
    );
    Ok(())
}
