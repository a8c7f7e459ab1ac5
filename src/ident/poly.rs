//! Multivariate polynomials and rational functions over the rationals.
//!
//! Hand-written: no maintained crate offers sparse multivariate polynomials
//! over big rationals with a multivariate GCD (what cancels common factors
//! of a transfer function, pole-zero cancellations included). The crates
//! that exist either stop at univariate polynomials or at machine-word
//! coefficients. Sizes here are small (a handful of parameters, degrees
//! below ten), so the classical algorithms are used: lexicographic sparse
//! terms, exact division by the leading term, and the recursive primitive
//! polynomial remainder sequence for the GCD.

use num_bigint::BigInt;
use num_integer::Integer;
use num_rational::BigRational;
use num_traits::{One, Signed, ToPrimitive, Zero};
use std::cmp::Ordering;
use std::fmt::Write as _;

pub type Q = BigRational;

/// An exponent vector, one entry per variable.
pub type Mono = Vec<u32>;

/// A polynomial in `n` variables with rational coefficients, as terms
/// sorted by descending lexicographic order of their exponents (variable 0
/// most significant), without zero coefficients.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct Poly {
    n: usize,
    terms: Vec<(Mono, Q)>,
}

pub fn q_int(v: i64) -> Q {
    Q::from_integer(BigInt::from(v))
}

pub fn q_frac(num: i64, den: i64) -> Q {
    Q::new(BigInt::from(num), BigInt::from(den))
}

/// A rational with a small denominator within a relative 1e-14 of `x`:
/// the decimal or small fraction a model author wrote (`0.285`, `1/3`) is
/// recovered from its binary rounding (285 mm * 0.001 is
/// 0.28500000000000003 in f64). It is the first convergent of the
/// continued fraction of x that close. None for NaN or infinities.
pub fn rational_from_f64(x: f64) -> Option<Q> {
    if !x.is_finite() {
        return None;
    }
    if x == 0.0 {
        return Some(Q::zero());
    }
    thread_local! {
        static CACHE: std::cell::RefCell<std::collections::HashMap<u64, Q>> =
            std::cell::RefCell::new(std::collections::HashMap::new());
    }
    if let Some(q) = CACHE.with(|c| c.borrow().get(&x.to_bits()).cloned()) {
        return Some(q);
    }
    let exact = Q::from_float(x.abs())?;
    let tol = 1e-14 * x.abs();
    // Continued fraction of num/den with convergents h/k.
    let (mut num, mut den) = (exact.numer().clone(), exact.denom().clone());
    let (mut h0, mut h1) = (BigInt::zero(), BigInt::one());
    let (mut k0, mut k1) = (BigInt::one(), BigInt::zero());
    let mut best = exact.clone();
    for _ in 0..200 {
        if den.is_zero() {
            break;
        }
        let (a, r) = num.div_rem(&den);
        let h2 = &a * &h1 + &h0;
        let k2 = &a * &k1 + &k0;
        h0 = std::mem::replace(&mut h1, h2);
        k0 = std::mem::replace(&mut k1, k2);
        let cand = Q::new(h1.clone(), k1.clone());
        if (q_to_f64(&cand) - x.abs()).abs() <= tol {
            best = cand;
            break;
        }
        num = std::mem::replace(&mut den, r);
    }
    let q = if x < 0.0 { -best } else { best };
    CACHE.with(|c| {
        let mut c = c.borrow_mut();
        if c.len() < 100_000 {
            c.insert(x.to_bits(), q.clone());
        }
    });
    Some(q)
}

impl Poly {
    pub fn zero(n: usize) -> Poly {
        Poly {
            n,
            terms: Vec::new(),
        }
    }
    pub fn one(n: usize) -> Poly {
        Poly::constant(n, Q::one())
    }
    pub fn constant(n: usize, c: Q) -> Poly {
        if c.is_zero() {
            return Poly::zero(n);
        }
        Poly {
            n,
            terms: vec![(vec![0; n], c)],
        }
    }
    pub fn var(n: usize, i: usize) -> Poly {
        let mut e = vec![0; n];
        e[i] = 1;
        Poly {
            n,
            terms: vec![(e, Q::one())],
        }
    }
    pub fn monomial(mono: Mono, c: Q) -> Poly {
        let n = mono.len();
        if c.is_zero() {
            return Poly::zero(n);
        }
        Poly {
            n,
            terms: vec![(mono, c)],
        }
    }
    /// Builds from unsorted terms (like terms are combined).
    pub fn from_terms(n: usize, mut terms: Vec<(Mono, Q)>) -> Poly {
        terms.sort_by(|a, b| b.0.cmp(&a.0));
        let mut out: Vec<(Mono, Q)> = Vec::with_capacity(terms.len());
        for (m, c) in terms {
            match out.last_mut() {
                Some(last) if last.0 == m => last.1 += c,
                _ => out.push((m, c)),
            }
        }
        out.retain(|(_, c)| !c.is_zero());
        Poly { n, terms: out }
    }

    pub fn nvars(&self) -> usize {
        self.n
    }
    pub fn terms(&self) -> &[(Mono, Q)] {
        &self.terms
    }
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }
    pub fn is_one(&self) -> bool {
        self.as_constant().is_some_and(|c| c.is_one())
    }
    /// The value of a constant polynomial (zero included).
    pub fn as_constant(&self) -> Option<Q> {
        match self.terms.as_slice() {
            [] => Some(Q::zero()),
            [(m, c)] if m.iter().all(|&e| e == 0) => Some(c.clone()),
            _ => None,
        }
    }
    pub fn is_constant(&self) -> bool {
        self.as_constant().is_some()
    }
    /// Leading coefficient (lexicographic); zero for the zero polynomial.
    pub fn lead_coeff(&self) -> Q {
        self.terms
            .first()
            .map(|t| t.1.clone())
            .unwrap_or_else(Q::zero)
    }
    pub fn degree_in(&self, v: usize) -> u32 {
        self.terms.iter().map(|(m, _)| m[v]).max().unwrap_or(0)
    }
    pub fn total_degree(&self) -> u32 {
        self.terms
            .iter()
            .map(|(m, _)| m.iter().sum::<u32>())
            .max()
            .unwrap_or(0)
    }
    pub fn uses_var(&self, v: usize) -> bool {
        self.terms.iter().any(|(m, _)| m[v] > 0)
    }
    pub fn vars_used(&self) -> Vec<bool> {
        (0..self.n).map(|v| self.uses_var(v)).collect()
    }

    pub fn neg(&self) -> Poly {
        Poly {
            n: self.n,
            terms: self.terms.iter().map(|(m, c)| (m.clone(), -c)).collect(),
        }
    }

    pub fn add(&self, o: &Poly) -> Poly {
        self.merge(o, false)
    }
    pub fn sub(&self, o: &Poly) -> Poly {
        self.merge(o, true)
    }

    fn merge(&self, o: &Poly, negate: bool) -> Poly {
        let mut out = Vec::with_capacity(self.terms.len() + o.terms.len());
        let (mut i, mut j) = (0, 0);
        while i < self.terms.len() || j < o.terms.len() {
            let ord = match (self.terms.get(i), o.terms.get(j)) {
                (Some(a), Some(b)) => b.0.cmp(&a.0),
                (Some(_), None) => Ordering::Less,
                (None, Some(_)) => Ordering::Greater,
                (None, None) => break,
            };
            match ord {
                Ordering::Less => {
                    out.push(self.terms[i].clone());
                    i += 1;
                }
                Ordering::Greater => {
                    let (m, c) = &o.terms[j];
                    out.push((m.clone(), if negate { -c } else { c.clone() }));
                    j += 1;
                }
                Ordering::Equal => {
                    let c = if negate {
                        &self.terms[i].1 - &o.terms[j].1
                    } else {
                        &self.terms[i].1 + &o.terms[j].1
                    };
                    if !c.is_zero() {
                        out.push((self.terms[i].0.clone(), c));
                    }
                    i += 1;
                    j += 1;
                }
            }
        }
        Poly {
            n: self.n.max(o.n),
            terms: out,
        }
    }

    pub fn mul(&self, o: &Poly) -> Poly {
        if self.is_zero() || o.is_zero() {
            return Poly::zero(self.n);
        }
        if let Some(c) = o.as_constant() {
            return self.scale(&c);
        }
        if let Some(c) = self.as_constant() {
            return o.scale(&c);
        }
        let mut terms = Vec::with_capacity(self.terms.len() * o.terms.len());
        for (ma, ca) in &self.terms {
            for (mb, cb) in &o.terms {
                let m: Mono = ma.iter().zip(mb).map(|(a, b)| a + b).collect();
                terms.push((m, ca * cb));
            }
        }
        Poly::from_terms(self.n, terms)
    }

    pub fn scale(&self, c: &Q) -> Poly {
        if c.is_zero() {
            return Poly::zero(self.n);
        }
        Poly {
            n: self.n,
            terms: self.terms.iter().map(|(m, k)| (m.clone(), k * c)).collect(),
        }
    }

    pub fn pow(&self, k: u32) -> Poly {
        let mut out = Poly::one(self.n);
        let mut base = self.clone();
        let mut k = k;
        while k > 0 {
            if k & 1 == 1 {
                out = out.mul(&base);
            }
            k >>= 1;
            if k > 0 {
                base = base.mul(&base);
            }
        }
        out
    }

    /// Multiplies by v^k.
    pub fn mul_var_pow(&self, v: usize, k: u32) -> Poly {
        if k == 0 {
            return self.clone();
        }
        Poly {
            n: self.n,
            terms: self
                .terms
                .iter()
                .map(|(m, c)| {
                    let mut m = m.clone();
                    m[v] += k;
                    (m, c.clone())
                })
                .collect(),
        }
    }

    /// Scaled so that the leading coefficient is 1 (zero stays zero).
    pub fn monic(&self) -> Poly {
        match self.terms.first() {
            None => self.clone(),
            Some((_, c)) if c.is_one() => self.clone(),
            Some((_, c)) => {
                let inv = c.recip();
                self.scale(&inv)
            }
        }
    }

    /// Coefficients with respect to variable v: entry k is the coefficient
    /// of v^k (a polynomial without v).
    pub fn coeffs_in(&self, v: usize) -> Vec<Poly> {
        let d = self.degree_in(v) as usize;
        let mut parts: Vec<Vec<(Mono, Q)>> = vec![Vec::new(); d + 1];
        for (m, c) in &self.terms {
            let k = m[v] as usize;
            let mut m = m.clone();
            m[v] = 0;
            parts[k].push((m, c.clone()));
        }
        parts
            .into_iter()
            .map(|t| Poly::from_terms(self.n, t))
            .collect()
    }

    /// The coefficient of v^deg (a polynomial without v).
    pub fn lead_in(&self, v: usize) -> Poly {
        let d = self.degree_in(v);
        let t: Vec<(Mono, Q)> = self
            .terms
            .iter()
            .filter(|(m, _)| m[v] == d)
            .map(|(m, c)| {
                let mut m = m.clone();
                m[v] = 0;
                (m, c.clone())
            })
            .collect();
        Poly::from_terms(self.n, t)
    }

    /// Exact division; None when `d` does not divide `self`.
    pub fn div_exact(&self, d: &Poly) -> Option<Poly> {
        if d.is_zero() {
            return None;
        }
        if let Some(c) = d.as_constant() {
            return Some(self.scale(&c.recip()));
        }
        let (dm, dc) = &d.terms[0];
        let dinv = dc.recip();
        let mut r = self.clone();
        let mut q: Vec<(Mono, Q)> = Vec::new();
        let mut guard = 0usize;
        while let Some((rm, rc)) = r.terms.first() {
            guard += 1;
            if guard > 1_000_000 {
                return None;
            }
            if !rm.iter().zip(dm).all(|(a, b)| a >= b) {
                return None;
            }
            let m: Mono = rm.iter().zip(dm).map(|(a, b)| a - b).collect();
            let c = rc * &dinv;
            let t = Poly::monomial(m.clone(), c.clone());
            r = r.sub(&t.mul(d));
            q.push((m, c));
        }
        Some(Poly::from_terms(self.n, q))
    }

    /// Partial derivative with respect to variable v.
    pub fn deriv(&self, v: usize) -> Poly {
        let terms = self
            .terms
            .iter()
            .filter(|(m, _)| m[v] > 0)
            .map(|(m, c)| {
                let mut m2 = m.clone();
                m2[v] -= 1;
                (m2, c * q_int(i64::from(m[v])))
            })
            .collect();
        Poly::from_terms(self.n, terms)
    }

    pub fn eval_q(&self, x: &[Q]) -> Q {
        let mut acc = Q::zero();
        for (m, c) in &self.terms {
            let mut t = c.clone();
            for (v, &e) in m.iter().enumerate() {
                if e > 0 {
                    t *= num_traits::pow(x[v].clone(), e as usize);
                }
            }
            acc += t;
        }
        acc
    }

    pub fn eval_f64(&self, x: &[f64]) -> f64 {
        self.terms
            .iter()
            .map(|(m, c)| {
                let mut t = q_to_f64(c);
                for (v, &e) in m.iter().enumerate() {
                    if e > 0 {
                        t *= x[v].powi(e as i32);
                    }
                }
                t
            })
            .sum()
    }

    /// Content with respect to v: the GCD of the coefficients of v^k.
    pub fn content_in(&self, v: usize) -> Poly {
        let mut g = Poly::zero(self.n);
        for c in self.coeffs_in(v) {
            if c.is_zero() {
                continue;
            }
            g = gcd(&g, &c);
            if g.is_one() {
                break;
            }
        }
        g
    }

    /// The polynomial with every coefficient an integer, coprime, and the
    /// leading one positive (what is printed).
    pub fn primitive_integer(&self) -> (Q, Poly) {
        if self.is_zero() {
            return (Q::one(), self.clone());
        }
        let mut den_lcm = BigInt::one();
        let mut num_gcd = BigInt::zero();
        for (_, c) in &self.terms {
            den_lcm = den_lcm.lcm(c.denom());
            num_gcd = num_gcd.gcd(c.numer());
        }
        let mut f = Q::new(num_gcd, den_lcm);
        if self.lead_coeff().is_negative() {
            f = -f;
        }
        (f.clone(), self.scale(&f.recip()))
    }
}

pub fn q_to_f64(q: &Q) -> f64 {
    q.to_f64().unwrap_or_else(|| {
        // Very large numerator and denominator: scale down first.
        let n = q.numer().bits() as i64;
        let d = q.denom().bits() as i64;
        let shift = (n.min(d) - 60).max(0) as usize;
        let a = (q.numer() >> shift).to_f64().unwrap_or(f64::NAN);
        let b = (q.denom() >> shift).to_f64().unwrap_or(f64::NAN);
        a / b
    })
}

/// Greatest common divisor, monic (leading coefficient 1). gcd(0, 0) = 0.
/// A failure of an exact division (which the algorithm rules out) degrades
/// to the trivial divisor 1: results stay correct, only less reduced.
pub fn gcd(a: &Poly, b: &Poly) -> Poly {
    let n = a.n.max(b.n);
    if a.is_zero() {
        return b.monic();
    }
    if b.is_zero() {
        return a.monic();
    }
    if a.is_constant() || b.is_constant() {
        return Poly::one(n);
    }
    if a == b {
        return a.monic();
    }
    // A monomial: the GCD is the monomial of the smallest exponents.
    if a.terms.len() == 1 || b.terms.len() == 1 {
        let mut e: Mono = a.terms[0].0.clone();
        for (m, _) in a.terms.iter().chain(&b.terms) {
            for (x, y) in e.iter_mut().zip(m) {
                *x = (*x).min(*y);
            }
        }
        return Poly::monomial(e, Q::one());
    }
    let ua = a.vars_used();
    let ub = b.vars_used();
    for v in 0..n {
        if ua[v] && !ub[v] {
            return gcd(&a.content_in(v), b);
        }
        if ub[v] && !ua[v] {
            return gcd(a, &b.content_in(v));
        }
    }
    // Same variables: the one of the smallest degree is the main variable.
    let v = match (0..n)
        .filter(|&v| ua[v])
        .min_by_key(|&v| a.degree_in(v).max(b.degree_in(v)))
    {
        Some(v) => v,
        None => return Poly::one(n),
    };
    let ca = a.content_in(v);
    let cb = b.content_in(v);
    let (Some(pa), Some(pb)) = (a.div_exact(&ca), b.div_exact(&cb)) else {
        return Poly::one(n);
    };
    let c = gcd(&ca, &cb);
    let g = match prs_gcd(pa, pb, v) {
        Some(g) => g,
        None => return Poly::one(n),
    };
    g.mul(&c).monic()
}

fn pp_in(p: &Poly, v: usize) -> Option<Poly> {
    let c = p.content_in(v);
    p.div_exact(&c)
}

/// GCD of two polynomials primitive in v, by the primitive PRS.
fn prs_gcd(a: Poly, b: Poly, v: usize) -> Option<Poly> {
    let (mut f, mut g) = if a.degree_in(v) >= b.degree_in(v) {
        (a, b)
    } else {
        (b, a)
    };
    let n = f.n;
    for _ in 0..1000 {
        let r = prem(&f, &g, v);
        if r.is_zero() {
            return pp_in(&g, v).map(|p| p.monic());
        }
        if r.degree_in(v) == 0 {
            return Some(Poly::one(n));
        }
        f = g;
        g = pp_in(&r, v)?.monic();
    }
    None
}

/// Pseudo-remainder of f by g in v (up to a constant factor).
fn prem(f: &Poly, g: &Poly, v: usize) -> Poly {
    let dg = g.degree_in(v);
    let lg = g.lead_in(v);
    let mut r = f.clone();
    while !r.is_zero() && r.degree_in(v) >= dg {
        let dr = r.degree_in(v);
        let lr = r.lead_in(v);
        r = r.mul(&lg).sub(&g.mul(&lr).mul_var_pow(v, dr - dg)).monic();
    }
    r
}

/// A rational function num/den: coprime, the denominator monic.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RatFunc {
    pub num: Poly,
    pub den: Poly,
}

impl RatFunc {
    pub fn zero(n: usize) -> RatFunc {
        RatFunc {
            num: Poly::zero(n),
            den: Poly::one(n),
        }
    }
    pub fn one(n: usize) -> RatFunc {
        RatFunc::constant(n, Q::one())
    }
    pub fn constant(n: usize, c: Q) -> RatFunc {
        RatFunc {
            num: Poly::constant(n, c),
            den: Poly::one(n),
        }
    }
    pub fn var(n: usize, i: usize) -> RatFunc {
        RatFunc {
            num: Poly::var(n, i),
            den: Poly::one(n),
        }
    }
    pub fn from_poly(p: Poly) -> RatFunc {
        let n = p.n;
        RatFunc {
            num: p,
            den: Poly::one(n),
        }
    }
    /// num/den reduced; None when den is zero.
    pub fn new(num: Poly, den: Poly) -> Option<RatFunc> {
        if den.is_zero() {
            return None;
        }
        Some(RatFunc::reduce(num, den))
    }

    fn reduce(num: Poly, den: Poly) -> RatFunc {
        let n = num.n.max(den.n);
        if num.is_zero() {
            return RatFunc::zero(n);
        }
        if let Some(c) = den.as_constant() {
            return RatFunc {
                num: num.scale(&c.recip()),
                den: Poly::one(n),
            };
        }
        let g = gcd(&num, &den);
        let (num, den) = if g.is_one() {
            (num, den)
        } else {
            match (num.div_exact(&g), den.div_exact(&g)) {
                (Some(a), Some(b)) => (a, b),
                _ => (num, den),
            }
        };
        let lc = den.lead_coeff().recip();
        RatFunc {
            num: num.scale(&lc),
            den: den.scale(&lc),
        }
    }

    pub fn nvars(&self) -> usize {
        self.num.n
    }
    pub fn is_zero(&self) -> bool {
        self.num.is_zero()
    }
    pub fn as_constant(&self) -> Option<Q> {
        if self.den.is_one() {
            self.num.as_constant()
        } else {
            None
        }
    }
    pub fn uses_var(&self, v: usize) -> bool {
        self.num.uses_var(v) || self.den.uses_var(v)
    }

    pub fn add(&self, o: &RatFunc) -> RatFunc {
        if self.is_zero() {
            return o.clone();
        }
        if o.is_zero() {
            return self.clone();
        }
        if self.den == o.den {
            return RatFunc::reduce(self.num.add(&o.num), self.den.clone());
        }
        let num = self.num.mul(&o.den).add(&o.num.mul(&self.den));
        RatFunc::reduce(num, self.den.mul(&o.den))
    }
    pub fn sub(&self, o: &RatFunc) -> RatFunc {
        self.add(&o.neg())
    }
    pub fn neg(&self) -> RatFunc {
        RatFunc {
            num: self.num.neg(),
            den: self.den.clone(),
        }
    }
    pub fn mul(&self, o: &RatFunc) -> RatFunc {
        if self.is_zero() || o.is_zero() {
            return RatFunc::zero(self.nvars());
        }
        if self.den.is_one() && o.den.is_one() {
            return RatFunc::from_poly(self.num.mul(&o.num));
        }
        // Cross-cancel first, which keeps the factors small.
        let g1 = gcd(&self.num, &o.den);
        let g2 = gcd(&o.num, &self.den);
        let d = |a: &Poly, g: &Poly| a.div_exact(g).unwrap_or_else(|| a.clone());
        let (a, bd) = if g1.is_one() {
            (self.num.clone(), o.den.clone())
        } else {
            (d(&self.num, &g1), d(&o.den, &g1))
        };
        let (b, ad) = if g2.is_one() {
            (o.num.clone(), self.den.clone())
        } else {
            (d(&o.num, &g2), d(&self.den, &g2))
        };
        RatFunc::reduce(a.mul(&b), ad.mul(&bd))
    }
    pub fn scale(&self, c: &Q) -> RatFunc {
        if c.is_zero() {
            return RatFunc::zero(self.nvars());
        }
        RatFunc {
            num: self.num.scale(c),
            den: self.den.clone(),
        }
    }
    pub fn inv(&self) -> Option<RatFunc> {
        RatFunc::new(self.den.clone(), self.num.clone())
    }
    pub fn div(&self, o: &RatFunc) -> Option<RatFunc> {
        Some(self.mul(&o.inv()?))
    }
    pub fn powi(&self, k: i32) -> Option<RatFunc> {
        let base = if k < 0 { self.inv()? } else { self.clone() };
        let e = k.unsigned_abs();
        Some(RatFunc {
            num: base.num.pow(e),
            den: base.den.pow(e),
        })
    }
    pub fn deriv(&self, v: usize) -> RatFunc {
        if !self.uses_var(v) {
            return RatFunc::zero(self.nvars());
        }
        let num = self
            .num
            .deriv(v)
            .mul(&self.den)
            .sub(&self.num.mul(&self.den.deriv(v)));
        RatFunc::reduce(num, self.den.mul(&self.den))
    }
    pub fn eval_q(&self, x: &[Q]) -> Option<Q> {
        let d = self.den.eval_q(x);
        if d.is_zero() {
            return None;
        }
        Some(self.num.eval_q(x) / d)
    }
    pub fn eval_f64(&self, x: &[f64]) -> f64 {
        self.num.eval_f64(x) / self.den.eval_f64(x)
    }
}

/// Variable names for printing.
pub struct Names<'a>(pub &'a [String]);

/// A rational shown to about 6 significant digits when it is not a short
/// exact decimal or a small fraction.
pub fn fmt_q(q: &Q) -> String {
    if q.is_integer() && q.numer().bits() < 40 {
        return q.numer().to_string();
    }
    // A short exact decimal (denominator 2^a 5^b with few digits)?
    let mut d = q.denom().clone();
    let (two, five) = (BigInt::from(2), BigInt::from(5));
    let mut k2 = 0u32;
    let mut k5 = 0u32;
    while (&d % &two).is_zero() && k2 < 40 {
        d /= &two;
        k2 += 1;
    }
    while (&d % &five).is_zero() && k5 < 40 {
        d /= &five;
        k5 += 1;
    }
    if d.is_one() && k2.max(k5) <= 8 && q.numer().bits() < 40 {
        let digits = k2.max(k5) as usize;
        return format!("{:.*}", digits, q_to_f64(q));
    }
    if q.denom().bits() <= 10 && q.numer().bits() < 30 {
        return format!("{}/{}", q.numer(), q.denom());
    }
    fmt_sig(q_to_f64(q))
}

pub use crate::ir::print::fmt_sig;

impl Poly {
    /// Readable form: `2*k_p*m + b - 1/3`, terms in descending order.
    pub fn fmt(&self, names: &Names) -> String {
        if self.is_zero() {
            return "0".into();
        }
        let mut o = String::new();
        for (i, (m, c)) in self.terms.iter().enumerate() {
            let neg = c.is_negative();
            let a = c.abs();
            if i == 0 {
                if neg {
                    o.push('-');
                }
            } else {
                o.push_str(if neg { " - " } else { " + " });
            }
            let mono = fmt_mono(m, names);
            if mono.is_empty() {
                o.push_str(&fmt_q(&a));
            } else if a.is_one() {
                o.push_str(&mono);
            } else {
                let _ = write!(o, "{}*{}", fmt_q(&a), mono);
            }
        }
        o
    }
}

fn fmt_mono(m: &[u32], names: &Names) -> String {
    let mut parts = Vec::new();
    for (v, &e) in m.iter().enumerate() {
        if e == 0 {
            continue;
        }
        let name = names.0.get(v).map(String::as_str).unwrap_or("?");
        if e == 1 {
            parts.push(name.to_string());
        } else {
            parts.push(format!("{name}^{e}"));
        }
    }
    parts.join("*")
}

impl RatFunc {
    /// Readable form, e.g. `(k_p + k_s)/m`, `-1/(b*m)`.
    pub fn fmt(&self, names: &Names) -> String {
        if self.den.is_one() {
            return self.num.fmt(names);
        }
        // Show the denominator with integer coefficients when that is simpler.
        let (f, den) = self.den.primitive_integer();
        let num = self.num.scale(&f.recip());
        let ns = num.fmt(names);
        let ds = den.fmt(names);
        let num_s = if num.terms.len() > 1 {
            format!("({ns})")
        } else {
            ns
        };
        let den_s = if den.terms.len() > 1 || ds.contains('*') {
            format!("({ds})")
        } else {
            ds
        };
        format!("{num_s}/{den_s}")
    }
}

/// The expression parser, for tests and linear systems written by hand.
#[cfg(test)]
mod parse;
#[cfg(test)]
pub use parse::parse_ratfunc;

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn gcd_cancels_common_factors() {
        let n = names(&["x", "y", "s"]);
        let a = parse_ratfunc("(x + y) * (s + x) * (s - 2)", &n)
            .unwrap()
            .num;
        let b = parse_ratfunc("(s + x) * (x - y) * (s - 2)^2", &n)
            .unwrap()
            .num;
        let g = gcd(&a, &b);
        let want = parse_ratfunc("(s + x) * (s - 2)", &n).unwrap().num.monic();
        assert_eq!(g, want);
        let r = RatFunc::new(a, b).unwrap();
        assert_eq!(r.fmt(&Names(&n)), "(x + y)/(x*s - 2*x - y*s + 2*y)");
    }

    #[test]
    fn rational_recovery() {
        assert_eq!(rational_from_f64(285.0 * 0.001), Some(q_frac(57, 200)));
        assert_eq!(rational_from_f64(1.0 / 3.0), Some(q_frac(1, 3)));
        assert_eq!(rational_from_f64(-9.81), Some(q_frac(-981, 100)));
        let pi = rational_from_f64(std::f64::consts::PI).unwrap();
        assert!((q_to_f64(&pi) - std::f64::consts::PI).abs() < 1e-13);
    }

    #[test]
    fn derivative_and_printing() {
        let n = names(&["k_p", "k_s", "m"]);
        let r = parse_ratfunc("(k_p + k_s)/m", &n).unwrap();
        assert_eq!(r.fmt(&Names(&n)), "(k_p + k_s)/m");
        let d = r.deriv(2);
        assert_eq!(d.fmt(&Names(&n)), "(-k_p - k_s)/m^2");
        let x = [q_int(1), q_int(2), q_int(3)];
        assert_eq!(d.eval_q(&x), Some(q_frac(-3, 9)));
    }
}
