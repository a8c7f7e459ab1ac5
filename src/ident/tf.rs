//! Transfer functions of a linear model in descriptor form E x' = A x + B u,
//! H(s) = C (sE - A)^-1 B + D, and initial-condition responses
//! C (sE - A)^-1 E x0, exact: with P = sE - A, C P^-1 b = -det[P b; C 0] / det P
//! (a bordered determinant), both determinants of polynomial matrices by
//! fraction-free (Bareiss) elimination, so that neither E nor P is ever
//! inverted over the rational functions. Common factors of numerator and
//! denominator in s are then cancelled by a multivariate GCD in
//! (parameters, s), which is only computed when the numerator and
//! denominator, evaluated modulo a prime at a random parameter point, share
//! a factor in s; the denominator is made monic in s.

use super::field::{Fp, Rng, poly_mod};
use super::linearise::Linear;
use super::poly::{Poly, Q, RatFunc};

/// One response, normalised: num(s) / den(s) with den monic.
#[derive(Clone, Debug)]
pub struct Tf {
    /// The input, or None for the response to the initial condition.
    pub input: Option<String>,
    pub output: String,
    /// Coefficients of s^0, s^1, ... (rational in the parameters).
    pub num: Vec<RatFunc>,
    /// Coefficients of s^0 .. s^order, the last 1.
    pub den: Vec<RatFunc>,
    /// Order of the state space (before cancellation).
    pub full_order: usize,
    /// The factor of numerator and denominator cancelled (in s and the
    /// parameters), when it has s in it.
    pub cancelled: Option<Poly>,
}

impl Tf {
    pub fn order(&self) -> usize {
        self.den.len().saturating_sub(1)
    }
    pub fn is_zero(&self) -> bool {
        self.num.iter().all(|c| c.is_zero())
    }
    /// The coefficients that data can determine, named as in the thesis:
    /// den = s^n + alpha_1 s^(n-1) + ... + alpha_n, num = beta_1 s^m + ... +
    /// beta_(m+1).
    pub fn named_coefficients(&self) -> Vec<(String, usize, RatFunc)> {
        let mut out = Vec::new();
        let m = self.num.len().saturating_sub(1);
        for (k, c) in self.num.iter().enumerate().rev() {
            out.push((format!("beta_{}", m - k + 1), k, c.clone()));
        }
        let n = self.order();
        for (k, c) in self.den.iter().enumerate().rev().skip(1) {
            out.push((format!("alpha_{}", n - k), k, c.clone()));
        }
        out
    }
}

fn mat_mul(a: &[Vec<RatFunc>], b: &[Vec<RatFunc>]) -> Vec<Vec<RatFunc>> {
    let n = a.len();
    let m = b.first().map(|r| r.len()).unwrap_or(0);
    let k = b.len();
    let nv = a
        .first()
        .and_then(|r| r.first())
        .map(|x| x.nvars())
        .unwrap_or(1);
    let mut out = vec![vec![RatFunc::zero(nv); m]; n];
    for i in 0..n {
        for j in 0..m {
            let mut acc = RatFunc::zero(nv);
            for t in 0..k {
                if a[i][t].is_zero() || b[t][j].is_zero() {
                    continue;
                }
                acc = acc.add(&a[i][t].mul(&b[t][j]));
            }
            out[i][j] = acc;
        }
    }
    out
}

/// The n x n identity matrix over rational functions in nv variables.
pub fn identity(n: usize, nv: usize) -> Vec<Vec<RatFunc>> {
    (0..n)
        .map(|i| {
            (0..n)
                .map(|j| {
                    if i == j {
                        RatFunc::one(nv)
                    } else {
                        RatFunc::zero(nv)
                    }
                })
                .collect()
        })
        .collect()
}

/// adj(sI - A) = sum_k M_k s^(n-k) and det(sI - A) = s^n + sum_k a_k s^(n-k).
pub fn faddeev(a: &[Vec<RatFunc>], nv: usize) -> (Vec<Vec<Vec<RatFunc>>>, Vec<RatFunc>) {
    let n = a.len();
    let ident = identity(n, nv);
    let mut ms: Vec<Vec<Vec<RatFunc>>> = Vec::with_capacity(n);
    let mut coeffs: Vec<RatFunc> = Vec::with_capacity(n);
    let mut m = ident.clone();
    for k in 1..=n {
        if k > 1 {
            let prev = coeffs[k - 2].clone();
            m = mat_mul(a, &m);
            for (i, row) in m.iter_mut().enumerate() {
                row[i] = row[i].add(&prev);
            }
        }
        let am = mat_mul(a, &m);
        let mut tr = RatFunc::zero(nv);
        for (i, row) in am.iter().enumerate() {
            tr = tr.add(&row[i]);
        }
        let ak = tr.scale(&(-Q::new(1.into(), (k as i64).into())));
        ms.push(m.clone());
        coeffs.push(ak);
    }
    (ms, coeffs)
}

/// sum_k c_k s^k as one rational function in (parameters, s).
fn poly_in_s(coeffs: &[RatFunc], s: usize, nv: usize) -> RatFunc {
    let mut acc = RatFunc::zero(nv);
    for (k, c) in coeffs.iter().enumerate() {
        if c.is_zero() {
            continue;
        }
        let sk = RatFunc::from_poly(Poly::var(nv, s).pow(k as u32));
        acc = acc.add(&c.mul(&sk));
    }
    acc
}

/// Normalises num(s)/den(s) (each a rational function of parameters and s).
fn normalise(
    input: Option<String>,
    output: String,
    num: RatFunc,
    den: RatFunc,
    s: usize,
    full_order: usize,
) -> Tf {
    let nv = num.nvars();
    // Clear the parameter denominators: N/D with N, D polynomials.
    let np = num.num.mul(&den.den);
    let dp = num.den.mul(&den.num);
    // A factor without s needs no GCD: each coefficient over the leading
    // one is reduced on its own below.
    let (h, cancelled) = if np.is_zero() || !may_share_s_factor(&np, &dp, s) {
        (RatFunc { num: np, den: dp }, None)
    } else {
        let g = super::poly::gcd(&np, &dp);
        let cancelled = if g.degree_in(s) > 0 {
            let c = g.content_in(s);
            g.div_exact(&c).map(|p| p.monic())
        } else {
            None
        };
        (
            RatFunc::new(np, dp).unwrap_or_else(|| RatFunc::zero(nv)),
            cancelled,
        )
    };
    if h.is_zero() {
        return Tf {
            input,
            output,
            num: vec![],
            den: vec![RatFunc::one(nv)],
            full_order,
            // Nothing cancels in zero: the input does not reach the output.
            cancelled: None,
        };
    }
    let lc = RatFunc::from_poly(h.den.lead_in(s));
    let split = |p: &Poly| -> Vec<RatFunc> {
        p.coeffs_in(s)
            .into_iter()
            .map(|c| {
                RatFunc::from_poly(c)
                    .div(&lc)
                    .unwrap_or_else(|| RatFunc::zero(nv))
            })
            .collect()
    };
    let mut nums = split(&h.num);
    while nums.last().is_some_and(|c| c.is_zero()) && nums.len() > 1 {
        nums.pop();
    }
    Tf {
        input,
        output,
        num: nums,
        den: split(&h.den),
        full_order,
        cancelled,
    }
}

/// Whether a and b can have a common factor of positive degree in s: their
/// GCD at a random point of the other variables (mod 2^61 - 1) bounds the
/// true one's degree in s from above when the leading coefficients in s do
/// not vanish there, so "no" is exact; "yes" (or a vanishing leading
/// coefficient) sends the pair to the full GCD.
fn may_share_s_factor(a: &Poly, b: &Poly, s: usize) -> bool {
    if a.degree_in(s) == 0 || b.degree_in(s) == 0 {
        return false;
    }
    let mut rng = Rng::new(0x7466_5f67_6364 ^ a.terms().len() as u64);
    let x: Vec<Fp> = (0..a.nvars()).map(|_| rng.fp()).collect();
    let at =
        |p: &Poly| -> Option<Vec<Fp>> { p.coeffs_in(s).iter().map(|c| poly_mod(c, &x)).collect() };
    let (Some(ua), Some(ub)) = (at(a), at(b)) else {
        return true;
    };
    if ua.last().is_none_or(|c| c.is_zero()) || ub.last().is_none_or(|c| c.is_zero()) {
        return true;
    }
    let g = super::verdict::uni_gcd(&ua, &ub);
    g.len() > 1
}

/// The determinant of a square polynomial matrix by Bareiss's fraction-free
/// elimination: every division is exact (None if one is not, which the
/// algorithm rules out). Pivots with the fewest terms keep the minors small.
pub fn det(mut m: Vec<Vec<Poly>>, nv: usize) -> Option<Poly> {
    let n = m.len();
    let mut negate = false;
    let mut prev = Poly::one(nv);
    for k in 0..n {
        let Some(p) = (k..n)
            .filter(|&r| !m[r][k].is_zero())
            .min_by_key(|&r| m[r][k].terms().len())
        else {
            return Some(Poly::zero(nv));
        };
        if p != k {
            m.swap(p, k);
            negate = !negate;
        }
        for i in k + 1..n {
            for j in k + 1..n {
                let v = m[i][j].mul(&m[k][k]).sub(&m[i][k].mul(&m[k][j]));
                m[i][j] = if prev.is_one() {
                    v
                } else {
                    v.div_exact(&prev)?
                };
            }
            m[i][k] = Poly::zero(nv);
        }
        prev = m[k][k].clone();
    }
    let d = if n == 0 {
        Poly::one(nv)
    } else {
        m[n - 1][n - 1].clone()
    };
    Some(if negate { d.neg() } else { d })
}

fn lcm(a: &Poly, b: &Poly) -> Poly {
    if a.is_constant() {
        return b.clone();
    }
    if b.is_constant() {
        return a.clone();
    }
    let g = super::poly::gcd(a, b);
    a.mul(b).div_exact(&g).unwrap_or_else(|| a.mul(b))
}

/// Each row times the lcm of the denominators in it: a polynomial row.
fn clear_row(row: &[RatFunc], nv: usize) -> Vec<Poly> {
    let mut l = Poly::one(nv);
    for v in row {
        l = lcm(&l, &v.den);
    }
    row.iter()
        .map(|v| {
            v.num
                .mul(&l)
                .div_exact(&v.den)
                .unwrap_or_else(|| Poly::zero(nv))
        })
        .collect()
}

/// Every input-to-output transfer function and, when the start differs
/// from the operating point, every output's initial-condition response.
pub fn transfer_functions(lin: &Linear, nv: usize, s: usize) -> Vec<Tf> {
    descriptor_responses(lin, nv, s).unwrap_or_else(|| faddeev_responses(lin, nv, s))
}

/// The responses from determinants of P = sE - A (see the module doc).
fn descriptor_responses(lin: &Linear, nv: usize, s: usize) -> Option<Vec<Tf>> {
    let n = lin.a.len();
    let e = lin.e.clone().unwrap_or_else(|| identity(n, nv));
    let sv = RatFunc::var(nv, s);
    // Columns driven: B's, then E x0.
    let mut cols: Vec<(Option<String>, Vec<RatFunc>)> = lin
        .input_names
        .iter()
        .enumerate()
        .map(|(j, u)| {
            (
                Some(u.clone()),
                lin.b.iter().map(|r| r[j].clone()).collect(),
            )
        })
        .collect();
    if let Some(x0) = &lin.x0 {
        let ex0 = (0..n)
            .map(|i| {
                (0..n).fold(RatFunc::zero(nv), |acc, j| {
                    if e[i][j].is_zero() || x0[j].is_zero() {
                        acc
                    } else {
                        acc.add(&e[i][j].mul(&x0[j]))
                    }
                })
            })
            .collect();
        cols.push((None, ex0));
    }
    // [P | cols], each row cleared of its denominators by one multiplier,
    // which det P and every bordered determinant share.
    let rows: Vec<Vec<Poly>> = (0..n)
        .map(|i| {
            let mut row: Vec<RatFunc> =
                (0..n).map(|j| sv.mul(&e[i][j]).sub(&lin.a[i][j])).collect();
            row.extend(cols.iter().map(|(_, c)| c[i].clone()));
            clear_row(&row, nv)
        })
        .collect();
    let p: Vec<Vec<Poly>> = rows.iter().map(|r| r[..n].to_vec()).collect();
    let det_p = det(p.clone(), nv)?;
    let mut out = Vec::new();
    for (o, oname) in lin.output_names.iter().enumerate() {
        let mut crow = lin.c[o].clone();
        crow.extend(lin.d[o].iter().cloned());
        let cp = clear_row(&crow, nv);
        let lc = {
            let mut l = Poly::one(nv);
            for v in &crow {
                l = lcm(&l, &v.den);
            }
            l
        };
        let den = RatFunc::from_poly(lc.mul(&det_p));
        for (j, (input, _)) in cols.iter().enumerate() {
            let mut m: Vec<Vec<Poly>> = rows
                .iter()
                .zip(&p)
                .map(|(r, pr)| {
                    let mut v = pr.clone();
                    v.push(r[n + j].clone());
                    v
                })
                .collect();
            let mut last = cp[..n].to_vec();
            last.push(Poly::zero(nv));
            m.push(last);
            let bordered = det(m, nv)?;
            // H = D - det[P b; C 0] / (lc det P), D = cp[n + j] / lc.
            let mut num = RatFunc::from_poly(bordered.neg());
            if let Some(dj) = cp.get(n + j).filter(|_| input.is_some())
                && !dj.is_zero()
            {
                num = num.add(&RatFunc::from_poly(dj.mul(&det_p)));
            }
            out.push(normalise(
                input.clone(),
                oname.clone(),
                num,
                den.clone(),
                s,
                n,
            ));
        }
    }
    Some(out)
}

/// The responses by the Faddeev-LeVerrier recursion on E^-1 A (the
/// fallback should a Bareiss division fail).
fn faddeev_responses(lin: &Linear, nv: usize, s: usize) -> Vec<Tf> {
    let std;
    let lin = match &lin.e {
        Some(e) => {
            std = standard_form(lin, e);
            &std
        }
        None => lin,
    };
    let n = lin.a.len();
    let (ms, a) = faddeev(&lin.a, nv);
    // det(sI - A) coefficients from s^0 up.
    let mut det_c: Vec<RatFunc> = a.iter().rev().cloned().collect();
    det_c.push(RatFunc::one(nv));
    let det = poly_in_s(&det_c, s, nv);
    let mut out = Vec::new();
    // C M_k v for each M_k, as the coefficient of s^(n-k).
    let response = |row: &[RatFunc], v: &[RatFunc]| -> Vec<RatFunc> {
        let mut cs = vec![RatFunc::zero(nv); n.max(1)];
        for (k, m) in ms.iter().enumerate() {
            let mut acc = RatFunc::zero(nv);
            for i in 0..n {
                if row[i].is_zero() {
                    continue;
                }
                for j in 0..n {
                    if m[i][j].is_zero() || v[j].is_zero() {
                        continue;
                    }
                    acc = acc.add(&row[i].mul(&m[i][j]).mul(&v[j]));
                }
            }
            cs[n - 1 - k] = acc;
        }
        cs
    };
    for (o, oname) in lin.output_names.iter().enumerate() {
        for (j, iname) in lin.input_names.iter().enumerate() {
            let bj: Vec<RatFunc> = lin.b.iter().map(|r| r[j].clone()).collect();
            let mut num = poly_in_s(&response(&lin.c[o], &bj), s, nv);
            let dj = &lin.d[o][j];
            if !dj.is_zero() {
                num = num.add(&dj.mul(&det));
            }
            out.push(normalise(
                Some(iname.clone()),
                oname.clone(),
                num,
                det.clone(),
                s,
                n,
            ));
        }
        if let Some(x0) = &lin.x0 {
            let num = poly_in_s(&response(&lin.c[o], x0), s, nv);
            out.push(normalise(None, oname.clone(), num, det.clone(), s, n));
        }
    }
    out
}

/// E^-1 A, E^-1 B, x0 unchanged (Gauss-Jordan over rational functions).
fn standard_form(lin: &Linear, e: &[Vec<RatFunc>]) -> Linear {
    let Some(inv) = invert(e) else {
        return lin.clone();
    };
    let mut out = lin.clone();
    out.a = mat_mul(&inv, &lin.a);
    out.b = if lin.b.first().is_some_and(|r| !r.is_empty()) {
        mat_mul(&inv, &lin.b)
    } else {
        lin.b.clone()
    };
    out.e = None;
    out
}

/// Inverse of a small matrix of rational functions (Gauss-Jordan).
pub fn invert(m: &[Vec<RatFunc>]) -> Option<Vec<Vec<RatFunc>>> {
    let n = m.len();
    if n == 0 {
        return Some(Vec::new());
    }
    let nv = m[0][0].nvars();
    let mut a: Vec<Vec<RatFunc>> = m.to_vec();
    let mut inv = identity(n, nv);
    for col in 0..n {
        let p = (col..n).find(|&r| !a[r][col].is_zero())?;
        a.swap(col, p);
        inv.swap(col, p);
        let piv = a[col][col].inv()?;
        for j in 0..n {
            a[col][j] = a[col][j].mul(&piv);
            inv[col][j] = inv[col][j].mul(&piv);
        }
        for r in 0..n {
            if r == col || a[r][col].is_zero() {
                continue;
            }
            let f = a[r][col].clone();
            for j in 0..n {
                a[r][j] = a[r][j].sub(&f.mul(&a[col][j]));
                inv[r][j] = inv[r][j].sub(&f.mul(&inv[col][j]));
            }
        }
    }
    Some(inv)
}

/// The characteristic polynomial's coefficients (for tests).
pub fn characteristic(a: &[Vec<RatFunc>], nv: usize) -> Vec<RatFunc> {
    let (_, c) = faddeev(a, nv);
    let mut v: Vec<RatFunc> = c.into_iter().rev().collect();
    v.push(RatFunc::one(nv));
    v
}

#[cfg(test)]
mod tests {
    use super::super::poly::{Names, parse_ratfunc};
    use super::*;

    fn rf(s: &str, names: &[String]) -> RatFunc {
        parse_ratfunc(s, names).unwrap()
    }

    #[test]
    fn second_order_and_cancellation() {
        let names: Vec<String> = ["k", "b", "m", "q", "s"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let nv = names.len();
        let z = || RatFunc::zero(nv);
        // A mass-spring-damper and a decoupled first-order state that the
        // output does not see: its pole cancels.
        let lin = Linear {
            state_names: vec!["x".into(), "v".into(), "w".into()],
            input_names: vec!["u".into()],
            output_names: vec!["x".into()],
            a: vec![
                vec![z(), rf("1", &names), z()],
                vec![rf("-k/m", &names), rf("-b/m", &names), z()],
                vec![z(), z(), rf("-q", &names)],
            ],
            b: vec![vec![z()], vec![rf("1/m", &names)], vec![rf("1", &names)]],
            c: vec![vec![rf("1", &names), z(), z()]],
            d: vec![vec![z()]],
            x0: None,
            e: None,
            delays: vec![None],
            side: None,
        };
        // The same system in descriptor form, m x'' = -k x - b x' + u: the
        // same transfer function without inverting E.
        let desc = Linear {
            e: Some(vec![
                vec![rf("1", &names), z(), z()],
                vec![z(), rf("m", &names), z()],
                vec![z(), z(), rf("1", &names)],
            ]),
            a: vec![
                vec![z(), rf("1", &names), z()],
                vec![rf("-k", &names), rf("-b", &names), z()],
                vec![z(), z(), rf("-q", &names)],
            ],
            b: vec![vec![z()], vec![rf("1", &names)], vec![rf("1", &names)]],
            ..lin.clone()
        };
        let d = &transfer_functions(&desc, nv, 4)[0];
        let tfs = transfer_functions(&lin, nv, 4);
        assert_eq!(d.num, tfs[0].num);
        assert_eq!(d.den, tfs[0].den);
        assert_eq!(tfs.len(), 1);
        let t = &tfs[0];
        let n = Names(&names);
        assert_eq!(t.order(), 2);
        assert_eq!(t.full_order, 3);
        assert_eq!(t.cancelled.as_ref().unwrap().fmt(&n), "q + s");
        let shown: Vec<String> = t
            .named_coefficients()
            .iter()
            .map(|(name, _, c)| format!("{name} = {}", c.fmt(&n)))
            .collect();
        assert_eq!(
            shown,
            vec!["beta_1 = 1/m", "alpha_1 = b/m", "alpha_2 = k/m"]
        );
    }
}
