//! The demo's identifiability step: structural verdicts (`msk ident`) for
//! the thesis protocol, one experiment, two, and all of them.
//!
//! The structural verdicts are left in `Ctx::structural`, for the fit step
//! (which runs after this one) to show beside its practical ones with
//! [`side_by_side`].

use super::demo::{Ctx, Outcome};
use crate::diag::Result;
use crate::ident::{self, Options, Report};
use crate::report::{Block, Section};
use std::time::Instant;

/// The subject of the analyses (as for the ODE and the simulations).
const SUBJECT: &str = "P2";

/// The protocols analysed: a label, the experiments, a report file name.
const PROTOCOLS: [(&str, &[&str], &str); 3] = [
    ("exp3", &["exp3"], "ident-exp3"),
    ("exp2 + exp3", &["exp2", "exp3"], "ident-exp2-exp3"),
    (
        "protocol (9 trials)",
        &[
            "exp1", "exp1_1kg", "exp1_2kg", "exp2", "exp2_1kg", "exp2_2kg", "exp3", "exp3_1kg",
            "exp3_2kg",
        ],
        "ident-protocol",
    ),
];

fn cell(r: &Report, a: &ident::verdict::Analysis, name: &str) -> String {
    let _ = r;
    a.params
        .iter()
        .find(|p| p.name == name)
        .map(|p| {
            let mut s = p.verdict.as_str().to_string();
            if let Some(k) = p.solutions {
                s.push_str(&format!(" ({k})"));
            }
            s
        })
        .unwrap_or_default()
}

/// A table of structural verdicts beside practical ones (for the fit step).
pub fn side_by_side(structural: &[(String, String)], practical: &[(String, String)]) -> Block {
    let rows = structural
        .iter()
        .map(|(name, s)| {
            let p = practical
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| v.clone())
                .unwrap_or_else(|| "-".into());
            vec![format!("`{name}`"), s.clone(), p]
        })
        .collect();
    Block::Table {
        header: vec![
            "parameter".into(),
            "structural (msk ident)".into(),
            "practical (msk fit)".into(),
        ],
        rows,
    }
}

pub fn ident_step(cx: &mut Ctx) -> Result<Outcome> {
    let mut sec = Section::new("Identifiability");
    sec.text(format!(
        "`msk ident models/elbow.msk --subject {SUBJECT} --experiment ...`: can the thesis protocol identify the seven \
         passive parameters before anyone is measured? Each free-fall trial is linearised exactly at the forearm's rest \
         angle (the equilibrium at the subject's tabulated values, read to 0.01 deg), the release from the start angle is \
         an initial condition about it, and the coefficients of the normalised Laplace-domain responses of every trial \
         are stacked (thesis 4.2.4; docs/physics.md section 5)."
    ));
    let mut reports: Vec<(String, Report, f64, String)> = Vec::new();
    for (label, exps, file) in PROTOCOLS {
        let opts = Options {
            subject: Some(SUBJECT.into()),
            experiments: exps.iter().map(|s| s.to_string()).collect(),
            ..Options::default()
        };
        let t0 = Instant::now();
        let r = ident::analyse(&cx.session, &opts)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        crate::report::write_file(&cx.out.join(format!("{file}.md")), &r.markdown())?;
        let json = serde_json::to_string_pretty(&r.json())
            .map_err(|e| crate::diag::Error::msg(format!("JSON: {e}")))?;
        crate::report::write_file(&cx.out.join(format!("{file}.json")), &json)?;
        reports.push((label.to_string(), r, ms, file.to_string()));
    }
    let names: Vec<String> = reports[0].1.params.iter().map(|p| p.name.clone()).collect();
    let mut header = vec!["parameter".to_string()];
    for (label, ..) in &reports {
        header.push(label.clone());
    }
    header.push("protocol + static balance".into());
    let last = &reports[reports.len() - 1].1;
    let rows: Vec<Vec<String>> = names
        .iter()
        .map(|n| {
            let mut row = vec![format!("`{n}`")];
            for (_, r, ..) in &reports {
                row.push(cell(r, &r.verdicts, n));
            }
            row.push(
                last.with_static
                    .as_ref()
                    .map(|a| cell(last, a, n))
                    .unwrap_or_else(|| "-".into()),
            );
            row
        })
        .collect();
    sec.table(header, rows);
    let mut items = Vec::new();
    for (label, r, ms, file) in &reports {
        let combos: Vec<String> = r
            .verdicts
            .combinations
            .iter()
            .map(|c| format!("`{}`", c.expr))
            .collect();
        let absent: Vec<String> = r
            .verdicts
            .params
            .iter()
            .filter(|p| p.absent)
            .map(|p| format!("`{}`", p.name))
            .collect();
        let mut s = format!(
            "{label}: rank {} of {} ({:.1} ms; `{file}.md`, `{file}.json`)",
            r.verdicts.rank,
            r.verdicts.params.len(),
            ms
        );
        if !combos.is_empty() {
            s.push_str(&format!(
                "; identifiable combinations {}",
                combos.join(", ")
            ));
        }
        if !absent.is_empty() {
            s.push_str(&format!(
                "; {} enter(s) no linearisation (no trial rests inside the joint limit with it)",
                absent.join(", ")
            ));
        }
        items.push(s);
    }
    sec.list(items);
    // One response as the thesis prints it.
    let exp3 = &reports[0].1;
    if let Some(e) = exp3.experiments.first()
        && let Some(t) = e.tfs.first()
    {
        let mut code = String::new();
        code.push_str(&format!(
            "exp3, rest at theta = {:.2} deg, released from {:.0} deg:\n",
            e.op.states_f64[0].to_degrees(),
            e.op.start_f64[0].to_degrees()
        ));
        for (name, _, c) in t.named_coefficients() {
            code.push_str(&format!("  {name:<8} = {}\n", exp3.fmt(&c)));
        }
        sec.text(
            "The response of one trial, theta(s) = (beta_1 s + beta_2) / (s^2 + alpha_1 s + alpha_2), with its \
             coefficients as functions of the parameters (thesis Eqn 4.48 form; known values shown to 6 digits):",
        );
        sec.code(code);
    }
    sec.text(
        "Structural identifiability assumes perfect data of the linearised trials; a nonlinear fit of large swings \
         (the triceps goes slack, the limits engage) can separate more, and noise can separate less: the practical \
         verdicts of `msk fit` belong beside these.",
    );
    cx.structural = names
        .iter()
        .map(|n| (n.clone(), cell(last, &last.verdicts, n)))
        .collect();
    let count = |r: &Report| {
        r.verdicts
            .params
            .iter()
            .filter(|p| p.verdict == ident::verdict::Verdict::Global)
            .count()
    };
    let summary = reports
        .iter()
        .map(|(label, r, ms, _)| {
            format!(
                "{label}: {}/{} global ({ms:.0} ms)",
                count(r),
                r.verdicts.params.len()
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    Ok(Outcome {
        section: sec,
        summary,
        error: None,
    })
}
