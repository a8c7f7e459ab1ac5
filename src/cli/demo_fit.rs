//! The demo's fit and diagnose steps, on the bundled example data in
//! models/data (simulated from subject P2 with 2 mrad noise; the diagnose
//! example also has dry friction at the elbow, which the model lacks).

use super::demo::{Ctx, Outcome};
use super::fit_cmd::{plot_fit, plot_surface};
use crate::data;
use crate::diag::Result;
use crate::diagnose::{DiagnoseOptions, diagnose};
use crate::fit::{FitOptions, Objective, Problem, Seeds, TrialSpec};
use crate::ir::print::fmt_sig;
use crate::report::Section;
use std::path::PathBuf;

const TRIALS: [&str; 6] = [
    "exp2", "exp2_1kg", "exp2_2kg", "exp3", "exp3_1kg", "exp3_2kg",
];
/// The dry friction the diagnose example was simulated with (N m).
const FRICTION_TRUTH: f64 = 0.08;
/// Thesis Table 5.3, subject P2: the values the example data were made with.
const TRUTH: [(&str, f64); 7] = [
    ("b_arm", 0.285),
    ("k_m1", 218.0),
    ("b_m1", 0.188),
    ("k_m2", 148.0),
    ("b_m2", 0.192),
    ("k_lim", 0.0436),
    ("b_lim", 0.306),
];

fn data_dir(cx: &Ctx) -> PathBuf {
    cx.model_path
        .parent()
        .map(|p| p.join("data"))
        .unwrap_or_else(|| PathBuf::from("models/data"))
}

fn load(cx: &Ctx, file: &str, experiment: &str) -> Result<TrialSpec> {
    let path = data_dir(cx).join(file);
    let (table, units) = data::load(&path, &data::LoadOptions::default())?;
    Ok(TrialSpec {
        label: experiment.to_string(),
        table,
        units,
        experiment: Some(experiment.to_string()),
        sets: vec![],
    })
}

/// Seven passive parameters from six trials, thesis seeds, intervals.
pub fn fit_step(cx: &mut Ctx) -> Result<Outcome> {
    let specs: Vec<TrialSpec> = TRIALS
        .iter()
        .map(|e| load(cx, &format!("elbow_P2_{e}.csv"), e))
        .collect::<Result<_>>()?;
    let opts = FitOptions {
        subject: Some("P2".into()),
        seeds: Seeds::Thesis,
        ..FitOptions::default()
    };
    let pb = Problem::new(&cx.session, &specs, &opts)?;
    let res = pb.fit(&opts)?;
    plot_fit(&cx.out.join("plots/fit.svg"), &pb, &res.x)?;
    // Thesis Fig 5.12: the MAE over k_m1 and k_m2, others at the fit.
    let mae_opts = FitOptions {
        objective: Objective::Mae,
        ..opts.clone()
    };
    let pb_mae = Problem::new(&cx.session, &specs, &mae_opts)?;
    plot_surface(
        &cx.out.join("plots/error_surface.svg"),
        &pb_mae,
        &res,
        &["k_m1".to_string(), "k_m2".to_string()],
    )?;
    let mut s = Section::new("Fit");
    s.text(format!(
        "`msk fit models/elbow.msk --subject P2 --seeds thesis --data models/data/elbow_P2_exp2.csv@exp2 ...` on the six \
         bundled trials (exp2 and exp3 with 0, 1 and 2 kg; simulated from P2's Table 5.3 values with 2 mrad noise). \
         Bounded Levenberg-Marquardt from the thesis's three seeds (the model's values, the declared guesses, zeros), \
         then restarts until the objective is stable to 3 significant figures: {} simulations, {:.2} s.",
        res.evaluations, res.seconds
    ));
    let rows = res
        .params
        .iter()
        .map(|p| {
            let truth = TRUTH.iter().find(|t| t.0 == p.name).map(|t| t.1);
            vec![
                p.name.clone(),
                fmt_sig(p.value),
                format!("[{}, {}]", fmt_sig(p.ci95[0]), fmt_sig(p.ci95[1])),
                truth.map(fmt_sig).unwrap_or_default(),
                crate::units::si_name(p.unit.dim),
                if p.identifiable { "yes" } else { "no" }.into(),
            ]
        })
        .collect();
    s.table(
        [
            "parameter",
            "fitted",
            "95 % interval",
            "truth",
            "unit",
            "pinned down",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    );
    s.text(format!(
        "RMSE {:.3e} rad, MAE {:.3e} rad over {} samples (effective sample size {:.0}); per trial: {}.",
        res.rmse,
        res.mae,
        res.n,
        res.n_eff,
        res.trials
            .iter()
            .map(|t| format!("{} {:.2e}", t.label, t.rmse))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let loose: Vec<&str> = res
        .params
        .iter()
        .filter(|p| !p.identifiable)
        .map(|p| p.name.as_str())
        .collect();
    s.text(if loose.is_empty() {
        "Practical identifiability: every parameter is pinned down by the six trials.".to_string()
    } else {
        format!(
            "Practical identifiability: the data do not pin down {} (a 95 % interval wider than a tenth of its range or, for a magnitude bounded below by zero, than its value; or a near-singular direction of J^T J).",
            loose.join(", ")
        )
    });
    if !cx.structural.is_empty() {
        // The identifiability step ran first: its verdicts beside these.
        let practical: Vec<(String, String)> = res
            .params
            .iter()
            .map(|p| {
                let v = if p.identifiable {
                    "pinned down"
                } else {
                    "loose"
                };
                (p.name.clone(), v.to_string())
            })
            .collect();
        s.text("Structural and practical identifiability side by side:");
        s.blocks
            .push(super::demo_ident::side_by_side(&cx.structural, &practical));
    }
    s.figure(
        "plots/fit.svg",
        "Measured and simulated elbow angle and the residual, per trial",
    );
    s.figure(
        "plots/error_surface.svg",
        "Error surface (MAE) over k_m1 and k_m2, the other parameters at the fit (thesis Fig 5.12); the cross marks the fit",
    );
    let summary = format!(
        "7 parameters from 6 trials, RMSE {:.2e} rad, {} not pinned down ({:.2} s)",
        res.rmse,
        loose.len(),
        res.seconds
    );
    Ok(Outcome {
        section: s,
        summary,
        error: None,
    })
}

/// Residual -> missing effect -> augmented model -> refit.
pub fn diagnose_step(cx: &mut Ctx) -> Result<Outcome> {
    let spec = load(cx, "elbow_P2_exp3_dry_friction.csv", "exp3")?;
    let opts = DiagnoseOptions {
        fit: FitOptions {
            subject: Some("P2".into()),
            ..FitOptions::default()
        },
        ..DiagnoseOptions::default()
    };
    let d = diagnose(&cx.session, &[spec], &opts)?;
    let aug = cx.out.join("elbow_augmented.msk");
    crate::outfile::write(&aug, &d.augmented)?;
    let mut s = Section::new("Diagnose");
    s.text(
        "`msk diagnose models/elbow.msk --subject P2 --data models/data/elbow_P2_exp3_dry_friction.csv@exp3 -o elbow_augmented.msk`: \
         the bundled exp3 trial was simulated with 0.08 N m of dry friction at the elbow, which the declared model lacks.",
    );
    s.text(format!(
        "Chosen: {}. Error before: RMSE {:.3e} rad, MAE {:.3e} rad; after: RMSE {:.3e} rad, MAE {:.3e} rad (noise floor {:.2e} rad).",
        if d.effects.is_empty() {
            "nothing".to_string()
        } else {
            d.effects.join(" + ")
        },
        d.before.rmse,
        d.before.mae,
        d.after.rmse,
        d.after.mae,
        d.noise_floor
    ));
    let rows = d
        .candidates
        .iter()
        .map(|c| {
            vec![
                c.stage.to_string(),
                c.effect.clone(),
                c.target.clone(),
                format!("{:.1}", c.dbic),
                format!("{:.3e}", c.rmse),
                if c.chosen { "chosen" } else { "" }.to_string(),
                c.note.clone().unwrap_or_default(),
            ]
        })
        .collect();
    s.table(
        ["stage", "effect", "on", "dBIC", "RMSE (rad)", "", "note"]
            .map(String::from)
            .to_vec(),
        rows,
    );
    let added: Vec<&str> = {
        let before: Vec<&str> = cx.session.source().text.lines().collect();
        d.augmented
            .lines()
            .filter(|l| !before.contains(l))
            .collect()
    };
    s.text("Lines the augmented model adds (written to `elbow_augmented.msk`, which `msk check` accepts):");
    s.code(added.join("\n"));
    s.text(format!(
        "Every refit is a global search: the adopted model's best objective was reached by {} of its {} starts \
         (earlier estimates, the thesis seeds, a space-filling design through the bounds).",
        d.fit.reproduced,
        d.fit.starts.len()
    ));
    if let Some(mu) = d.fit.params.iter().find(|p| p.name.starts_with("mu_")) {
        let inside = mu.ci95[0] <= FRICTION_TRUTH && FRICTION_TRUTH <= mu.ci95[1];
        s.text(format!(
            "Fitted dry friction {} N m, 95 % [{}, {}]: the truth {} N m lies {} the interval.",
            fmt_sig(mu.value),
            fmt_sig(mu.ci95[0]),
            fmt_sig(mu.ci95[1]),
            FRICTION_TRUTH,
            if inside { "inside" } else { "OUTSIDE" }
        ));
    }
    // An independent check of the optimum: `msk fit` of the augmented
    // model from 16 spread starts.
    let check = FitOptions {
        seeds: Seeds::Spread(16),
        ..opts.fit.clone()
    };
    let src =
        crate::compile::session::Session::from_text("elbow_augmented.msk", d.augmented.clone())?;
    let spec = load(cx, "elbow_P2_exp3_dry_friction.csv", "exp3")?;
    let reference = Problem::new(&src, &[spec], &check)?.fit(&check)?;
    let gap = (d.after.rmse - reference.rmse) / reference.rmse;
    s.text(format!(
        "`msk fit elbow_augmented.msk --seeds 16` reaches RMSE {:.4e} rad; the diagnosis's after-RMSE is {:+.2} % from it{}.",
        reference.rmse,
        100.0 * gap,
        if gap.abs() <= 0.02 { " (within 2 %: the global optimum)" } else { " (MORE than 2 %: a local optimum)" }
    ));
    let summary = format!(
        "{}: RMSE {:.2e} -> {:.2e} rad",
        d.effect.as_deref().unwrap_or("no effect"),
        d.before.rmse,
        d.after.rmse
    );
    Ok(Outcome {
        section: s,
        summary,
        error: None,
    })
}
