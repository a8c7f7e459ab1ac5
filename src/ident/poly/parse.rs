//! Rational-function expressions over named variables, parsed: the
//! tests' and hand-written linear systems' way to write coefficients.

use super::{Q, RatFunc};
use num_bigint::BigInt;
use num_traits::ToPrimitive;

/// Parses a rational-function expression over named variables: numbers
/// (decimals, integers), names, + - * / ^ (integer exponents) and
/// parentheses. For tests and linear systems written by hand.
pub fn parse_ratfunc(text: &str, names: &[String]) -> Result<RatFunc, String> {
    let toks = tokenize(text)?;
    let mut p = Parser {
        toks,
        pos: 0,
        names,
    };
    let r = p.sum()?;
    if p.pos != p.toks.len() {
        return Err(format!("`{text}`: unexpected `{:?}`", p.toks[p.pos]));
    }
    Ok(r)
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(Q),
    Name(String),
    Op(char),
}

fn tokenize(s: &str) -> Result<Vec<Tok>, String> {
    let cs: Vec<char> = s.chars().collect();
    let mut i = 0;
    let mut out = Vec::new();
    while i < cs.len() {
        let c = cs[i];
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || c == '.' {
            let st = i;
            while i < cs.len() && (cs[i].is_ascii_digit() || cs[i] == '.') {
                i += 1;
            }
            let t: String = cs[st..i].iter().collect();
            out.push(Tok::Num(parse_decimal(&t)?));
        } else if c.is_alphabetic() || c == '_' {
            let st = i;
            while i < cs.len() && (cs[i].is_alphanumeric() || cs[i] == '_') {
                i += 1;
            }
            out.push(Tok::Name(cs[st..i].iter().collect()));
        } else if "+-*/^()".contains(c) {
            out.push(Tok::Op(c));
            i += 1;
        } else {
            return Err(format!("`{s}`: unexpected character `{c}`"));
        }
    }
    Ok(out)
}

fn parse_decimal(t: &str) -> Result<Q, String> {
    let (int, frac) = t.split_once('.').unwrap_or((t, ""));
    let digits = format!("{int}{frac}");
    let num: BigInt = digits
        .parse()
        .map_err(|_| format!("`{t}` is not a number"))?;
    let den = num_traits::pow(BigInt::from(10), frac.len());
    Ok(Q::new(num, den))
}

struct Parser<'a> {
    toks: Vec<Tok>,
    pos: usize,
    names: &'a [String],
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos)
    }
    fn n(&self) -> usize {
        self.names.len()
    }
    fn sum(&mut self) -> Result<RatFunc, String> {
        let mut acc = self.product()?;
        while let Some(Tok::Op(c @ ('+' | '-'))) = self.peek().cloned() {
            self.pos += 1;
            let r = self.product()?;
            acc = if c == '+' { acc.add(&r) } else { acc.sub(&r) };
        }
        Ok(acc)
    }
    fn product(&mut self) -> Result<RatFunc, String> {
        let mut acc = self.unary()?;
        while let Some(Tok::Op(c @ ('*' | '/'))) = self.peek().cloned() {
            self.pos += 1;
            let r = self.unary()?;
            acc = if c == '*' {
                acc.mul(&r)
            } else {
                acc.div(&r).ok_or("division by zero")?
            };
        }
        Ok(acc)
    }
    fn unary(&mut self) -> Result<RatFunc, String> {
        if let Some(Tok::Op('-')) = self.peek() {
            self.pos += 1;
            return Ok(self.unary()?.neg());
        }
        self.power()
    }
    fn power(&mut self) -> Result<RatFunc, String> {
        let base = self.atom()?;
        if let Some(Tok::Op('^')) = self.peek() {
            self.pos += 1;
            let neg = matches!(self.peek(), Some(Tok::Op('-')));
            if neg {
                self.pos += 1;
            }
            match self.peek().cloned() {
                Some(Tok::Num(q)) if q.is_integer() => {
                    self.pos += 1;
                    let k = q.numer().to_i32().ok_or("exponent too large")?;
                    return base
                        .powi(if neg { -k } else { k })
                        .ok_or_else(|| "division by zero".to_string());
                }
                _ => return Err("exponents must be integers".into()),
            }
        }
        Ok(base)
    }
    fn atom(&mut self) -> Result<RatFunc, String> {
        match self.peek().cloned() {
            Some(Tok::Num(q)) => {
                self.pos += 1;
                Ok(RatFunc::constant(self.n(), q))
            }
            Some(Tok::Name(s)) => {
                self.pos += 1;
                let i = self
                    .names
                    .iter()
                    .position(|x| *x == s)
                    .ok_or_else(|| format!("unknown name `{s}`"))?;
                Ok(RatFunc::var(self.n(), i))
            }
            Some(Tok::Op('(')) => {
                self.pos += 1;
                let r = self.sum()?;
                if self.peek() != Some(&Tok::Op(')')) {
                    return Err("missing `)`".into());
                }
                self.pos += 1;
                Ok(r)
            }
            other => Err(format!("unexpected {other:?}")),
        }
    }
}
