//! Linear state-space models written by hand (rational expressions in the
//! parameters), analysed by the same engine as a compiled model: the
//! thesis's chapter 4 examples, which no `.msk` model expresses. Only the
//! tests use it.

use super::linearise::{Linear, OpKind, Operating, Symbols};
use super::poly::{RatFunc, parse_ratfunc};
use super::{Experiment, ParamInfo, Report, finish, tf};
use crate::diag::{Error, Result};

/// A linear state-space model written by hand: entries are rational
/// expressions in the parameters (`-k_p/m`, `p2*p3`), analysed by the same
/// engine as a compiled model.
#[derive(Clone, Debug, Default)]
pub struct LinearSystem {
    pub name: String,
    /// (name, lower bound, upper bound).
    pub params: Vec<(String, f64, f64)>,
    pub states: Vec<String>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    pub a: Vec<Vec<String>>,
    pub b: Vec<Vec<String>>,
    pub c: Vec<Vec<String>>,
    /// Empty: zero.
    pub d: Vec<Vec<String>>,
    /// A start deviation (an initial-condition response), if any.
    pub x0: Option<Vec<String>>,
}

/// Analyses a hand-written linear system.
pub fn analyse_linear(sys: &LinearSystem, seed: u64) -> Result<Report> {
    let syms = Symbols {
        names: sys.params.iter().map(|p| p.0.clone()).collect(),
        lower: sys.params.iter().map(|p| p.1).collect(),
        upper: sys.params.iter().map(|p| p.2).collect(),
        nominal: sys.params.iter().map(|_| 1.0).collect(),
    };
    let names = syms.all_names();
    let nv = syms.nv();
    let parse = |t: &str| -> Result<RatFunc> {
        parse_ratfunc(t, &names).map_err(|e| Error::msg(format!("ident: {}: {e}", sys.name)))
    };
    let grid =
        |m: &[Vec<String>], rows: usize, cols: usize, what: &str| -> Result<Vec<Vec<RatFunc>>> {
            if m.is_empty() {
                return Ok(vec![vec![RatFunc::zero(nv); cols]; rows]);
            }
            if m.len() != rows || m.iter().any(|r| r.len() != cols) {
                return Err(Error::msg(format!(
                    "ident: {}: {what} must be {rows} x {cols}",
                    sys.name
                )));
            }
            m.iter()
                .map(|r| r.iter().map(|t| parse(t)).collect())
                .collect()
        };
    let (n, ni, no) = (sys.states.len(), sys.inputs.len(), sys.outputs.len());
    let lin = Linear {
        state_names: sys.states.clone(),
        input_names: sys.inputs.clone(),
        output_names: sys.outputs.clone(),
        a: grid(&sys.a, n, n, "A")?,
        b: grid(&sys.b, n, ni, "B")?,
        c: grid(&sys.c, no, n, "C")?,
        d: grid(&sys.d, no, ni, "D")?,
        x0: match &sys.x0 {
            Some(v) => Some(v.iter().map(|t| parse(t)).collect::<Result<_>>()?),
            None => None,
        },
        e: None,
        delays: vec![None; no],
        side: None,
    };
    let tfs = tf::transfer_functions(&lin, nv, syms.s());
    let op = Operating {
        kind: OpKind::Given,
        states: vec![RatFunc::zero(nv); n],
        states_f64: vec![0.0; n],
        start_f64: vec![0.0; n],
        switches: Vec::new(),
        static_eqs: Vec::new(),
        static_readings: Vec::new(),
        notes: Vec::new(),
        approximated: Default::default(),
        rest_given: false,
    };
    let params = sys
        .params
        .iter()
        .map(|(name, lo, hi)| ParamInfo {
            name: name.clone(),
            unit: String::new(),
            scale: 1.0,
            lower: *lo,
            upper: *hi,
            nominal: f64::NAN,
            made_unknown: false,
        })
        .collect();
    let exp = Experiment {
        name: sys.name.clone(),
        op,
        lin,
        tfs,
        state_units: vec![(1.0, String::new()); n],
        notes: Vec::new(),
    };
    finish(
        sys.name.clone(),
        "a linear system given directly".into(),
        None,
        params,
        syms,
        vec![exp],
        seed,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::poly::Names;
    use crate::ident::verdict::Verdict;

    fn verdicts(r: &Report) -> Vec<(String, &'static str)> {
        r.verdicts
            .params
            .iter()
            .map(|p| (p.name.clone(), p.verdict.as_str()))
            .collect()
    }

    #[test]
    fn thesis_first_order_example() {
        // Thesis Eqns 4.33-4.37: x' = p1 x + p2 u, x(0) = 0, y = p3 x, so
        // y = p2 p3 e^(p1 t): p1 unique, p2 and p3 only as their product.
        let sys = LinearSystem {
            name: "first_order".into(),
            params: ["p1", "p2", "p3"]
                .iter()
                .map(|p| (p.to_string(), f64::NEG_INFINITY, f64::INFINITY))
                .collect(),
            states: vec!["x".into()],
            inputs: vec!["u".into()],
            outputs: vec!["y".into()],
            a: vec![vec!["p1".into()]],
            b: vec![vec!["p2".into()]],
            c: vec![vec!["p3".into()]],
            ..LinearSystem::default()
        };
        let r = analyse_linear(&sys, crate::ident::DEFAULT_SEED).expect("analysis");
        let names = r.names();
        let coefficients: Vec<String> = r.experiments[0].tfs[0]
            .named_coefficients()
            .iter()
            .map(|(n, _, c)| format!("{n} = {}", c.fmt(&Names(&names))))
            .collect();
        assert_eq!(coefficients, vec!["beta_1 = p2*p3", "alpha_1 = -p1"]);
        assert_eq!(
            verdicts(&r),
            vec![
                ("p1".to_string(), "global"),
                ("p2".to_string(), "unidentifiable"),
                ("p3".to_string(), "unidentifiable")
            ]
        );
        let c = &r.verdicts.combinations;
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].expr, "p2*p3");
        assert_eq!(c[0].global, Some(true));
        // Knowing p2 makes p3 global.
        let k = r
            .verdicts
            .if_known
            .iter()
            .find(|k| k.parameters == ["p2"])
            .expect("p2 listed");
        assert_eq!(k.then, Verdict::Global);
        // The report says so in words.
        let text = r.text();
        assert!(text.contains("p2*p3 (global)"), "{text}");
        assert!(text.contains("p2 -> the rest global"), "{text}");
    }

    #[test]
    fn square_is_local_and_its_sign_bound_makes_it_unique() {
        // Thesis Eqn 4.39: y = p4^2 u, p4 >= 0.
        let sys = LinearSystem {
            name: "square".into(),
            params: vec![("p4".into(), 0.0, f64::INFINITY)],
            inputs: vec!["u".into()],
            outputs: vec!["y".into()],
            d: vec![vec!["p4^2".into()]],
            ..LinearSystem::default()
        };
        let r = analyse_linear(&sys, 5).expect("analysis");
        let p = &r.verdicts.params[0];
        assert_eq!(p.verdict, Verdict::Local);
        assert_eq!(p.solutions, Some(2));
        assert!(p.unique_within_bounds);
        assert!(
            r.text()
                .contains("local (2 solutions), unique within its bounds")
        );
        let free = LinearSystem {
            params: vec![("p4".into(), f64::NEG_INFINITY, f64::INFINITY)],
            ..sys
        };
        let r = analyse_linear(&free, 5).expect("analysis");
        assert!(!r.verdicts.params[0].unique_within_bounds);
        assert_eq!(r.verdicts.params[0].within_bounds, Some(2));
    }

    #[test]
    fn a_matrix_of_the_wrong_shape_is_refused() {
        let sys = LinearSystem {
            name: "bad".into(),
            params: vec![("p".into(), f64::NEG_INFINITY, f64::INFINITY)],
            states: vec!["x".into()],
            inputs: vec!["u".into()],
            outputs: vec!["y".into()],
            a: vec![vec!["p".into(), "p".into()]],
            b: vec![vec!["1".into()]],
            c: vec![vec!["1".into()]],
            ..LinearSystem::default()
        };
        let Err(e) = analyse_linear(&sys, 5) else {
            panic!("a 1 x 2 A was accepted")
        };
        let e = e.to_string();
        assert!(e.contains("A must be 1 x 1"), "{e}");
    }
}
