//! Verdicts from a coefficient map c(p) (the normalised transfer-function
//! coefficients, possibly of several experiments stacked) and optional
//! constraints g(p) = 0:
//!
//! - local identifiability from the generic rank of the Jacobian dc/dp,
//!   evaluated exactly modulo the prime 2^61 - 1 at seeded random points;
//! - global identifiability and the number of solutions by solving
//!   c(p) = c(p*) at the random point p* with a Groebner basis over the
//!   same prime field (the denominators saturated away), as SIAN does: a
//!   parameter is global when p_i - p_i* lies in the ideal, and has k
//!   solutions when its minimal polynomial modulo the ideal has k distinct
//!   roots;
//! - sign constraints from the bounds: for a local parameter the same
//!   system is solved over the rationals at a random point inside the
//!   bounds and the real roots of the minimal polynomial inside the bounds
//!   are counted (Sturm sequences);
//! - identifiable combinations from the symmetries (the null space of the
//!   Jacobian): constant null vectors are translations (identifiable
//!   linear forms), constant null vectors of dc/d(log p) are scalings
//!   (identifiable monomials such as p2*p3);
//! - which parameters, if measured, make the rest identifiable: the sets
//!   of as many unidentifiable parameters as the rank deficiency whose
//!   removal restores full rank, each checked for global identifiability.

use super::field::{Fp, Mat, P, Rng};
use super::groebner::{GPoly, groebner, is_unit, min_poly, normal_form};
use super::poly::{Names, Poly, Q, RatFunc, q_to_f64};
use num_traits::{One, Signed, Zero};
use serde::Serialize;

/// What is observed: named coefficients and constraints = 0, rational
/// functions over `names.len() + 1` variables (the last, s, unused).
#[derive(Clone, Debug)]
pub struct Problem {
    pub names: Vec<String>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub coeffs: Vec<(String, RatFunc)>,
    pub constraints: Vec<(String, RatFunc)>,
    /// Parameters to express combinations relative to, when they are in
    /// one (those declared known but estimated here, like a mass).
    pub reference: Vec<bool>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Global,
    Local,
    Unidentifiable,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Global => "global",
            Verdict::Local => "local",
            Verdict::Unidentifiable => "unidentifiable",
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct ParamResult {
    pub name: String,
    pub verdict: Verdict,
    /// For `local`: the number of (complex) solutions.
    pub solutions: Option<usize>,
    /// For `local`: how many of them are real and inside the bounds.
    pub within_bounds: Option<usize>,
    /// A `local` parameter that the bounds (signs) make unique.
    pub unique_within_bounds: bool,
    /// Enters no coefficient at all.
    pub absent: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct Combination {
    pub expr: String,
    pub parameters: Vec<String>,
    /// `linear`, `monomial` or `coefficient` (a transfer-function
    /// coefficient shown as it is, when the symmetry is neither).
    pub kind: String,
    /// Per parameter: the coefficient (linear) or the exponent (monomial).
    pub weights: Vec<f64>,
    /// Checked with the Groebner basis: unique given the data.
    pub global: Option<bool>,
}

#[derive(Clone, Debug, Serialize)]
pub struct IfKnown {
    pub parameters: Vec<String>,
    /// The verdict of every other parameter once these are known: at least
    /// local (the rank is full without them); `global` or `local` only when
    /// checked with a Groebner basis.
    pub then: Verdict,
    /// Whether `then` was checked (the Groebner basis completed within its
    /// limit); unchecked sets are locally identifiable, the count unknown.
    pub checked: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct Analysis {
    pub params: Vec<ParamResult>,
    pub rank: usize,
    pub combinations: Vec<Combination>,
    pub if_known: Vec<IfKnown>,
    /// Degree bound D of the Schwartz-Zippel estimate.
    pub degree_bound: u64,
    /// D / (2^61 - 1): the probability that the random point is special
    /// for the rank test.
    pub failure_probability: f64,
    pub notes: Vec<String>,
}

/// A polynomial mod P with its coefficients converted once.
#[derive(Clone, Debug)]
struct PP(Vec<(Vec<u32>, Fp)>);

impl PP {
    fn from(p: &Poly) -> Option<PP> {
        let mut t = Vec::with_capacity(p.terms().len());
        for (m, c) in p.terms() {
            t.push((m.clone(), Fp::from_q(c)?));
        }
        Some(PP(t))
    }
    fn eval(&self, x: &[Fp]) -> Fp {
        let mut acc = Fp(0);
        for (m, c) in &self.0 {
            let mut t = *c;
            for (v, &e) in m.iter().enumerate() {
                if e > 0 {
                    t = t.mul(&x[v].pow(u64::from(e)));
                }
            }
            acc = acc.add(&t);
        }
        acc
    }
}

struct Row {
    label: String,
    f: RatFunc,
    num: PP,
    den: PP,
    dnum: Vec<PP>,
    dden: Vec<PP>,
    dnum_q: Vec<Poly>,
    dden_q: Vec<Poly>,
    constraint: bool,
}

/// Pre-processed problem.
struct Prep {
    np: usize,
    rows: Vec<Row>,
    /// lcm of the denominators (for the saturation).
    lcm: Poly,
    /// For each constraint (row index): the variable it is solved for.
    solve_for: Vec<(usize, usize)>,
    notes: Vec<String>,
}

fn prep(pb: &Problem) -> Result<Prep, String> {
    let np = pb.names.len();
    let mut notes = Vec::new();
    let mut rows: Vec<Row> = Vec::new();
    let mut seen: Vec<RatFunc> = Vec::new();
    let mut add =
        |label: &str, f: &RatFunc, constraint: bool, rows: &mut Vec<Row>| -> Result<(), String> {
            if f.as_constant().is_some() && !constraint {
                return Ok(());
            }
            if !constraint && seen.contains(f) {
                return Ok(());
            }
            seen.push(f.clone());
            let bad = || format!("a coefficient of `{label}` vanishes modulo 2^61-1");
            let num = PP::from(&f.num).ok_or_else(bad)?;
            let den = PP::from(&f.den).ok_or_else(bad)?;
            let mut dnum = Vec::with_capacity(np);
            let mut dden = Vec::with_capacity(np);
            let mut dnum_q = Vec::with_capacity(np);
            let mut dden_q = Vec::with_capacity(np);
            for i in 0..np {
                let (a, b) = (f.num.deriv(i), f.den.deriv(i));
                dnum.push(PP::from(&a).ok_or_else(bad)?);
                dden.push(PP::from(&b).ok_or_else(bad)?);
                dnum_q.push(a);
                dden_q.push(b);
            }
            rows.push(Row {
                label: label.to_string(),
                f: f.clone(),
                num,
                den,
                dnum,
                dden,
                dnum_q,
                dden_q,
                constraint,
            });
            Ok(())
        };
    for (l, f) in &pb.coeffs {
        add(l, f, false, &mut rows)?;
    }
    // Constraints that can be solved for a variable of degree 1 in turn.
    let mut solve_for: Vec<(usize, usize)> = Vec::new();
    let mut taken: Vec<usize> = Vec::new();
    for (l, g) in &pb.constraints {
        // g = 0 where its denominator is not: its numerator is the equation.
        let g = &RatFunc::from_poly(g.num.clone());
        if g.is_zero() {
            continue;
        }
        if g.as_constant().is_some() {
            notes.push(format!(
                "{l} cannot hold for any parameter values: left out"
            ));
            continue;
        }
        let v =
            (0..np).find(|&v| !taken.contains(&v) && g.num.degree_in(v) == 1 && !g.den.uses_var(v));
        match v {
            Some(v) => {
                taken.push(v);
                add(l, g, true, &mut rows)?;
                solve_for.push((rows.len() - 1, v));
            }
            None => notes.push(format!("{l} is not linear in any parameter: left out")),
        }
    }
    let nv = np + 1;
    let mut lcm = Poly::one(nv);
    for r in &rows {
        if r.f.den.is_constant() {
            continue;
        }
        let g = super::poly::gcd(&lcm, &r.f.den);
        lcm = lcm
            .mul(&r.f.den)
            .div_exact(&g)
            .unwrap_or_else(|| lcm.mul(&r.f.den));
    }
    Ok(Prep {
        np,
        rows,
        lcm,
        solve_for,
        notes,
    })
}

/// Sets the constrained variables so that every constraint holds: by one
/// linear solve when the constraints are jointly linear in them (static
/// balances are linear in the stiffnesses), else one after the other.
fn solve_constraints<F: super::field::Field>(
    prep: &Prep,
    x: &mut [F],
    ev: &dyn Fn(&Poly, &[F]) -> Option<F>,
) -> bool {
    let k = prep.solve_for.len();
    if k == 0 {
        return true;
    }
    let vars: Vec<usize> = prep.solve_for.iter().map(|s| s.1).collect();
    let linear = prep.solve_for.iter().all(|&(r, _)| {
        prep.rows[r]
            .f
            .num
            .terms()
            .iter()
            .all(|(m, _)| vars.iter().map(|&v| m[v]).sum::<u32>() <= 1)
    });
    if linear {
        let mut x0 = x.to_vec();
        for &v in &vars {
            x0[v] = F::zero();
        }
        let mut m: Mat<F> = Mat::zeros(k, k + 1);
        for (i, &(r, _)) in prep.solve_for.iter().enumerate() {
            let num = &prep.rows[r].f.num;
            let Some(b) = ev(num, &x0) else { return false };
            for (j, &v) in vars.iter().enumerate() {
                let Some(a) = ev(&num.deriv(v), &x0) else {
                    return false;
                };
                m.set(i, j, a);
            }
            m.set(i, k, b.neg());
        }
        let order: Vec<usize> = (0..k).collect();
        let piv = m.rref_ordered(&order);
        if piv.len() < k {
            return false;
        }
        for (i, &c) in piv.iter().enumerate() {
            x[vars[c]] = m.get(i, k).clone();
        }
    } else {
        for &(r, v) in &prep.solve_for {
            let cs = prep.rows[r].f.num.coeffs_in(v);
            let (Some(b), Some(a)) = (ev(&cs[0], x), cs.get(1).and_then(|c| ev(c, x))) else {
                return false;
            };
            if a.is_zero() {
                return false;
            }
            x[v] = b.neg().mul(&a.inv());
        }
    }
    prep.solve_for
        .iter()
        .all(|&(r, _)| ev(&prep.rows[r].f.num, x).is_some_and(|v| v.is_zero()))
}

impl Prep {
    /// A random point mod P on the constraints, with no denominator zero.
    fn point(&self, rng: &mut Rng) -> Option<Vec<Fp>> {
        let ev = |p: &Poly, x: &[Fp]| -> Option<Fp> { Some(PP::from(p)?.eval(x)) };
        for _ in 0..20 {
            let mut x: Vec<Fp> = (0..=self.np).map(|_| rng.fp()).collect();
            x[self.np] = Fp(0);
            if !solve_constraints(self, &mut x, &ev) {
                continue;
            }
            if self.rows.iter().any(|r| r.den.eval(&x).is_zero()) {
                continue;
            }
            return Some(x);
        }
        None
    }

    fn jacobian(&self, x: &[Fp]) -> Mat<Fp> {
        let mut m = Mat::zeros(self.rows.len(), self.np);
        for (k, r) in self.rows.iter().enumerate() {
            let n = r.num.eval(x);
            let d = r.den.eval(x);
            let d2inv = d.mul(&d).inv();
            for i in 0..self.np {
                let v = r.dnum[i]
                    .eval(x)
                    .mul(&d)
                    .sub(&n.mul(&r.dden[i].eval(x)))
                    .mul(&d2inv);
                m.set(k, i, v);
            }
        }
        m
    }

    /// The polynomial system c(p) = c(x), g(p) = 0, t L(p) = 1 over Fp in
    /// np + 1 + extra variables.
    fn system(&self, x: &[Fp], extra: usize) -> Option<Vec<GPoly<Fp>>> {
        let nvars = self.np + 1 + extra;
        let map = |q: &Q| Fp::from_q(q);
        let mut eqs = Vec::new();
        for r in &self.rows {
            let num = GPoly::from_poly(&r.f.num, nvars, map)?;
            if r.constraint {
                eqs.push(num);
                continue;
            }
            let c = r.num.eval(x).mul(&r.den.eval(x).inv());
            let den = GPoly::from_poly(&r.f.den, nvars, map)?;
            eqs.push(num.add(&den.scale(&c.neg())));
        }
        if !self.lcm.is_constant() {
            let l = GPoly::from_poly(&self.lcm, nvars, map)?;
            let t = self.np;
            let tl = l.mul_var(t);
            eqs.push(tl.add(&GPoly::constant(nvars, Fp(1).neg())));
        }
        Some(eqs)
    }
}

const MAX_PAIRS: usize = 20_000;
const MAX_MIN_POLY: usize = 32;

pub(crate) fn uni_gcd<F: super::field::Field>(a: &[F], b: &[F]) -> Vec<F> {
    let trim = |v: &mut Vec<F>| {
        while v.last().is_some_and(|c| c.is_zero()) {
            v.pop();
        }
    };
    let mut a = a.to_vec();
    let mut b = b.to_vec();
    trim(&mut a);
    trim(&mut b);
    while !b.is_empty() {
        // a mod b
        let lb = b[b.len() - 1].inv();
        while a.len() >= b.len() && !a.is_empty() {
            let f = a[a.len() - 1].mul(&lb);
            let shift = a.len() - b.len();
            for (i, c) in b.iter().enumerate() {
                a[shift + i] = a[shift + i].sub(&f.mul(c));
            }
            trim(&mut a);
        }
        std::mem::swap(&mut a, &mut b);
    }
    a
}

fn uni_deriv<F: super::field::Field>(a: &[F]) -> Vec<F> {
    a.iter()
        .enumerate()
        .skip(1)
        .map(|(k, c)| c.mul(&F::from_i64(k as i64)))
        .collect()
}

/// Number of distinct roots (over the algebraic closure) of a univariate
/// polynomial.
fn distinct_roots<F: super::field::Field>(a: &[F]) -> usize {
    let g = uni_gcd(a, &uni_deriv(a));
    let deg = |v: &[F]| v.iter().rposition(|c| !c.is_zero()).unwrap_or(0);
    deg(a) - deg(&g)
}

/// Real roots of a squarefree-ed rational polynomial in [lo, hi] (Sturm).
fn real_roots_in(a: &[Q], lo: f64, hi: f64) -> usize {
    let g = uni_gcd(a, &uni_deriv(a));
    // Square-free part a / g.
    let sq = uni_div(a, &g);
    let mut seq: Vec<Vec<Q>> = vec![sq.clone(), uni_deriv(&sq)];
    loop {
        let (p, q) = (&seq[seq.len() - 2], &seq[seq.len() - 1]);
        if q.iter().all(|c| c.is_zero()) {
            seq.pop();
            break;
        }
        let r = uni_rem(p, q);
        if r.iter().all(|c| c.is_zero()) {
            break;
        }
        seq.push(r.iter().map(|c| -c).collect());
    }
    let sign_at = |p: &[Q], x: Option<&Q>, plus_inf: bool| -> i32 {
        let deg = p.iter().rposition(|c| !c.is_zero());
        let Some(deg) = deg else { return 0 };
        match x {
            Some(x) => {
                let mut acc = Q::zero();
                for c in p[..=deg].iter().rev() {
                    acc = acc * x + c;
                }
                if acc.is_positive() {
                    1
                } else if acc.is_negative() {
                    -1
                } else {
                    0
                }
            }
            None => {
                let lc = if p[deg].is_positive() { 1 } else { -1 };
                if plus_inf || deg % 2 == 0 { lc } else { -lc }
            }
        }
    };
    let changes = |x: Option<&Q>, plus_inf: bool| -> usize {
        let signs: Vec<i32> = seq
            .iter()
            .map(|p| sign_at(p, x, plus_inf))
            .filter(|s| *s != 0)
            .collect();
        signs.windows(2).filter(|w| w[0] != w[1]).count()
    };
    let lo_q = if lo.is_finite() {
        super::poly::rational_from_f64(lo)
    } else {
        None
    };
    let hi_q = if hi.is_finite() {
        super::poly::rational_from_f64(hi)
    } else {
        None
    };
    let a_ch = changes(lo_q.as_ref(), false);
    let b_ch = changes(hi_q.as_ref(), true);
    let mut count = a_ch.saturating_sub(b_ch);
    // A root exactly at the lower bound is inside too.
    if let Some(l) = &lo_q
        && sign_at(&sq, Some(l), false) == 0
    {
        count += 1;
    }
    count
}

/// The solutions with every locally identifiable parameter inside its
/// bounds, counted through parameter i: each other such parameter is a
/// polynomial in p_i modulo the ideal (p_i separates the solutions), so
/// every real root r of p_i's minimal polynomial is one solution whose
/// other coordinates are those polynomials at r. None when p_i does not
/// separate them (then only p_i's own bounds are used).
fn joint_within_bounds(
    g: &[GPoly<Q>],
    i: usize,
    mu: &[Q],
    locals: &[usize],
    pb: &Problem,
) -> Option<usize> {
    let d = mu.len().checked_sub(1)?;
    if d == 0 || distinct_roots(mu) != d {
        return None;
    }
    let n = g.first()?.n;
    // NF(p_i^k), k < d, as columns over the monomials that occur.
    let mut powers: Vec<GPoly<Q>> = Vec::with_capacity(d);
    let mut pw = normal_form(&GPoly::constant(n, Q::one()), g);
    for k in 0..d {
        if k > 0 {
            pw = normal_form(&pw.mul_var(i), g);
        }
        powers.push(pw.clone());
    }
    let mut monos: Vec<Vec<u32>> = powers
        .iter()
        .flat_map(|p| p.terms.iter().map(|t| t.0.clone()))
        .collect();
    let express = |target: &GPoly<Q>, monos: &mut Vec<Vec<u32>>| -> Option<Vec<Q>> {
        for t in &target.terms {
            if !monos.contains(&t.0) {
                monos.push(t.0.clone());
            }
        }
        let mut m: Mat<Q> = Mat::zeros(monos.len(), d + 1);
        for (c, p) in powers.iter().chain(std::iter::once(target)).enumerate() {
            for (mono, v) in &p.terms {
                let r = monos.iter().position(|x| x == mono)?;
                m.set(r, c, v.clone());
            }
        }
        let piv = m.rref();
        if piv.contains(&d) {
            return None;
        }
        let mut coef = vec![Q::zero(); d];
        for (r, &c) in piv.iter().enumerate() {
            coef[c] = m.get(r, d).clone();
        }
        Some(coef)
    };
    let mut others: Vec<(usize, Vec<f64>)> = Vec::new();
    for &j in locals {
        if j == i {
            continue;
        }
        let nf = normal_form(&GPoly::var(n, j), g);
        let c = express(&nf, &mut monos)?;
        others.push((j, c.iter().map(q_to_f64).collect()));
    }
    // The real roots of mu in f64 (companion matrix).
    let lead = q_to_f64(&mu[d]);
    let mut comp = nalgebra::DMatrix::<f64>::zeros(d, d);
    for k in 0..d {
        comp[(0, k)] = -q_to_f64(&mu[d - 1 - k]) / lead;
        if k + 1 < d {
            comp[(k + 1, k)] = 1.0;
        }
    }
    let roots: Vec<f64> = comp
        .complex_eigenvalues()
        .iter()
        .filter(|z| z.im.abs() <= 1e-9 * (1.0 + z.re.abs()))
        .map(|z| z.re)
        .collect();
    // Those roots must agree with the exact count of real roots.
    if roots.len() != real_roots_in(mu, f64::NEG_INFINITY, f64::INFINITY) {
        return None;
    }
    let inside = |v: f64, k: usize| {
        let tol = 1e-9 * (1.0 + v.abs());
        v >= pb.lower[k] - tol && v <= pb.upper[k] + tol
    };
    Some(
        roots
            .iter()
            .filter(|&&r| {
                inside(r, i)
                    && others.iter().all(|(j, c)| {
                        let v: f64 = c
                            .iter()
                            .enumerate()
                            .map(|(k, a)| a * r.powi(k as i32))
                            .sum();
                        inside(v, *j)
                    })
            })
            .count(),
    )
}

fn uni_rem(a: &[Q], b: &[Q]) -> Vec<Q> {
    let mut a = a.to_vec();
    let db = b.iter().rposition(|c| !c.is_zero()).unwrap_or(0);
    let lb = b[db].recip();
    loop {
        let Some(da) = a.iter().rposition(|c| !c.is_zero()) else {
            return a;
        };
        if da < db {
            return a;
        }
        let f = &a[da] * &lb;
        for i in 0..=db {
            a[da - db + i] = &a[da - db + i] - &f * &b[i];
        }
    }
}

fn uni_div(a: &[Q], b: &[Q]) -> Vec<Q> {
    let mut a = a.to_vec();
    let Some(db) = b.iter().rposition(|c| !c.is_zero()) else {
        return a;
    };
    let lb = b[db].recip();
    let mut q = vec![Q::zero(); a.len()];
    while let Some(da) = a.iter().rposition(|c| !c.is_zero()) {
        if da < db {
            break;
        }
        let f = &a[da] * &lb;
        for i in 0..=db {
            a[da - db + i] = &a[da - db + i] - &f * &b[i];
        }
        q[da - db] = f;
    }
    q
}

/// A rational point inside the bounds with small denominators.
fn point_q(pb: &Problem, prep: &Prep, rng: &mut Rng) -> Option<Vec<Q>> {
    for _ in 0..40 {
        let mut x: Vec<Q> = Vec::with_capacity(prep.np + 1);
        for i in 0..prep.np {
            let (lo, hi) = (pb.lower[i], pb.upper[i]);
            // 1..63 without 32: never the middle, which is 0 when unbounded.
            let mut k = 1 + (rng.next_u64() % 62) as i64;
            if k >= 32 {
                k += 1;
            }
            let frac = Q::new(k.into(), 64.into());
            let v = match (lo.is_finite(), hi.is_finite()) {
                (true, true) => {
                    let l = super::poly::rational_from_f64(lo)?;
                    let h = super::poly::rational_from_f64(hi)?;
                    &l + (h - &l) * frac
                }
                (true, false) => {
                    super::poly::rational_from_f64(lo)?
                        + Q::one()
                        + frac * Q::from_integer(8.into())
                }
                (false, true) => {
                    super::poly::rational_from_f64(hi)?
                        - Q::one()
                        - frac * Q::from_integer(8.into())
                }
                (false, false) => (frac - Q::new(1.into(), 2.into())) * Q::from_integer(10.into()),
            };
            x.push(v);
        }
        x.push(Q::zero());
        let ev = |p: &Poly, x: &[Q]| -> Option<Q> { Some(p.eval_q(x)) };
        if !solve_constraints(prep, &mut x, &ev) {
            continue;
        }
        let inside = prep.solve_for.iter().all(|&(_, v)| {
            let f = q_to_f64(&x[v]);
            f >= pb.lower[v] && f <= pb.upper[v]
        });
        if !inside {
            continue;
        }
        if prep.rows.iter().any(|r| r.f.den.eval_q(&x).is_zero()) {
            continue;
        }
        return Some(x);
    }
    None
}

fn system_q(prep: &Prep, x: &[Q]) -> Vec<GPoly<Q>> {
    let nvars = prep.np + 1;
    let map = |q: &Q| Some(q.clone());
    let mut eqs = Vec::new();
    for r in &prep.rows {
        let Some(num) = GPoly::from_poly(&r.f.num, nvars, map) else {
            continue;
        };
        if r.constraint {
            eqs.push(num);
            continue;
        }
        let Some(c) = r.f.eval_q(x) else { continue };
        let Some(den) = GPoly::from_poly(&r.f.den, nvars, map) else {
            continue;
        };
        eqs.push(num.add(&den.scale(&-c)));
    }
    if !prep.lcm.is_constant()
        && let Some(l) = GPoly::from_poly(&prep.lcm, nvars, map)
    {
        let t = prep.np;
        let tl = l.mul_var(t);
        eqs.push(tl.add(&GPoly::constant(nvars, -Q::one())));
    }
    eqs
}

fn jacobian_q(prep: &Prep, x: &[Q]) -> Mat<Q> {
    let mut m = Mat::zeros(prep.rows.len(), prep.np);
    for (k, r) in prep.rows.iter().enumerate() {
        let n = r.f.num.eval_q(x);
        let d = r.f.den.eval_q(x);
        if d.is_zero() {
            continue;
        }
        let d2 = &d * &d;
        for i in 0..prep.np {
            let dn = r.dnum_q[i].eval_q(x);
            let dd = r.dden_q[i].eval_q(x);
            m.set(k, i, (dn * &d - &n * dd) / &d2);
        }
    }
    m
}

fn canonical(vectors: &[Vec<Q>], cols: usize) -> Mat<Q> {
    let mut m = Mat::from_rows(vectors, cols);
    m.rref();
    m
}

fn rank_without(j: &Mat<Fp>, drop: &[usize]) -> usize {
    let keep: Vec<usize> = (0..j.cols).filter(|c| !drop.contains(c)).collect();
    j.select_cols(&keep).rank()
}

fn combinations_of(items: &[usize], k: usize, limit: usize) -> Option<Vec<Vec<usize>>> {
    let n = items.len();
    let mut out = Vec::new();
    if k > n {
        return Some(out);
    }
    let mut idx: Vec<usize> = (0..k).collect();
    loop {
        out.push(idx.iter().map(|&i| items[i]).collect());
        if out.len() > limit {
            return None;
        }
        // The rightmost index that can still move right.
        let Some(i) = (0..k).rev().find(|&i| idx[i] < n - k + i) else {
            return Some(out);
        };
        idx[i] += 1;
        for j in i + 1..k {
            idx[j] = idx[j - 1] + 1;
        }
    }
}

/// Runs every test; `seed` makes the random points reproducible.
pub fn analyse(pb: &Problem, seed: u64) -> Result<Analysis, String> {
    analyse_with(pb, seed, true)
}

/// As [`analyse`]; without `full`, only the verdicts (no combinations and
/// no sets of parameters to measure).
pub fn analyse_with(pb: &Problem, seed: u64, full: bool) -> Result<Analysis, String> {
    let prep = prep(pb)?;
    let np = prep.np;
    let mut notes = prep.notes.clone();
    let mut rng = Rng::new(seed);
    let names_s: Vec<String> = pb.names.iter().cloned().chain(["s".to_string()]).collect();
    let show = |f: &RatFunc| f.fmt(&Names(&names_s));
    let (x, jac, rank) = generic_rank(&prep, &mut rng)?;
    let local: Vec<bool> = (0..np)
        .map(|i| rank_without(&jac, &[i]) + 1 == rank)
        .collect();
    let absent: Vec<bool> = (0..np)
        .map(|i| prep.rows.iter().all(|r| !r.f.uses_var(i)))
        .collect();
    let mut params = global_verdicts(pb, &prep, &x, &local, &absent, &mut notes);
    if params
        .iter()
        .any(|p| p.verdict == Verdict::Local && p.solutions.is_some())
    {
        count_within_bounds(pb, &prep, &mut rng, &local, &mut params, &mut notes);
    }
    // Combinations of the unidentifiable parameters that are identifiable.
    let unid: Vec<usize> = (0..np).filter(|&i| !local[i] && !absent[i]).collect();
    let combinations = if full && !unid.is_empty() {
        find_combinations(
            pb, &prep, &mut rng, &unid, &jac, &x, rank, &show, &mut notes,
        )
    } else {
        Vec::new()
    };
    let if_known = if full && rank < np {
        sets_to_measure(pb, &prep, &x, &jac, &local, np - rank, &mut notes)
    } else {
        Vec::new()
    };
    let (degree_bound, failure_probability) = schwartz_zippel(&prep, rank);
    Ok(Analysis {
        params,
        rank,
        combinations,
        if_known,
        degree_bound,
        failure_probability,
        notes,
    })
}

/// Local: the generic rank of the coefficient map's Jacobian, at the
/// better of two random points (the point, the Jacobian, the rank).
fn generic_rank(prep: &Prep, rng: &mut Rng) -> Result<(Vec<Fp>, Mat<Fp>, usize), String> {
    let x1 = prep
        .point(rng)
        .ok_or("no random point satisfies the constraints")?;
    let x2 = prep
        .point(rng)
        .ok_or("no random point satisfies the constraints")?;
    let (j1, j2) = (prep.jacobian(&x1), prep.jacobian(&x2));
    let (r1, r2) = (j1.rank(), j2.rank());
    Ok(if r2 > r1 { (x2, j2, r2) } else { (x1, j1, r1) })
}

/// Global: each locally identifiable parameter's number of solutions from
/// the Groebner basis at the random point.
fn global_verdicts(
    pb: &Problem,
    prep: &Prep,
    x: &[Fp],
    local: &[bool],
    absent: &[bool],
    notes: &mut Vec<String>,
) -> Vec<ParamResult> {
    let gb = prep
        .system(x, 0)
        .and_then(|eqs| groebner(&eqs, MAX_PAIRS).ok());
    if gb.is_none() {
        notes.push("the Groebner basis was not completed within its limit: locally identifiable parameters are reported as local without a count".into());
    }
    if gb.as_ref().is_some_and(|g| is_unit(g)) {
        notes.push("internal: the system at the random point has no solution (a bad point); local verdicts only".into());
    }
    let gb = gb.filter(|g| !is_unit(g));
    (0..prep.np)
        .map(|i| {
            let (verdict, solutions) = if !local[i] {
                (Verdict::Unidentifiable, None)
            } else {
                match gb.as_ref().and_then(|g| min_poly(g, i, MAX_MIN_POLY)) {
                    Some(mp) => match distinct_roots(&mp) {
                        k if k <= 1 => (Verdict::Global, None),
                        k => (Verdict::Local, Some(k)),
                    },
                    None => (Verdict::Local, None),
                }
            };
            ParamResult {
                name: pb.names[i].clone(),
                verdict,
                solutions,
                within_bounds: None,
                unique_within_bounds: false,
                absent: absent[i],
            }
        })
        .collect()
}

/// Signs: how many of a local parameter's solutions its bounds leave,
/// counted over the rationals at a point inside the bounds.
fn count_within_bounds(
    pb: &Problem,
    prep: &Prep,
    rng: &mut Rng,
    local: &[bool],
    params: &mut [ParamResult],
    notes: &mut Vec<String>,
) {
    let Some(xq) = point_q(pb, prep, rng) else {
        notes.push(
            "no random point inside the bounds satisfies the constraints: bounds not used".into(),
        );
        return;
    };
    let g = match groebner(&system_q(prep, &xq), 4000) {
        Ok(g) if !is_unit(&g) => g,
        _ => {
            notes.push(
                "the sign analysis over the rationals did not complete: bounds not used".into(),
            );
            return;
        }
    };
    let locals: Vec<usize> = (0..prep.np).filter(|&i| local[i]).collect();
    for (i, p) in params.iter_mut().enumerate() {
        if p.verdict != Verdict::Local || p.solutions.is_none() {
            continue;
        }
        if let Some(mp) = min_poly(&g, i, MAX_MIN_POLY) {
            let k = joint_within_bounds(&g, i, &mp, &locals, pb)
                .unwrap_or_else(|| real_roots_in(&mp, pb.lower[i], pb.upper[i]));
            p.within_bounds = Some(k);
            p.unique_within_bounds = k == 1;
        }
    }
}

/// Which `deficiency` unidentifiable parameters, if known, make the rest
/// identifiable; every listed set is checked (a label is never guessed).
fn sets_to_measure(
    pb: &Problem,
    prep: &Prep,
    x: &[Fp],
    jac: &Mat<Fp>,
    local: &[bool],
    deficiency: usize,
    notes: &mut Vec<String>,
) -> Vec<IfKnown> {
    let np = prep.np;
    let cand: Vec<usize> = (0..np).filter(|&i| !local[i]).collect();
    let Some(sets) = combinations_of(&cand, deficiency, 3000) else {
        notes.push(format!(
            "{deficiency} of the unidentifiable parameters must be known; too many choices to list"
        ));
        return Vec::new();
    };
    let mut if_known = Vec::new();
    for set in sets {
        if rank_without(jac, &set) != np - deficiency {
            continue;
        }
        let checked = global_given(prep, x, &set);
        if_known.push(IfKnown {
            parameters: set.iter().map(|&i| pb.names[i].clone()).collect(),
            then: checked.unwrap_or(Verdict::Local),
            checked: checked.is_some(),
        });
        if if_known.len() >= 60 {
            notes.push("more sets of parameters to measure exist than are listed".into());
            break;
        }
    }
    if_known
}

/// Schwartz-Zippel: a maximal minor (times the denominators) of degree
/// at most 2 r d_max + sum deg(den) must not vanish at the point; the
/// bound and the probability that it does.
fn schwartz_zippel(prep: &Prep, rank: usize) -> (u64, f64) {
    let dmax = prep
        .rows
        .iter()
        .map(|r| r.f.num.total_degree().max(r.f.den.total_degree()))
        .max()
        .unwrap_or(0) as u64;
    let dsum: u64 = prep
        .rows
        .iter()
        .map(|r| u64::from(r.f.den.total_degree()))
        .sum();
    let degree_bound = (2 * rank as u64 * dmax.max(1) + dsum).max(1);
    (degree_bound, degree_bound as f64 / P as f64)
}

/// The verdict of all other parameters when those in `known` are fixed at
/// their values in the random point.
fn global_given(prep: &Prep, x: &[Fp], known: &[usize]) -> Option<Verdict> {
    // The known values substituted rather than added as equations: the
    // basis is then over the other variables only.
    let eqs: Vec<GPoly<Fp>> = prep
        .system(x, 0)?
        .iter()
        .map(|e| substitute(e, x, known))
        .filter(|e| !e.is_zero())
        .collect();
    let g = groebner(&eqs, MAX_PAIRS).ok()?;
    if is_unit(&g) {
        return None;
    }
    let mut worst = Verdict::Global;
    for i in 0..prep.np {
        if known.contains(&i) {
            continue;
        }
        match min_poly(&g, i, MAX_MIN_POLY) {
            Some(mp) if distinct_roots(&mp) <= 1 => {}
            Some(_) => worst = Verdict::Local,
            // Past the degree limit: not checked.
            None => return None,
        }
    }
    Some(worst)
}

/// e with the variables in `known` replaced by their values in x.
fn substitute(e: &GPoly<Fp>, x: &[Fp], known: &[usize]) -> GPoly<Fp> {
    let terms = e
        .terms
        .iter()
        .map(|(m, c)| {
            let mut m = m.clone();
            let mut c = *c;
            for &k in known {
                if m[k] > 0 {
                    c = c.mul(&x[k].pow(u64::from(m[k])));
                    m[k] = 0;
                }
            }
            (m, c)
        })
        .collect();
    GPoly::from_terms(e.n, terms)
}

/// Is phi (a rational function of the parameters) unique given the data?
fn combination_global(prep: &Prep, x: &[Fp], phi: &RatFunc) -> Option<bool> {
    let eqs0 = prep.system(x, 1)?;
    let nvars = prep.np + 2;
    let z = prep.np + 1;
    let map = |q: &Q| Fp::from_q(q);
    let num = GPoly::from_poly(&phi.num, nvars, map)?;
    let den = GPoly::from_poly(&phi.den, nvars, map)?;
    let zden = den.mul_var(z);
    let mut eqs = eqs0;
    eqs.push(zden.add(&num.scale(&Fp(1).neg())));
    let g = groebner(&eqs, MAX_PAIRS).ok()?;
    if is_unit(&g) {
        return None;
    }
    let value = PP::from(&phi.num)?
        .eval(x)
        .mul(&PP::from(&phi.den)?.eval(x).inv());
    let target = GPoly::var(nvars, z).add(&GPoly::constant(nvars, value.neg()));
    Some(normal_form(&target, &g).is_zero())
}

/// A candidate combination: its text, the function, the parameters it
/// uses and their weights (linear coefficients or exponents).
type Candidate = (String, RatFunc, Vec<usize>, Vec<f64>);

#[allow(clippy::too_many_arguments)]
fn find_combinations(
    pb: &Problem,
    prep: &Prep,
    rng: &mut Rng,
    unid: &[usize],
    jac: &Mat<Fp>,
    x: &[Fp],
    rank: usize,
    show: &dyn Fn(&RatFunc) -> String,
    notes: &mut Vec<String>,
) -> Vec<Combination> {
    let np = prep.np;
    let (Some(q1), Some(q2)) = (point_q_any(prep, rng), point_q_any(prep, rng)) else {
        notes.push("no rational point for the combinations".into());
        return Vec::new();
    };
    let ja = jacobian_q(prep, &q1);
    let jb = jacobian_q(prep, &q2);
    let na = ja.null_space();
    let nb = jb.null_space();
    // Pivots (the parameters the others are expressed against) from the
    // end, preferred references first.
    let mut reversed: Vec<usize> = (0..unid.len()).rev().collect();
    reversed.sort_by_key(|&k| !pb.reference.get(unid[k]).copied().unwrap_or(false));
    let restricted = |vs: &[Vec<Q>]| {
        let rows: Vec<Vec<Q>> = vs
            .iter()
            .map(|v| unid.iter().map(|&i| v[i].clone()).collect())
            .collect();
        Mat::from_rows(&rows, unid.len())
    };
    let (kind, candidates) = if !na.is_empty() && canonical(&na, np) == canonical(&nb, np) {
        // Translations: identifiable linear forms w . p with N w = 0.
        let forms = restricted(&na).null_space_ordered(&reversed);
        ("linear", linear_forms(&forms, unid, np + 1, show))
    } else {
        // Scalings: null vectors of dc/dlog p.
        let sa = log_null_space(&ja, &q1);
        let sb = log_null_space(&jb, &q2);
        if sa.is_empty() || canonical(&sa, np) != canonical(&sb, np) {
            return coefficient_combinations(pb, prep, unid, show);
        }
        let exps = restricted(&sa).null_space_ordered(&reversed);
        ("monomial", monomials(&exps, unid, np + 1, show))
    };
    let mut res = Vec::new();
    for (expr, f, used, weights) in candidates {
        // Check: its gradient adds no rank (locally identifiable) ...
        let Some(row) = gradient_at(&f, x, np) else {
            continue;
        };
        let mut m = jac.clone();
        m.push_row(&row);
        if m.rank() != rank {
            notes.push(format!(
                "internal: the combination {expr} failed its check and is not listed"
            ));
            continue;
        }
        // ... and unique (global) by the Groebner basis.
        let global = combination_global(prep, x, &f);
        res.push(Combination {
            expr,
            parameters: used.iter().map(|&i| pb.names[i].clone()).collect(),
            kind: kind.into(),
            weights,
            global,
        });
    }
    res
}

/// The linear forms sum_k w_k p_k of the null vectors `forms` (over the
/// parameters `unid`), scaled so the first weight is 1.
fn linear_forms(
    forms: &[Vec<Q>],
    unid: &[usize],
    nv: usize,
    show: &dyn Fn(&RatFunc) -> String,
) -> Vec<Candidate> {
    let mut out = Vec::new();
    for w in forms {
        let Some(first) = w.iter().find(|c| !c.is_zero()).cloned() else {
            continue;
        };
        let mut f = RatFunc::zero(nv);
        let mut used = Vec::new();
        let mut weights = Vec::new();
        for (k, c) in w.iter().enumerate() {
            if c.is_zero() {
                continue;
            }
            used.push(unid[k]);
            let wk = c / &first;
            weights.push(q_to_f64(&wk));
            f = f.add(&RatFunc::var(nv, unid[k]).scale(&wk));
        }
        if used.len() > 1 {
            out.push((show(&f), f, used, weights));
        }
    }
    out
}

/// Null vectors of the Jacobian with respect to log p (columns times p).
fn log_null_space(j: &Mat<Q>, xq: &[Q]) -> Vec<Vec<Q>> {
    let mut m = j.clone();
    for r in 0..m.rows {
        for (c, xc) in xq.iter().enumerate().take(m.cols) {
            let v = m.get(r, c) * xc;
            m.set(r, c, v);
        }
    }
    m.null_space()
}

/// The monomials prod_k p_k^e_k of the null vectors `exps` (over the
/// parameters `unid`), with integer exponents, positive ones first.
fn monomials(
    exps: &[Vec<Q>],
    unid: &[usize],
    nv: usize,
    show: &dyn Fn(&RatFunc) -> String,
) -> Vec<Candidate> {
    let mut out = Vec::new();
    for w in exps {
        let Some(ints) = integer_exponents(w) else {
            continue;
        };
        let mut f = RatFunc::one(nv);
        let mut used = Vec::new();
        let mut weights = Vec::new();
        let flip = ints.iter().all(|&v| v <= 0);
        for (k, &e) in ints.iter().enumerate() {
            if e == 0 {
                continue;
            }
            used.push(unid[k]);
            weights.push(if flip { -e as f64 } else { e as f64 });
            if let Some(t) = RatFunc::var(nv, unid[k]).powi(e as i32) {
                f = f.mul(&t);
            }
        }
        // Positive exponents first: flip an all-negative monomial.
        if f.num.is_constant()
            && let Some(inv) = f.inv()
        {
            f = inv;
        }
        if used.len() > 1 {
            out.push((show(&f), f, used, weights));
        }
    }
    out
}

/// A rational null vector as the smallest integer vector along it; None
/// when it is zero.
fn integer_exponents(w: &[Q]) -> Option<Vec<i64>> {
    let mut den_lcm = num_bigint::BigInt::one();
    for c in w {
        den_lcm = num_integer::Integer::lcm(&den_lcm, c.denom());
    }
    let ints: Vec<num_bigint::BigInt> = w
        .iter()
        .map(|c| (c * Q::from_integer(den_lcm.clone())).to_integer())
        .collect();
    let mut g = num_bigint::BigInt::zero();
    for v in &ints {
        g = num_integer::Integer::gcd(&g, v);
    }
    if g.is_zero() {
        return None;
    }
    Some(
        ints.iter()
            .map(|v| num_traits::ToPrimitive::to_i64(&(v / &g)).unwrap_or(0))
            .collect(),
    )
}

/// Neither translations nor scalings: the coefficients in which the
/// unidentifiable parameters occur are what is identifiable.
fn coefficient_combinations(
    pb: &Problem,
    prep: &Prep,
    unid: &[usize],
    show: &dyn Fn(&RatFunc) -> String,
) -> Vec<Combination> {
    let mut res = Vec::new();
    for r in prep.rows.iter().filter(|r| !r.constraint) {
        let used: Vec<usize> = unid.iter().copied().filter(|&i| r.f.uses_var(i)).collect();
        if used.is_empty() {
            continue;
        }
        res.push(Combination {
            expr: format!("{} = {}", r.label, show(&r.f)),
            parameters: used.iter().map(|&i| pb.names[i].clone()).collect(),
            kind: "coefficient".into(),
            weights: Vec::new(),
            global: Some(true),
        });
    }
    res
}

/// The gradient of f = num / den at the point x (mod p); None where it is
/// not defined there.
fn gradient_at(f: &RatFunc, x: &[Fp], np: usize) -> Option<Vec<Fp>> {
    let n = PP::from(&f.num)?;
    let d = PP::from(&f.den)?;
    let (nx, dx) = (n.eval(x), d.eval(x));
    if dx.is_zero() {
        return None;
    }
    let d2 = dx.mul(&dx).inv();
    let mut row = Vec::with_capacity(np);
    for i in 0..np {
        let dn = PP::from(&f.num.deriv(i))?.eval(x);
        let dd = PP::from(&f.den.deriv(i))?.eval(x);
        row.push(dn.mul(&dx).sub(&nx.mul(&dd)).mul(&d2));
    }
    Some(row)
}

/// A rational point (bounds ignored) on the constraints.
fn point_q_any(prep: &Prep, rng: &mut Rng) -> Option<Vec<Q>> {
    for _ in 0..40 {
        let mut x: Vec<Q> = (0..prep.np)
            .map(|_| Q::from_integer(((rng.next_u64() % 997) as i64 + 3).into()))
            .collect();
        x.push(Q::zero());
        let ev = |p: &Poly, x: &[Q]| -> Option<Q> { Some(p.eval_q(x)) };
        let ok = solve_constraints(prep, &mut x, &ev);
        if ok && prep.rows.iter().all(|r| !r.f.den.eval_q(&x).is_zero()) {
            return Some(x);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::super::poly::parse_ratfunc;
    use super::*;

    fn problem(names: &[&str], coeffs: &[&str], lower: f64) -> Problem {
        let mut all: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        let n = all.len();
        all.push("s".into());
        Problem {
            names: all[..n].to_vec(),
            lower: vec![lower; n],
            upper: vec![f64::INFINITY; n],
            coeffs: coeffs
                .iter()
                .enumerate()
                .map(|(k, c)| (format!("c{k}"), parse_ratfunc(c, &all).unwrap()))
                .collect(),
            constraints: vec![],
            reference: vec![false; n],
        }
    }

    #[test]
    fn thesis_first_order_example() {
        // y/u = p2 p3 / (s - p1): c = (-p1, p2 p3).
        let a = analyse(
            &problem(&["p1", "p2", "p3"], &["-p1", "p2*p3"], f64::NEG_INFINITY),
            7,
        )
        .unwrap();
        let v: Vec<Verdict> = a.params.iter().map(|p| p.verdict).collect();
        assert_eq!(
            v,
            vec![
                Verdict::Global,
                Verdict::Unidentifiable,
                Verdict::Unidentifiable
            ]
        );
        assert_eq!(a.combinations.len(), 1);
        assert_eq!(a.combinations[0].expr, "p2*p3");
        assert_eq!(a.combinations[0].global, Some(true));
        let sets: Vec<(Vec<String>, Verdict)> = a
            .if_known
            .iter()
            .map(|k| (k.parameters.clone(), k.then))
            .collect();
        assert!(
            sets.contains(&(vec!["p2".to_string()], Verdict::Global)),
            "{sets:?}"
        );
    }

    #[test]
    fn square_is_local_and_signs_make_it_unique() {
        // y = p4^2 u (thesis Eqn 4.39), p4 >= 0.
        let a = analyse(&problem(&["p4"], &["p4^2"], 0.0), 3).unwrap();
        let p = &a.params[0];
        assert_eq!(p.verdict, Verdict::Local);
        assert_eq!(p.solutions, Some(2));
        assert_eq!(p.within_bounds, Some(1));
        assert!(p.unique_within_bounds);
        let b = analyse(&problem(&["p4"], &["p4^2"], f64::NEG_INFINITY), 3).unwrap();
        assert!(!b.params[0].unique_within_bounds);
    }

    #[test]
    fn scaling_symmetry_gives_ratios() {
        // Classical Hill seen through its force: k_s/b, (k_p+k_s)/m, k_p k_s/(b m).
        let a = analyse(
            &problem(
                &["k_p", "k_s", "b", "m"],
                &["k_s/b", "(k_p+k_s)/m", "k_p*k_s/(b*m)"],
                0.0,
            ),
            11,
        )
        .unwrap();
        assert!(
            a.params
                .iter()
                .all(|p| p.verdict == Verdict::Unidentifiable)
        );
        let exprs: Vec<&str> = a.combinations.iter().map(|c| c.expr.as_str()).collect();
        assert_eq!(exprs, vec!["k_p/m", "k_s/m", "b/m"]);
    }
}
