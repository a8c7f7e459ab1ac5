//! Exact evaluation of a model's expression DAG at a point: known
//! parameters as exact rationals, estimated ones as symbols, so that every
//! node is a rational function of the estimated parameters. A node that is
//! not rational (sqrt of an expression in the estimated parameters) is an
//! error only where it is used: sqrt(x)^2 is x, and a product with an exact
//! zero is zero.

use super::poly::{Names, Q, RatFunc, q_to_f64, rational_from_f64};
use crate::ir::expr::{Dag, Func, Node, NodeId};
use num_bigint::BigInt;
use num_traits::{One, Signed, Zero};
use std::collections::{BTreeSet, HashMap};

pub(crate) type R<T> = std::result::Result<T, String>;

/// Exact evaluation of DAG nodes.
pub(crate) struct Exact<'a> {
    pub dag: &'a Dag,
    pub nv: usize,
    pub sym_of_param: &'a [Option<usize>],
    pub param_q: &'a [Q],
    pub param_names: &'a [String],
    pub nominal: Vec<f64>,
    pub states: Vec<Option<RatFunc>>,
    pub inputs: &'a [RatFunc],
    pub modes: &'a [bool],
    /// Each node's value, or why it has none (kept: an error matters only
    /// where it is used).
    pub memo: HashMap<NodeId, R<RatFunc>>,
    /// Transcendental constants evaluated to rationals (parameter-free).
    pub approximated: BTreeSet<String>,
    pub notes: BTreeSet<String>,
}

fn snap_trig(x: f64, f: Func) -> Option<i64> {
    // sin, cos, tan at a multiple of pi/2: the exact value.
    let k = x / std::f64::consts::FRAC_PI_2;
    let r = k.round();
    if (k - r).abs() > 1e-12 * (1.0 + k.abs()) || r.abs() > 1e9 {
        return None;
    }
    let k = (r as i64).rem_euclid(4);
    match f {
        Func::Sin => Some([0, 1, 0, -1][k as usize]),
        Func::Cos => Some([1, 0, -1, 0][k as usize]),
        Func::Tan if k % 2 == 0 => Some(0),
        _ => None,
    }
}

fn exact_sqrt(q: &Q) -> Option<Q> {
    if q.is_negative() {
        return None;
    }
    let n = q.numer().sqrt();
    let d = q.denom().sqrt();
    if &(&n * &n) == q.numer() && &(&d * &d) == q.denom() {
        Some(Q::new(n, d))
    } else {
        None
    }
}

impl Exact<'_> {
    fn c(&self, q: Q) -> RatFunc {
        RatFunc::constant(self.nv, q)
    }

    fn approx(&mut self, what: String, v: f64) -> R<RatFunc> {
        let q = rational_from_f64(v).ok_or_else(|| format!("{what} is not a finite number"))?;
        self.approximated.insert(what);
        Ok(self.c(q))
    }

    pub fn eval(&mut self, root: NodeId) -> R<RatFunc> {
        let mut stack = vec![root];
        let mut guard = 0usize;
        while let Some(&id) = stack.last() {
            guard += 1;
            if guard > 10_000_000 {
                return Err("expression too large to linearise".into());
            }
            if self.memo.contains_key(&id) {
                stack.pop();
                continue;
            }
            let node = self.dag.node(id);
            let needed: Vec<NodeId> = match node {
                Node::Select(s, a, b) => {
                    vec![if self.modes.get(s as usize).copied().unwrap_or(false) {
                        a
                    } else {
                        b
                    }]
                }
                _ => node.children().collect(),
            };
            let missing: Vec<NodeId> = needed
                .iter()
                .copied()
                .filter(|c| !self.memo.contains_key(c))
                .collect();
            if !missing.is_empty() {
                stack.extend(missing);
                continue;
            }
            let v = self.node_value(node);
            self.memo.insert(id, v);
            stack.pop();
        }
        self.memo
            .get(&root)
            .cloned()
            .unwrap_or_else(|| Err("internal: unevaluated node".to_string()))
    }

    /// x when `id` is sqrt(x) (for sqrt(x)^2 = x).
    fn sqrt_arg(&self, id: NodeId) -> Option<RatFunc> {
        match self.dag.node(id) {
            Node::Func(Func::Sqrt, x) => self.memo.get(&x).cloned()?.ok(),
            _ => None,
        }
    }

    /// A product: exact zero times anything is zero, sqrt(x) sqrt(x) is x.
    fn product(&self, a: NodeId, b: NodeId) -> R<RatFunc> {
        let (va, vb) = (&self.memo[&a], &self.memo[&b]);
        if matches!(va, Ok(v) if v.is_zero()) || matches!(vb, Ok(v) if v.is_zero()) {
            return Ok(RatFunc::zero(self.nv));
        }
        if a == b
            && let Some(x) = self.sqrt_arg(a)
        {
            return Ok(x);
        }
        Ok(va.clone()?.mul(&vb.clone()?))
    }

    /// An integer power; an even power of sqrt(x) is a power of x.
    fn power(&self, a: NodeId, k: i32) -> R<RatFunc> {
        if k % 2 == 0
            && let Some(x) = self.sqrt_arg(a)
        {
            return x
                .powi(k / 2)
                .ok_or_else(|| "division by zero at the operating point".to_string());
        }
        self.memo[&a]
            .clone()?
            .powi(k)
            .ok_or_else(|| "division by zero at the operating point".to_string())
    }

    fn nominal_f64(&self, r: &RatFunc) -> f64 {
        r.eval_f64(&self.nominal)
    }

    fn describe(&self, r: &RatFunc) -> String {
        let mut all = vec![String::new(); self.nv];
        for (i, s) in self.sym_of_param.iter().enumerate() {
            if let Some(j) = s {
                all[*j] = self.param_names[i].clone();
            }
        }
        if let Some(last) = all.last_mut() {
            *last = "s".into();
        }
        r.fmt(&Names(&all))
    }

    fn node_value(&mut self, node: Node) -> R<RatFunc> {
        let g = |this: &Self, id: NodeId| -> R<RatFunc> { this.memo[&id].clone() };
        Ok(match node {
            Node::Const(bits) => {
                let v = f64::from_bits(bits);
                let q = rational_from_f64(v).ok_or("a constant is not finite")?;
                self.c(q)
            }
            Node::Param(i) => {
                let i = i as usize;
                match self.sym_of_param.get(i).copied().flatten() {
                    Some(k) => RatFunc::var(self.nv, k),
                    None => self.c(self.param_q.get(i).cloned().ok_or("missing parameter")?),
                }
            }
            Node::State(i) => self
                .states
                .get(i as usize)
                .cloned()
                .flatten()
                .ok_or("a start value refers to a state not yet known")?,
            Node::Input(i) => self
                .inputs
                .get(i as usize)
                .cloned()
                .ok_or("missing input")?,
            Node::Time => RatFunc::zero(self.nv),
            Node::Add(a, b) => g(self, a)?.add(&g(self, b)?),
            Node::Sub(a, b) => g(self, a)?.sub(&g(self, b)?),
            Node::Mul(a, b) => self.product(a, b)?,
            Node::Div(a, b) => {
                let num = g(self, a)?;
                if num.is_zero() {
                    return Ok(num);
                }
                num.div(&g(self, b)?)
                    .ok_or("division by zero at the operating point")?
            }
            Node::Neg(a) => g(self, a)?.neg(),
            Node::Powi(a, k) => self.power(a, k)?,
            Node::Pow(a, b) => {
                let (x, y) = (g(self, a)?, g(self, b)?);
                match (x.as_constant(), y.as_constant()) {
                    (_, Some(e)) if e.is_integer() && e.abs() <= Q::from_integer(64.into()) => {
                        let k: i32 = e.to_integer().try_into().unwrap_or(0);
                        x.powi(k).ok_or("division by zero at the operating point")?
                    }
                    (Some(xv), Some(yv)) => {
                        let (xf, yf) = (q_to_f64(&xv), q_to_f64(&yv));
                        self.approx(format!("{xf}^{yf}"), xf.powf(yf))?
                    }
                    _ => {
                        return Err(format!(
                            "a power with an exponent in the estimated parameters ({}) is not rational",
                            self.describe(&y)
                        ));
                    }
                }
            }
            Node::Func(f, a) => self.func(f, g(self, a)?)?,
            Node::Atan2(a, b) => {
                let (y, x) = (g(self, a)?, g(self, b)?);
                match (y.as_constant(), x.as_constant()) {
                    (Some(yv), Some(xv)) => {
                        if yv.is_zero() && xv.is_positive() {
                            RatFunc::zero(self.nv)
                        } else {
                            let (yf, xf) = (q_to_f64(&yv), q_to_f64(&xv));
                            self.approx(format!("atan2({yf}, {xf})"), yf.atan2(xf))?
                        }
                    }
                    _ => {
                        return Err(
                            "atan2 of an expression in the estimated parameters is not rational"
                                .into(),
                        );
                    }
                }
            }
            Node::Select(s, a, b) => {
                if self.modes.get(s as usize).copied().unwrap_or(false) {
                    g(self, a)?
                } else {
                    g(self, b)?
                }
            }
        })
    }

    fn func(&mut self, f: Func, a: RatFunc) -> R<RatFunc> {
        if let Some(q) = a.as_constant() {
            let x = q_to_f64(&q);
            let exact = |v: i64| Some(Q::from_integer(BigInt::from(v)));
            let known: Option<Q> = match f {
                Func::Abs => Some(q.abs()),
                Func::Sign => exact(if q.is_positive() {
                    1
                } else if q.is_negative() {
                    -1
                } else {
                    0
                }),
                Func::Sin | Func::Cos | Func::Tan => snap_trig(x, f).and_then(exact),
                Func::Sqrt => exact_sqrt(&q),
                Func::Exp if q.is_zero() => exact(1),
                Func::Ln if q.is_one() => exact(0),
                Func::Asin | Func::Atan if q.is_zero() => exact(0),
                Func::Acos if q.is_one() => exact(0),
                _ => None,
            };
            if let Some(v) = known {
                return Ok(self.c(v));
            }
            let v = f.apply(x);
            return self.approx(format!("{}({})", f.name(), super::poly::fmt_sig(x)), v);
        }
        match f {
            Func::Abs | Func::Sign => {
                let v = self.nominal_f64(&a);
                let sign = if v < 0.0 { -1 } else { 1 };
                self.notes.insert(format!(
                    "{}({}) taken with the sign {} it has at the nominal parameter values",
                    f.name(),
                    self.describe(&a),
                    if sign > 0 { "+" } else { "-" }
                ));
                let s = Q::from_integer(BigInt::from(sign));
                Ok(if f == Func::Abs {
                    a.scale(&s)
                } else {
                    self.c(s)
                })
            }
            _ => Err(format!(
                "{}({}) at the operating point is not a rational function of the estimated parameters; \
                 make those parameters known or linearise elsewhere",
                f.name(),
                self.describe(&a)
            )),
        }
    }
}
