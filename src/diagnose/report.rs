//! The diagnosis as text and as the JSON of `msk diagnose --json`
//! (docs/design.md: fields are added, never removed or renamed).

use super::Diagnosis;
use serde_json::{Value, json};

fn num(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

impl Diagnosis {
    /// JSON of `msk diagnose --json` (design.md).
    pub fn to_json(&self) -> Value {
        let fitj = self.fit.to_json();
        let f = &self.features;
        json!({
            "effect": self.effect,
            "effects": self.effects,
            "parameters": fitj["parameters"],
            "before": {"rmse": self.before.rmse, "mae": self.before.mae},
            "after": {"rmse": self.after.rmse, "mae": self.after.mae},
            "candidates": self.candidates.iter().map(|c| json!({
                "effect": c.effect, "target": c.target, "stage": c.stage,
                "bic": num(c.bic), "bic_before": num(c.bic_before), "dbic": num(c.dbic),
                "rmse": num(c.rmse), "mae": num(c.mae),
                "holdout_rmse": c.holdout_rmse, "chosen": c.chosen,
                "starts": c.starts, "starts_reproducing_best": c.reproduced, "global_search": c.global,
                "parameters": c.params.iter().map(|(n, v, ci)| json!({"name": n, "value": v, "ci95": [num(ci[0]), num(ci[1])]})).collect::<Vec<_>>(),
                "description": c.description, "note": c.note,
            })).collect::<Vec<_>>(),
            "equivalent": self.equivalent,
            "equivalence_note": self.equivalence_note,
            "equivalences": self.equivalences.iter().map(|e| json!({
                "chosen": e.chosen, "equivalent": e.equivalent, "reason": e.reason,
            })).collect::<Vec<_>>(),
            "dropped": self.dropped,
            "starts": self.fit.starts.len(),
            "starts_reproducing_best": self.fit.reproduced,
            "warnings": self.fit.warnings,
            "noise_floor": self.noise_floor,
            "library_exhausted": self.exhausted,
            "features": {
                "mean": f.mean, "trend": f.trend, "lag1_autocorrelation": f.lag1,
                "ljung_box": f.ljung_box, "ljung_box_p": f.ljung_box_p,
                "corr_angle": f.corr_angle, "corr_velocity": f.corr_velocity,
                "corr_sign_velocity": f.corr_sign_velocity,
                "corr_velocity_abs_velocity": f.corr_velocity_abs_velocity,
                "envelope": f.envelope.as_ref().map(|(s, r)| json!({"shape": s, "r2_linear": r[0], "r2_exponential": r[1], "r2_hyperbolic": r[2]})),
                "frequency_drift_hz_per_rad": f.frequency_drift,
            },
            "notes": self.notes,
            "seconds": self.seconds,
        })
    }

    /// The headline: what was adopted, and whether the library is
    /// exhausted (never "nothing explains the residual" when it stays
    /// above the noise).
    fn headline(&self) -> String {
        let ratio = self.after.rmse / self.noise_floor.max(1e-300);
        let exhausted = format!(
            "the library is exhausted: the residual stays {ratio:.1} times the noise floor"
        );
        match (&self.effect, self.exhausted) {
            (Some(_), false) => format!("effect: {}", self.effects.join(" + ")),
            (Some(_), true) => format!("effect: {} ({exhausted})", self.effects.join(" + ")),
            (None, true) => format!("effect: none adopted ({exhausted})"),
            (None, false) => {
                "effect: none (nothing explains the residual better than noise)".into()
            }
        }
    }

    pub fn text(&self) -> String {
        let mut s = format!("{}\n", self.headline());
        let u = self.fit.residual_unit();
        s.push_str(&format!(
            "before: RMSE {:.4e} {u}  MAE {:.4e} {u}\nafter:  RMSE {:.4e} {u}  MAE {:.4e} {u}\nnoise floor {:.3e} {u}\n",
            self.before.rmse, self.before.mae, self.after.rmse, self.after.mae, self.noise_floor
        ));
        for e in &self.equivalences {
            s.push_str(&format!(
                "equivalent: {} and {} (the data cannot tell them apart: {})\n",
                e.chosen, e.equivalent, e.reason
            ));
        }
        if self.equivalences.is_empty() && self.effect.is_some() {
            s.push_str(
                "equivalent: none (no other candidate fits as well with evidence as strong)\n",
            );
        }
        let ratio = self.after.rmse / self.noise_floor.max(1e-300);
        s.push_str(&if self.exhausted {
            format!("library: exhausted (the residual stays {ratio:.1} times the noise floor and is not white)\n")
        } else {
            format!("library: not exhausted (the residual is {ratio:.2} times the noise floor, or white)\n")
        });
        s.push_str(&format!(
            "global search: {} starts, {} reached the best objective\n",
            self.fit.starts.len(),
            self.fit.reproduced
        ));
        s.push_str("candidates (dBIC against the model before each stage, judged with the candidate's noise; starts reaching the best / run):\n");
        for c in &self.candidates {
            s.push_str(&format!(
                "  [{}] {:<22} {:<10} dBIC {:>10.1}  RMSE {:.4e} {u}  starts {}/{}{}{}\n",
                c.stage,
                c.effect,
                c.target,
                c.dbic,
                c.rmse,
                c.reproduced,
                c.starts,
                if c.chosen { "  CHOSEN" } else { "" },
                c.note
                    .as_ref()
                    .map(|n| format!("  ({n})"))
                    .unwrap_or_default()
            ));
        }
        s.push_str(&self.fit.text());
        for n in &self.notes {
            s.push_str(&format!("note: {n}\n"));
        }
        s
    }
}
