//! Groebner bases (Buchberger's algorithm with the normal selection
//! strategy and Buchberger's two criteria) over any exact field, in the
//! graded reverse lexicographic order; ideal membership by normal forms,
//! and the minimal polynomial of a variable modulo an ideal by linear
//! algebra on normal forms (which works for positive-dimensional ideals as
//! long as the variable is algebraic over the field modulo the ideal).
//!
//! Hand-written: the Rust crates for Groebner bases are unmaintained
//! experiments or bind to C libraries (Singular, msolve) that are not on
//! a stock machine; the systems here have a few variables and low degrees.

use super::field::Field;
use super::poly::{Mono, Poly, Q};
use std::cmp::Ordering;
use std::collections::HashMap;

/// Graded reverse lexicographic comparison.
pub fn grevlex(a: &[u32], b: &[u32]) -> Ordering {
    let da: u32 = a.iter().sum();
    let db: u32 = b.iter().sum();
    if da != db {
        return da.cmp(&db);
    }
    for i in (0..a.len()).rev() {
        if a[i] != b[i] {
            return b[i].cmp(&a[i]);
        }
    }
    Ordering::Equal
}

/// A sparse polynomial over F, terms in descending grevlex order.
#[derive(Clone, Debug, PartialEq)]
pub struct GPoly<F> {
    pub n: usize,
    pub terms: Vec<(Mono, F)>,
}

fn divides(a: &[u32], b: &[u32]) -> bool {
    a.iter().zip(b).all(|(x, y)| x <= y)
}

fn lcm(a: &[u32], b: &[u32]) -> Mono {
    a.iter().zip(b).map(|(x, y)| *x.max(y)).collect()
}

impl<F: Field> GPoly<F> {
    pub fn zero(n: usize) -> GPoly<F> {
        GPoly {
            n,
            terms: Vec::new(),
        }
    }
    pub fn from_terms(n: usize, mut terms: Vec<(Mono, F)>) -> GPoly<F> {
        terms.sort_by(|a, b| grevlex(&b.0, &a.0));
        let mut out: Vec<(Mono, F)> = Vec::with_capacity(terms.len());
        for (m, c) in terms {
            match out.last_mut() {
                Some(last) if last.0 == m => last.1 = last.1.add(&c),
                _ => out.push((m, c)),
            }
        }
        out.retain(|(_, c)| !c.is_zero());
        GPoly { n, terms: out }
    }
    /// A polynomial over Q mapped into F with `n` variables (the first
    /// `p.nvars()` are p's); None when a coefficient does not map.
    pub fn from_poly(p: &Poly, n: usize, map: impl Fn(&Q) -> Option<F>) -> Option<GPoly<F>> {
        let mut terms = Vec::with_capacity(p.terms().len());
        for (m, c) in p.terms() {
            let mut mm = m.clone();
            mm.resize(n, 0);
            terms.push((mm, map(c)?));
        }
        Some(GPoly::from_terms(n, terms))
    }
    pub fn var(n: usize, v: usize) -> GPoly<F> {
        let mut m = vec![0; n];
        m[v] = 1;
        GPoly {
            n,
            terms: vec![(m, F::one())],
        }
    }
    pub fn constant(n: usize, c: F) -> GPoly<F> {
        if c.is_zero() {
            return GPoly::zero(n);
        }
        GPoly {
            n,
            terms: vec![(vec![0; n], c)],
        }
    }
    pub fn is_zero(&self) -> bool {
        self.terms.is_empty()
    }
    pub fn is_constant(&self) -> bool {
        self.terms.len() == 1 && self.terms[0].0.iter().all(|&e| e == 0)
    }
    pub fn lm(&self) -> &[u32] {
        &self.terms[0].0
    }
    pub fn monic(mut self) -> GPoly<F> {
        if let Some((_, c)) = self.terms.first() {
            let inv = c.inv();
            for t in &mut self.terms {
                t.1 = t.1.mul(&inv);
            }
        }
        self
    }
    pub fn add(&self, o: &GPoly<F>) -> GPoly<F> {
        let mut t = self.terms.clone();
        t.extend(o.terms.iter().cloned());
        GPoly::from_terms(self.n, t)
    }
    pub fn scale(&self, c: &F) -> GPoly<F> {
        GPoly::from_terms(
            self.n,
            self.terms
                .iter()
                .map(|(m, k)| (m.clone(), k.mul(c)))
                .collect(),
        )
    }
    pub fn mul_var(&self, v: usize) -> GPoly<F> {
        GPoly {
            n: self.n,
            terms: self
                .terms
                .iter()
                .map(|(m, c)| {
                    let mut m = m.clone();
                    m[v] += 1;
                    (m, c.clone())
                })
                .collect(),
        }
    }

    /// self - c * x^shift * g (both sorted; the result stays sorted).
    fn sub_shifted(&self, c: &F, shift: &[u32], g: &GPoly<F>) -> GPoly<F> {
        let mut out = Vec::with_capacity(self.terms.len() + g.terms.len());
        let shifted: Vec<(Mono, F)> = g
            .terms
            .iter()
            .map(|(m, k)| (m.iter().zip(shift).map(|(a, b)| a + b).collect(), k.mul(c)))
            .collect();
        let (mut i, mut j) = (0, 0);
        while i < self.terms.len() || j < shifted.len() {
            let ord = match (self.terms.get(i), shifted.get(j)) {
                (Some(a), Some(b)) => grevlex(&a.0, &b.0),
                (Some(_), None) => Ordering::Greater,
                (None, Some(_)) => Ordering::Less,
                (None, None) => break,
            };
            match ord {
                Ordering::Greater => {
                    out.push(self.terms[i].clone());
                    i += 1;
                }
                Ordering::Less => {
                    out.push((shifted[j].0.clone(), shifted[j].1.neg()));
                    j += 1;
                }
                Ordering::Equal => {
                    let v = self.terms[i].1.sub(&shifted[j].1);
                    if !v.is_zero() {
                        out.push((self.terms[i].0.clone(), v));
                    }
                    i += 1;
                    j += 1;
                }
            }
        }
        GPoly {
            n: self.n,
            terms: out,
        }
    }
}

/// Why a basis was not computed.
#[derive(Clone, Debug, PartialEq)]
pub enum GbError {
    /// More work than the limit allows.
    TooLarge,
}

/// The normal form of f modulo a basis (full reduction).
pub fn normal_form<F: Field>(f: &GPoly<F>, g: &[GPoly<F>]) -> GPoly<F> {
    let mut p = f.clone();
    let mut rem: Vec<(Mono, F)> = Vec::new();
    while let Some((m, c)) = p.terms.first().cloned() {
        match g.iter().find(|h| divides(h.lm(), &m)) {
            Some(h) => {
                let shift: Mono = m.iter().zip(h.lm()).map(|(a, b)| a - b).collect();
                let coef = c.mul(&h.terms[0].1.inv());
                p = p.sub_shifted(&coef, &shift, h);
            }
            None => {
                rem.push((m, c));
                p.terms.remove(0);
            }
        }
    }
    GPoly { n: f.n, terms: rem }
}

/// A reduced Groebner basis of the ideal generated by `input`.
/// `max_pairs` bounds the S-polynomials reduced.
pub fn groebner<F: Field>(input: &[GPoly<F>], max_pairs: usize) -> Result<Vec<GPoly<F>>, GbError> {
    let mut g: Vec<GPoly<F>> = Vec::new();
    for p in input {
        let r = normal_form(p, &g);
        if !r.is_zero() {
            g.push(r.monic());
        }
    }
    // Each pair with the lcm of its leading monomials, computed once.
    let mut pairs: Vec<(Mono, usize, usize)> = Vec::new();
    for j in 0..g.len() {
        for i in 0..j {
            pairs.push((lcm(g[i].lm(), g[j].lm()), i, j));
        }
    }
    let mut done: std::collections::HashSet<(usize, usize)> = Default::default();
    let mut count = 0usize;
    while !pairs.is_empty() {
        if g.iter().any(|p| p.is_constant()) {
            break;
        }
        // Normal strategy: the pair with the smallest lcm.
        let k = (0..pairs.len())
            .min_by(|&a, &b| grevlex(&pairs[a].0, &pairs[b].0))
            .unwrap_or(0);
        let (l, i, j) = pairs.swap_remove(k);
        done.insert((i, j));
        let (li, lj) = (g[i].lm().to_vec(), g[j].lm().to_vec());
        // Product criterion: coprime leading monomials reduce to zero.
        if li.iter().zip(&lj).all(|(a, b)| *a == 0 || *b == 0) {
            continue;
        }
        // Chain criterion.
        let key = |a: usize, b: usize| if a < b { (a, b) } else { (b, a) };
        if (0..g.len()).any(|t| {
            t != i
                && t != j
                && divides(g[t].lm(), &l)
                && done.contains(&key(i, t))
                && done.contains(&key(j, t))
        }) {
            continue;
        }
        count += 1;
        if count > max_pairs {
            return Err(GbError::TooLarge);
        }
        let si: Mono = l.iter().zip(&li).map(|(a, b)| a - b).collect();
        let sj: Mono = l.iter().zip(&lj).map(|(a, b)| a - b).collect();
        let zero = GPoly::zero(g[i].n);
        let a = zero.sub_shifted(&F::one().neg(), &si, &g[i]);
        let s = a.sub_shifted(&F::one(), &sj, &g[j]);
        let h = normal_form(&s, &g);
        if !h.is_zero() {
            let idx = g.len();
            g.push(h.monic());
            for t in 0..idx {
                pairs.push((lcm(g[t].lm(), g[idx].lm()), t, idx));
            }
        }
    }
    if let Some(c) = g.iter().find(|p| p.is_constant()) {
        return Ok(vec![c.clone().monic()]);
    }
    // Minimal, then reduced.
    let mut min: Vec<GPoly<F>> = Vec::new();
    for (k, p) in g.iter().enumerate() {
        let redundant = g
            .iter()
            .enumerate()
            .any(|(t, q)| t != k && divides(q.lm(), p.lm()) && (q.lm() != p.lm() || t < k));
        if !redundant {
            min.push(p.clone());
        }
    }
    let mut out = Vec::with_capacity(min.len());
    for k in 0..min.len() {
        let others: Vec<GPoly<F>> = min
            .iter()
            .enumerate()
            .filter(|(t, _)| *t != k)
            .map(|(_, p)| p.clone())
            .collect();
        let lead = GPoly {
            n: min[k].n,
            terms: vec![min[k].terms[0].clone()],
        };
        let tail = GPoly {
            n: min[k].n,
            terms: min[k].terms[1..].to_vec(),
        };
        let r = normal_form(&tail, &others);
        out.push(lead.add(&r).monic());
    }
    out.sort_by(|a, b| grevlex(b.lm(), a.lm()));
    Ok(out)
}

/// True when the basis is {1}: no solution.
pub fn is_unit<F: Field>(g: &[GPoly<F>]) -> bool {
    g.iter().any(|p| p.is_constant())
}

/// The monic polynomial of least degree in variable v alone that lies in
/// the ideal (coefficients from degree 0 up), found among degrees up to
/// `max_deg`; None when there is none that low.
pub fn min_poly<F: Field>(g: &[GPoly<F>], v: usize, max_deg: usize) -> Option<Vec<F>> {
    let n = g.first().map(|p| p.n)?;
    // Echelon basis of the normal forms seen so far, with the combination
    // of powers of v each one is.
    struct Row<F> {
        pivot: Mono,
        vec: HashMap<Mono, F>,
        combo: Vec<F>,
    }
    let mut rows: Vec<Row<F>> = Vec::new();
    let mut power = normal_form(&GPoly::constant(n, F::one()), g);
    for k in 0..=max_deg {
        if k > 0 {
            power = normal_form(&power.mul_var(v), g);
        }
        let mut w: HashMap<Mono, F> = power.terms.iter().cloned().collect();
        let mut combo = vec![F::zero(); k + 1];
        combo[k] = F::one();
        for r in &rows {
            let Some(f) = w.get(&r.pivot).cloned() else {
                continue;
            };
            if f.is_zero() {
                continue;
            }
            for (m, c) in &r.vec {
                let e = w.entry(m.clone()).or_insert_with(F::zero);
                *e = e.sub(&f.mul(c));
            }
            for (i, c) in r.combo.iter().enumerate() {
                combo[i] = combo[i].sub(&f.mul(c));
            }
        }
        w.retain(|_, c| !c.is_zero());
        if w.is_empty() {
            return Some(combo);
        }
        let pivot = w
            .keys()
            .max_by(|a, b| grevlex(a, b))
            .cloned()
            .unwrap_or_default();
        let inv = w[&pivot].inv();
        for c in w.values_mut() {
            *c = c.mul(&inv);
        }
        for c in combo.iter_mut() {
            *c = c.mul(&inv);
        }
        rows.push(Row {
            pivot,
            vec: w,
            combo,
        });
    }
    None
}

#[cfg(test)]
mod tests {
    use super::super::field::Fp;
    use super::*;

    fn p(n: usize, terms: &[(&[u32], i64)]) -> GPoly<Fp> {
        GPoly::from_terms(
            n,
            terms
                .iter()
                .map(|(m, c)| (m.to_vec(), Fp::from_i64(*c)))
                .collect(),
        )
    }

    #[test]
    fn circle_and_line() {
        // x^2 + y^2 - 25, x - y - 1: solutions (4, 3) and (-3, -4).
        let f = p(2, &[(&[2, 0], 1), (&[0, 2], 1), (&[0, 0], -25)]);
        let h = p(2, &[(&[1, 0], 1), (&[0, 1], -1), (&[0, 0], -1)]);
        let g = groebner(&[f, h], 1000).unwrap();
        let mx = min_poly(&g, 0, 8).unwrap();
        // (x - 4)(x + 3) = x^2 - x - 12
        assert_eq!(mx, vec![Fp::from_i64(-12), Fp::from_i64(-1), Fp::one()]);
    }

    #[test]
    fn positive_dimensional_ideal() {
        // x*y - 6, z - 2: z is determined, x and y are not.
        let f = p(3, &[(&[1, 1, 0], 1), (&[0, 0, 0], -6)]);
        let h = p(3, &[(&[0, 0, 1], 1), (&[0, 0, 0], -2)]);
        let g = groebner(&[f, h], 1000).unwrap();
        assert_eq!(
            min_poly(&g, 2, 6).unwrap(),
            vec![Fp::from_i64(-2), Fp::one()]
        );
        assert!(min_poly(&g, 0, 6).is_none());
    }
}
