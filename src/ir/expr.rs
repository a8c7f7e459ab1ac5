//! The expression DAG of the IR.
//!
//! Nodes are hash-consed (one node per distinct expression) and simplified
//! as they are built, so symbolic derivatives and the mechanics' repeated
//! subexpressions (sin, cos of one angle) stay small. Node ids are in
//! topological order: a node's children always have smaller ids.

use serde::{Deserialize, Serialize};
use std::collections::HashMap;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct NodeId(pub u32);

impl NodeId {
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Func {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sqrt,
    Exp,
    Ln,
    Abs,
    /// -1, 0 or 1; its derivative is taken as 0.
    Sign,
}

impl Func {
    pub fn name(self) -> &'static str {
        match self {
            Func::Sin => "sin",
            Func::Cos => "cos",
            Func::Tan => "tan",
            Func::Asin => "asin",
            Func::Acos => "acos",
            Func::Atan => "atan",
            Func::Sqrt => "sqrt",
            Func::Exp => "exp",
            Func::Ln => "ln",
            Func::Abs => "abs",
            Func::Sign => "sign",
        }
    }

    pub fn apply(self, x: f64) -> f64 {
        match self {
            Func::Sin => x.sin(),
            Func::Cos => x.cos(),
            Func::Tan => x.tan(),
            Func::Asin => x.asin(),
            Func::Acos => x.acos(),
            Func::Atan => x.atan(),
            Func::Sqrt => x.sqrt(),
            Func::Exp => x.exp(),
            Func::Ln => x.ln(),
            Func::Abs => x.abs(),
            Func::Sign => {
                if x > 0.0 {
                    1.0
                } else if x < 0.0 {
                    -1.0
                } else {
                    0.0
                }
            }
        }
    }
}

/// A leaf or an operation. Constants are stored as f64 bits so that nodes
/// can be hashed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Node {
    Const(u64),
    Param(u32),
    State(u32),
    Input(u32),
    Time,
    Add(NodeId, NodeId),
    Sub(NodeId, NodeId),
    Mul(NodeId, NodeId),
    Div(NodeId, NodeId),
    Neg(NodeId),
    Powi(NodeId, i32),
    Pow(NodeId, NodeId),
    Func(Func, NodeId),
    Atan2(NodeId, NodeId),
    /// `if switch[s] is on { a } else { b }`: the branch is chosen by the
    /// simulator's mode for switch `s`, which changes only at located events.
    Select(u32, NodeId, NodeId),
}

impl Node {
    pub fn children(&self) -> impl Iterator<Item = NodeId> {
        let (a, b) = match *self {
            Node::Const(_) | Node::Param(_) | Node::State(_) | Node::Input(_) | Node::Time => {
                (None, None)
            }
            Node::Neg(a) | Node::Powi(a, _) | Node::Func(_, a) => (Some(a), None),
            Node::Add(a, b)
            | Node::Sub(a, b)
            | Node::Mul(a, b)
            | Node::Div(a, b)
            | Node::Pow(a, b)
            | Node::Atan2(a, b)
            | Node::Select(_, a, b) => (Some(a), Some(b)),
        };
        a.into_iter().chain(b)
    }

    pub fn is_leaf(&self) -> bool {
        matches!(
            self,
            Node::Const(_) | Node::Param(_) | Node::State(_) | Node::Input(_) | Node::Time
        )
    }
}

/// Values of the leaves for a slow, direct evaluation.
pub struct Leaves<'a> {
    pub params: &'a [f64],
    pub states: &'a [f64],
    pub inputs: &'a [f64],
    pub time: f64,
    pub modes: &'a [bool],
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(from = "Vec<Node>", into = "Vec<Node>")]
pub struct Dag {
    nodes: Vec<Node>,
    index: HashMap<Node, NodeId>,
    /// Per node: depends on nothing that changes during a simulation.
    fixed: Vec<bool>,
}

impl PartialEq for Dag {
    fn eq(&self, other: &Dag) -> bool {
        self.nodes == other.nodes
    }
}

impl From<Vec<Node>> for Dag {
    fn from(nodes: Vec<Node>) -> Dag {
        let index = nodes
            .iter()
            .enumerate()
            .map(|(i, n)| (*n, NodeId(i as u32)))
            .collect();
        let mut fixed: Vec<bool> = Vec::with_capacity(nodes.len());
        for n in &nodes {
            let f = node_is_fixed(n, &fixed);
            fixed.push(f);
        }
        Dag {
            nodes,
            index,
            fixed,
        }
    }
}

impl From<Dag> for Vec<Node> {
    fn from(d: Dag) -> Vec<Node> {
        d.nodes
    }
}

impl Dag {
    pub fn new() -> Dag {
        Dag::default()
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    pub fn node(&self, id: NodeId) -> Node {
        self.nodes[id.index()]
    }

    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// True when every child id precedes its parent (deserialised IR is
    /// checked with this before it is trusted).
    pub fn is_topological(&self) -> bool {
        self.nodes
            .iter()
            .enumerate()
            .all(|(i, n)| n.children().all(|c| c.index() < i))
    }

    fn intern(&mut self, n: Node) -> NodeId {
        if let Some(&id) = self.index.get(&n) {
            return id;
        }
        let id = NodeId(self.nodes.len() as u32);
        let f = node_is_fixed(&n, &self.fixed);
        self.nodes.push(n);
        self.fixed.push(f);
        self.index.insert(n, id);
        id
    }

    /// True when the node depends only on constants and parameters.
    pub fn is_fixed(&self, id: NodeId) -> bool {
        self.fixed.get(id.index()).copied().unwrap_or(false)
    }

    pub fn constant(&mut self, v: f64) -> NodeId {
        // One zero: -0.0 and 0.0 are the same constant.
        let v = if v == 0.0 { 0.0 } else { v };
        self.intern(Node::Const(v.to_bits()))
    }

    pub fn param(&mut self, i: usize) -> NodeId {
        self.intern(Node::Param(i as u32))
    }
    pub fn state(&mut self, i: usize) -> NodeId {
        self.intern(Node::State(i as u32))
    }
    pub fn input(&mut self, i: usize) -> NodeId {
        self.intern(Node::Input(i as u32))
    }
    pub fn time(&mut self) -> NodeId {
        self.intern(Node::Time)
    }

    pub fn as_const(&self, id: NodeId) -> Option<f64> {
        match self.nodes[id.index()] {
            Node::Const(b) => Some(f64::from_bits(b)),
            _ => None,
        }
    }

    // ------------------------------------------------------------------
    // Arithmetic in a canonical form. Every sum is kept as a constant plus
    // terms c * prod(f_i^e_i), sorted by their factors, with like terms
    // combined and c sin(a)^2 F + c cos(a)^2 F merged into c F; every
    // product as c * prod(f_i^e_i) with integer exponents. So (a + b) - b
    // is a, x y - y x is 0, and 2 x / (2 y) is x / y, whatever the order of
    // construction. Hand-written: no crate does this on a hash-consed DAG.
    // ------------------------------------------------------------------

    fn raw(&mut self, n: Node) -> NodeId {
        self.intern(n)
    }

    /// A node exactly as given (hash-consed, not normalised): for numeric
    /// recursions whose canonical sums would grow with the model.
    pub fn plain(&mut self, n: Node) -> NodeId {
        debug_assert!(n.children().all(|c| c.index() < self.nodes.len()));
        self.intern(n)
    }

    /// c * prod(f^e) of a node (a non-product node is its own factor).
    fn prod_parts(&self, id: NodeId) -> (f64, Factors) {
        match self.node(id) {
            Node::Const(b) => (f64::from_bits(b), Vec::new()),
            Node::Neg(a) => {
                let (c, f) = self.prod_parts(a);
                (-c, f)
            }
            Node::Mul(a, b) => {
                let (ca, fa) = self.prod_parts(a);
                let (cb, fb) = self.prod_parts(b);
                (ca * cb, merge_factors(fa, fb, 1))
            }
            Node::Div(a, b) => {
                let (ca, fa) = self.prod_parts(a);
                let (cb, fb) = self.prod_parts(b);
                (ca / cb, merge_factors(fa, fb, -1))
            }
            Node::Powi(a, k) => {
                let (c, f) = self.prod_parts(a);
                (
                    c.powi(k),
                    f.into_iter()
                        .filter_map(|(b, e)| e.checked_mul(k).map(|e| (b, e)))
                        .collect(),
                )
            }
            _ => (1.0, vec![(id, 1)]),
        }
    }

    fn build_prod(&mut self, c: f64, factors: &[(NodeId, i32)]) -> NodeId {
        if c == 0.0 {
            return self.constant(0.0);
        }
        if factors.is_empty() {
            return self.constant(c);
        }
        // Fixed (parameter-only) factors first, with the coefficient, so the
        // evaluator computes that prefix once per parameter change.
        let mut ordered: Vec<(NodeId, i32)> = factors
            .iter()
            .copied()
            .filter(|f| self.is_fixed(f.0))
            .collect();
        let n_fixed = ordered.len();
        ordered.extend(factors.iter().copied().filter(|f| !self.is_fixed(f.0)));
        let mut num: Option<NodeId> = None;
        let mut den: Option<NodeId> = None;
        let mut coef_done = false;
        for (i, &(b, e)) in ordered.iter().enumerate() {
            if i == n_fixed && n_fixed > 0 && !coef_done {
                // End of the fixed prefix: apply the coefficient there.
                num = Some(self.with_coef(c, num, den.take()));
                coef_done = true;
            }
            let (slot, e) = if e > 0 { (&mut num, e) } else { (&mut den, -e) };
            let t = if e == 1 {
                b
            } else {
                self.raw(Node::Powi(b, e))
            };
            *slot = Some(match *slot {
                Some(acc) => self.raw(Node::Mul(acc, t)),
                None => t,
            });
        }
        if !coef_done {
            return self.with_coef(c, num, den);
        }
        // (The coefficient went into the fixed prefix.)
        match (num, den) {
            (Some(n), Some(d)) => self.raw(Node::Div(n, d)),
            (Some(n), None) => n,
            (None, Some(d)) => {
                let one = self.constant(1.0);
                self.raw(Node::Div(one, d))
            }
            (None, None) => self.constant(c),
        }
    }

    /// c * num / den, with the coefficient folded in where it reads best.
    fn with_coef(&mut self, c: f64, num: Option<NodeId>, den: Option<NodeId>) -> NodeId {
        match (num, den) {
            (Some(n), None) => self.scale(c, n),
            (Some(n), Some(d)) => {
                let q = self.raw(Node::Div(n, d));
                self.scale(c, q)
            }
            (None, Some(d)) => {
                if c == -1.0 {
                    let one = self.constant(1.0);
                    let q = self.raw(Node::Div(one, d));
                    self.raw(Node::Neg(q))
                } else {
                    let k = self.constant(c);
                    self.raw(Node::Div(k, d))
                }
            }
            (None, None) => self.constant(c),
        }
    }

    fn scale(&mut self, c: f64, n: NodeId) -> NodeId {
        if c == 1.0 {
            n
        } else if c == -1.0 {
            self.raw(Node::Neg(n))
        } else {
            let k = self.constant(c);
            self.raw(Node::Mul(k, n))
        }
    }

    fn sum_parts(&self, id: NodeId, sign: f64, out: &mut SumParts) {
        match self.node(id) {
            Node::Const(b) => out.k += sign * f64::from_bits(b),
            Node::Add(a, b) => {
                self.sum_parts(a, sign, out);
                self.sum_parts(b, sign, out);
            }
            Node::Sub(a, b) => {
                self.sum_parts(a, sign, out);
                self.sum_parts(b, -sign, out);
            }
            Node::Neg(a) => self.sum_parts(a, -sign, out),
            _ => {
                let (c, f) = self.prod_parts(id);
                if f.is_empty() {
                    out.k += sign * c;
                } else {
                    out.terms.push((sign * c, f));
                }
            }
        }
    }

    /// Combines like terms and applies sin^2 + cos^2 = 1.
    fn combine(&self, terms: &mut Vec<(f64, Factors)>) {
        loop {
            terms.sort_by(|a, b| a.1.cmp(&b.1));
            let mut merged: Vec<(f64, Factors)> = Vec::with_capacity(terms.len());
            for (c, f) in terms.drain(..) {
                match merged.last_mut() {
                    Some(last) if last.1 == f => last.0 += c,
                    _ => merged.push((c, f)),
                }
            }
            merged.retain(|(c, _)| *c != 0.0);
            *terms = merged;
            if !self.pythagoras(terms) {
                return;
            }
        }
    }

    /// c F sin x cos y +- c F cos x sin y -> c F sin(x +- y), and
    /// c F cos x cos y -+ c F sin x sin y -> c F cos(x +- y): what turns the
    /// absolute-angle products of a chain into its relative angles.
    fn fold_angles(&mut self, terms: &mut Vec<(f64, Factors)>) -> bool {
        let trig = |this: &Dag, f: &Factors, k: usize| -> Option<(Func, NodeId)> {
            let (b, e) = f[k];
            if e != 1 {
                return None;
            }
            match this.node(b) {
                Node::Func(g @ (Func::Sin | Func::Cos), x) => Some((g, x)),
                _ => None,
            }
        };
        for i in 0..terms.len() {
            let fi = terms[i].1.clone();
            for a in 0..fi.len() {
                let Some((ga, x)) = trig(self, &fi, a) else {
                    continue;
                };
                for b in (a + 1)..fi.len() {
                    let Some((gb, y)) = trig(self, &fi, b) else {
                        continue;
                    };
                    if x == y {
                        continue;
                    }
                    // The partner swaps sin and cos on both angles.
                    let swap = |g: Func| if g == Func::Sin { Func::Cos } else { Func::Sin };
                    let (Some(&pa), Some(&pb)) = (
                        self.index.get(&Node::Func(swap(ga), x)),
                        self.index.get(&Node::Func(swap(gb), y)),
                    ) else {
                        continue;
                    };
                    let mut rest = fi.clone();
                    rest.remove(b);
                    rest.remove(a);
                    let partner = merge_factors(
                        rest.clone(),
                        merge_factors(vec![(pa, 1)], vec![(pb, 1)], 1),
                        1,
                    );
                    let ci = terms[i].0;
                    let Some(j) = terms.iter().position(|(c, f)| {
                        *f == partner && (c.abs() - ci.abs()).abs() <= 1e-12 * ci.abs()
                    }) else {
                        continue;
                    };
                    let same = terms[j].0.signum() == ci.signum();
                    // Order the term so that it reads sin x cos y or cos x cos y.
                    let (new_fn, arg, coef) = match (ga, gb) {
                        (Func::Sin, Func::Cos) => (
                            Func::Sin,
                            if same { self.add(x, y) } else { self.sub(x, y) },
                            ci,
                        ),
                        (Func::Cos, Func::Sin) => (
                            Func::Sin,
                            if same { self.add(y, x) } else { self.sub(y, x) },
                            ci,
                        ),
                        (Func::Cos, Func::Cos) => (
                            Func::Cos,
                            if same { self.sub(x, y) } else { self.add(x, y) },
                            ci,
                        ),
                        (Func::Sin, Func::Sin) => (
                            Func::Cos,
                            if same { self.sub(x, y) } else { self.add(x, y) },
                            if same { ci } else { -ci },
                        ),
                        _ => continue,
                    };
                    let t = self.func(new_fn, arg);
                    let (hi, lo) = if i > j { (i, j) } else { (j, i) };
                    terms.remove(hi);
                    terms.remove(lo);
                    terms.push((coef, merge_factors(rest, vec![(t, 1)], 1)));
                    return true;
                }
            }
        }
        false
    }

    fn pythagoras(&self, terms: &mut Vec<(f64, Factors)>) -> bool {
        for i in 0..terms.len() {
            for (k, &(base, e)) in terms[i].1.iter().enumerate() {
                if e != 2 {
                    continue;
                }
                let Node::Func(Func::Sin, arg) = self.node(base) else {
                    continue;
                };
                let Some(&cos) = self.index.get(&Node::Func(Func::Cos, arg)) else {
                    continue;
                };
                let mut rest = terms[i].1.clone();
                rest.remove(k);
                let partner = merge_factors(rest.clone(), vec![(cos, 2)], 1);
                let ci = terms[i].0;
                if let Some(j) = terms
                    .iter()
                    .position(|(c, f)| *f == partner && (*c - ci).abs() <= 1e-12 * ci.abs())
                {
                    let (hi, lo) = if i > j { (i, j) } else { (j, i) };
                    terms.remove(hi);
                    terms.remove(lo);
                    terms.push((ci, rest));
                    return true;
                }
            }
        }
        false
    }

    fn build_sum(&mut self, parts: SumParts) -> NodeId {
        let SumParts { k, mut terms } = parts;
        self.combine(&mut terms);
        while self.fold_angles(&mut terms) {
            self.combine(&mut terms);
        }
        self.group_fixed_coefficients(&mut terms);
        // Fixed terms and the constant first, so their partial sum is
        // computed once per parameter change; then the dynamic terms.
        let built: Vec<(f64, Factors, bool)> = terms
            .into_iter()
            .map(|(c, f)| {
                let fixed = f.iter().all(|(b, _)| self.is_fixed(*b));
                (c, f, fixed)
            })
            .collect();
        let mut acc: Option<NodeId> = None;
        let push = |this: &mut Dag, acc: &mut Option<NodeId>, c: f64, f: &[(NodeId, i32)]| {
            *acc = Some(match *acc {
                None => this.build_prod(c, f),
                Some(a) => {
                    if c > 0.0 {
                        let t = this.build_prod(c, f);
                        this.raw(Node::Add(a, t))
                    } else {
                        let t = this.build_prod(-c, f);
                        this.raw(Node::Sub(a, t))
                    }
                }
            });
        };
        for (c, f, fixed) in &built {
            if *fixed {
                push(self, &mut acc, *c, f);
            }
        }
        if k != 0.0 {
            acc = Some(match acc {
                None => self.constant(k),
                Some(a) if k > 0.0 => {
                    let kk = self.constant(k);
                    self.raw(Node::Add(a, kk))
                }
                Some(a) => {
                    let kk = self.constant(-k);
                    self.raw(Node::Sub(a, kk))
                }
            });
        }
        for (c, f, fixed) in &built {
            if !*fixed {
                push(self, &mut acc, *c, f);
            }
        }
        acc.unwrap_or_else(|| self.constant(0.0))
    }

    /// a x + b x -> (a + b) x when a, b depend only on parameters: the
    /// fixed sum is then computed once, not per evaluation.
    fn group_fixed_coefficients(&mut self, terms: &mut Vec<(f64, Factors)>) {
        let split = |this: &Dag, f: &Factors| -> (Factors, Factors) {
            f.iter().partition(|(b, _)| this.is_fixed(*b))
        };
        let mut groups: Vec<(Factors, Vec<(f64, Factors)>)> = Vec::new();
        for (c, f) in terms.iter() {
            let (fixed, dynamic) = split(self, f);
            if dynamic.is_empty() {
                groups.push((Vec::new(), vec![(*c, fixed)]));
                continue;
            }
            match groups
                .iter_mut()
                .find(|(d, _)| !d.is_empty() && *d == dynamic)
            {
                Some(g) => g.1.push((*c, fixed)),
                None => groups.push((dynamic, vec![(*c, fixed)])),
            }
        }
        if groups.iter().all(|(_, v)| v.len() == 1) {
            return;
        }
        let mut out: Vec<(f64, Factors)> = Vec::with_capacity(groups.len());
        for (dynamic, members) in groups {
            if members.len() == 1 || dynamic.is_empty() {
                for (c, fixed) in members {
                    out.push((c, merge_factors(fixed, dynamic.clone(), 1)));
                }
                continue;
            }
            // Decompose each coefficient again, so that a coefficient that
            // is itself a sum is flattened and the result stays canonical.
            let mut coef = SumParts {
                k: 0.0,
                terms: Vec::new(),
            };
            for (c, fixed) in members {
                let node = self.build_prod(c, &fixed);
                self.sum_parts(node, 1.0, &mut coef);
            }
            let s = self.build_sum(coef);
            match self.as_const(s) {
                Some(0.0) => {}
                Some(v) => out.push((v, dynamic)),
                None => out.push((1.0, merge_factors(vec![(s, 1)], dynamic, 1))),
            }
        }
        out.sort_by(|a, b| a.1.cmp(&b.1));
        *terms = out;
    }

    fn normal_sum(&mut self, a: NodeId, sa: f64, b: Option<(NodeId, f64)>) -> NodeId {
        let mut parts = SumParts {
            k: 0.0,
            terms: Vec::new(),
        };
        self.sum_parts(a, sa, &mut parts);
        if let Some((b, sb)) = b {
            self.sum_parts(b, sb, &mut parts);
        }
        if !parts.k.is_finite() || parts.terms.iter().any(|(c, _)| !c.is_finite()) {
            return NodeId(u32::MAX);
        }
        self.build_sum(parts)
    }

    fn normal_prod(&mut self, (c, f): (f64, Factors)) -> Option<NodeId> {
        if !c.is_finite() {
            return None;
        }
        Some(self.build_prod(c, &f))
    }

    pub fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        let r = self.normal_sum(a, 1.0, Some((b, 1.0)));
        if r.0 == u32::MAX {
            self.raw(Node::Add(a.min(b), a.max(b)))
        } else {
            r
        }
    }

    pub fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        let r = self.normal_sum(a, 1.0, Some((b, -1.0)));
        if r.0 == u32::MAX {
            self.raw(Node::Sub(a, b))
        } else {
            r
        }
    }

    pub fn neg(&mut self, a: NodeId) -> NodeId {
        let r = self.normal_sum(a, -1.0, None);
        if r.0 == u32::MAX {
            self.raw(Node::Neg(a))
        } else {
            r
        }
    }

    pub fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        let (ca, fa) = self.prod_parts(a);
        let (cb, fb) = self.prod_parts(b);
        // A constant times a sum distributes, so that sums stay canonical.
        if fb.is_empty() && self.is_sum(a) {
            return self.scale_sum(a, ca * cb);
        }
        if fa.is_empty() && self.is_sum(b) {
            return self.scale_sum(b, ca * cb);
        }
        // So does a monomial times a sum: that is what lets the product rule's
        // terms cancel (d/dq of |p - q|^2 and the like).
        match (self.is_sum(a), self.is_sum(b)) {
            (true, false) => return self.distribute(a, cb, &fb),
            (false, true) => return self.distribute(b, ca, &fa),
            _ => {}
        }
        self.normal_prod((ca * cb, merge_factors(fa, fb, 1)))
            .unwrap_or_else(|| self.raw(Node::Mul(a.min(b), a.max(b))))
    }

    pub fn div(&mut self, a: NodeId, b: NodeId) -> NodeId {
        let (ca, fa) = self.prod_parts(a);
        let (cb, fb) = self.prod_parts(b);
        if cb == 0.0 {
            return self.raw(Node::Div(a, b));
        }
        if fb.is_empty() && self.is_sum(a) {
            return self.scale_sum(a, ca / cb);
        }
        self.normal_prod((ca / cb, merge_factors(fa, fb, -1)))
            .unwrap_or_else(|| self.raw(Node::Div(a, b)))
    }

    /// sum * (c * prod f): each term of the sum times the monomial.
    fn distribute(&mut self, sum: NodeId, c: f64, f: &Factors) -> NodeId {
        let mut parts = SumParts {
            k: 0.0,
            terms: Vec::new(),
        };
        self.sum_parts(sum, 1.0, &mut parts);
        let mut out = SumParts {
            k: 0.0,
            terms: Vec::with_capacity(parts.terms.len() + 1),
        };
        if parts.k != 0.0 {
            out.terms.push((parts.k * c, f.clone()));
        }
        for (tc, tf) in parts.terms {
            out.terms.push((tc * c, merge_factors(tf, f.clone(), 1)));
        }
        if out.terms.iter().any(|(c, _)| !c.is_finite()) {
            let m = self.build_prod(c, f);
            return self.raw(Node::Mul(sum.min(m), sum.max(m)));
        }
        self.build_sum(out)
    }

    /// (t1 + ... + tn)^2 expanded, when that merges or cancels terms (the
    /// law of cosines out of |p - q|^2); None when it would only grow.
    fn expand_square(&mut self, sum: NodeId) -> Option<NodeId> {
        let mut parts = SumParts {
            k: 0.0,
            terms: Vec::new(),
        };
        self.sum_parts(sum, 1.0, &mut parts);
        let mut items: Vec<(f64, Factors)> = parts.terms;
        if parts.k != 0.0 {
            items.push((parts.k, Vec::new()));
        }
        if items.len() > 4 {
            return None;
        }
        let mut out = SumParts {
            k: 0.0,
            terms: Vec::new(),
        };
        for i in 0..items.len() {
            for j in i..items.len() {
                let c = items[i].0 * items[j].0 * if i == j { 1.0 } else { 2.0 };
                let f = merge_factors(items[i].1.clone(), items[j].1.clone(), 1);
                if f.is_empty() {
                    out.k += c;
                } else {
                    out.terms.push((c, f));
                }
            }
        }
        // Squares of short sums with sines or cosines are expanded anyway:
        // sin^2 + cos^2 = 1 then usually cancels against a neighbour term
        // (|p - q|^2 of points on two segments becomes the law of cosines).
        let trig = items.len() <= 3
            && items.iter().any(|(_, f)| {
                f.iter()
                    .any(|(b, _)| matches!(self.node(*b), Node::Func(Func::Sin | Func::Cos, _)))
            });
        let full = out.terms.len() + usize::from(out.k != 0.0);
        let mut merged = out.terms.clone();
        self.combine(&mut merged);
        if !trig && merged.len() + usize::from(out.k != 0.0) >= full {
            return None;
        }
        Some(self.build_sum(out))
    }

    fn is_sum(&self, id: NodeId) -> bool {
        matches!(self.node(id), Node::Add(..) | Node::Sub(..))
    }

    fn scale_sum(&mut self, s: NodeId, c: f64) -> NodeId {
        let mut parts = SumParts {
            k: 0.0,
            terms: Vec::new(),
        };
        self.sum_parts(s, c, &mut parts);
        if c == 0.0 {
            return self.constant(0.0);
        }
        self.build_sum(parts)
    }

    pub fn powi(&mut self, a: NodeId, n: i32) -> NodeId {
        if let Some(x) = self.as_const(a) {
            return self.constant(x.powi(n));
        }
        if n == 0 {
            return self.constant(1.0);
        }
        if n == 1 {
            return a;
        }
        if n % 2 == 0
            && let Node::Func(Func::Abs, x) = self.node(a)
        {
            return self.powi(x, n);
        }
        if n == 2
            && self.is_sum(a)
            && let Some(e) = self.expand_square(a)
        {
            return e;
        }
        let (c, f) = self.prod_parts(a);
        let f: Option<Factors> = f
            .into_iter()
            .map(|(b, e)| e.checked_mul(n).map(|e| (b, e)))
            .collect();
        match f {
            Some(f) => self
                .normal_prod((c.powi(n), f))
                .unwrap_or_else(|| self.raw(Node::Powi(a, n))),
            None => self.raw(Node::Powi(a, n)),
        }
    }

    pub fn pow(&mut self, a: NodeId, b: NodeId) -> NodeId {
        if let Some(y) = self.as_const(b) {
            if y.fract() == 0.0 && y.abs() <= 64.0 {
                return self.powi(a, y as i32);
            }
            if y == 0.5 {
                return self.func(Func::Sqrt, a);
            }
            if let Some(x) = self.as_const(a) {
                return self.constant(x.powf(y));
            }
        }
        self.intern(Node::Pow(a, b))
    }

    pub fn func(&mut self, f: Func, a: NodeId) -> NodeId {
        if let Some(x) = self.as_const(a) {
            return self.constant(f.apply(x));
        }
        match (f, self.node(a)) {
            (Func::Sqrt, Node::Powi(x, 2)) => self.func(Func::Abs, x),
            (Func::Sin, Node::Neg(x)) => {
                let s = self.func(Func::Sin, x);
                self.neg(s)
            }
            (Func::Cos, Node::Neg(x)) => self.func(Func::Cos, x),
            _ => self.intern(Node::Func(f, a)),
        }
    }

    pub fn sin(&mut self, a: NodeId) -> NodeId {
        self.func(Func::Sin, a)
    }
    pub fn cos(&mut self, a: NodeId) -> NodeId {
        self.func(Func::Cos, a)
    }
    pub fn sqrt(&mut self, a: NodeId) -> NodeId {
        self.func(Func::Sqrt, a)
    }

    pub fn atan2(&mut self, y: NodeId, x: NodeId) -> NodeId {
        if let (Some(a), Some(b)) = (self.as_const(y), self.as_const(x)) {
            return self.constant(a.atan2(b));
        }
        self.intern(Node::Atan2(y, x))
    }

    pub fn select(&mut self, switch: usize, on: NodeId, off: NodeId) -> NodeId {
        if on == off {
            return on;
        }
        self.intern(Node::Select(switch as u32, on, off))
    }

    pub fn sum(&mut self, terms: impl IntoIterator<Item = NodeId>) -> NodeId {
        let zero = self.constant(0.0);
        terms.into_iter().fold(zero, |acc, t| self.add(acc, t))
    }

    /// Symbolic derivative of `e` with respect to the leaf `var`.
    pub fn diff(&mut self, e: NodeId, var: Node) -> NodeId {
        debug_assert!(var.is_leaf());
        let zero = self.constant(0.0);
        let one = self.constant(1.0);
        // Derivatives of the nodes e depends on, in topological order; nodes
        // that do not depend on var get 0 without work. Only e's cone: the
        // whole prefix of the DAG would include every earlier derivative,
        // so each new derivative would differentiate all previous ones.
        let cone = self.cone(e);
        let mut d: Vec<NodeId> = vec![zero; e.index() + 1];
        for i in (0..=e.index()).filter(|&i| cone[i]) {
            let n = self.nodes[i];
            let di = match n {
                _ if n == var => one,
                Node::Const(_) | Node::Param(_) | Node::State(_) | Node::Input(_) | Node::Time => {
                    zero
                }
                _ if n.children().all(|c| d[c.index()] == zero) => zero,
                Node::Add(a, b) => self.add(d[a.index()], d[b.index()]),
                Node::Sub(a, b) => self.sub(d[a.index()], d[b.index()]),
                Node::Mul(a, b) => {
                    let l = self.mul(d[a.index()], b);
                    let r = self.mul(a, d[b.index()]);
                    self.add(l, r)
                }
                Node::Div(a, b) => {
                    // (da b - a db) / b^2, written as da/b - (a/b) db/b
                    let q = NodeId(i as u32);
                    let t1 = self.div(d[a.index()], b);
                    let t2 = self.mul(q, d[b.index()]);
                    let t2 = self.div(t2, b);
                    self.sub(t1, t2)
                }
                Node::Neg(a) => self.neg(d[a.index()]),
                Node::Powi(a, k) => {
                    let p = self.powi(a, k - 1);
                    let c = self.constant(f64::from(k));
                    let cp = self.mul(c, p);
                    self.mul(cp, d[a.index()])
                }
                Node::Pow(a, b) => {
                    // d(a^b) = a^b (db ln a + b da / a)
                    let q = NodeId(i as u32);
                    let ln = self.func(Func::Ln, a);
                    let t1 = self.mul(d[b.index()], ln);
                    let bda = self.mul(b, d[a.index()]);
                    let t2 = self.div(bda, a);
                    let s = self.add(t1, t2);
                    self.mul(q, s)
                }
                Node::Func(f, a) => {
                    let da = d[a.index()];
                    let q = NodeId(i as u32);
                    let g = match f {
                        Func::Sin => self.cos(a),
                        Func::Cos => {
                            let s = self.sin(a);
                            self.neg(s)
                        }
                        Func::Tan => {
                            let c = self.cos(a);
                            let c2 = self.powi(c, 2);
                            self.div(one, c2)
                        }
                        Func::Asin | Func::Acos => {
                            let a2 = self.powi(a, 2);
                            let r = self.sub(one, a2);
                            let s = self.sqrt(r);
                            let inv = self.div(one, s);
                            if f == Func::Asin { inv } else { self.neg(inv) }
                        }
                        Func::Atan => {
                            let a2 = self.powi(a, 2);
                            let r = self.add(one, a2);
                            self.div(one, r)
                        }
                        Func::Sqrt => {
                            let two = self.constant(2.0);
                            let den = self.mul(two, q);
                            self.div(one, den)
                        }
                        Func::Exp => q,
                        Func::Ln => self.div(one, a),
                        Func::Abs => self.func(Func::Sign, a),
                        Func::Sign => zero,
                    };
                    self.mul(g, da)
                }
                Node::Atan2(y, x) => {
                    let x2 = self.powi(x, 2);
                    let y2 = self.powi(y, 2);
                    let r2 = self.add(x2, y2);
                    let xdy = self.mul(x, d[y.index()]);
                    let ydx = self.mul(y, d[x.index()]);
                    let num = self.sub(xdy, ydx);
                    self.div(num, r2)
                }
                Node::Select(s, a, b) => self.select(s as usize, d[a.index()], d[b.index()]),
            };
            d[i] = di;
        }
        d[e.index()]
    }

    /// Marks of the nodes `e` depends on (itself included), indexed up to e.
    fn cone(&self, e: NodeId) -> Vec<bool> {
        let mut mark = vec![false; e.index() + 1];
        let mut stack = vec![e];
        while let Some(id) = stack.pop() {
            if !std::mem::replace(&mut mark[id.index()], true) {
                stack.extend(self.nodes[id.index()].children());
            }
        }
        mark
    }

    /// Direct evaluation of one node (slow; for checks, not simulation).
    pub fn eval(&self, e: NodeId, leaves: &Leaves) -> f64 {
        let at = |i: u32| leaves.params.get(i as usize).copied().unwrap_or(f64::NAN);
        self.eval_cone(e, leaves, &at)
    }

    /// As [`Dag::eval`] of a static expression (no state, input, time or
    /// mode), its parameters' values given one by one: a check evaluates
    /// one such expression per parameter, and copying every value each
    /// time would make it quadratic in the number of parameters.
    pub fn eval_static(&self, e: NodeId, param: &dyn Fn(u32) -> f64) -> f64 {
        let leaves = Leaves {
            params: &[],
            states: &[],
            inputs: &[],
            time: 0.0,
            modes: &[],
        };
        self.eval_cone(e, &leaves, param)
    }

    /// Evaluates only e's cone, found by a depth-first walk, so that the
    /// cost follows the expression and not the size of the DAG. Children
    /// have lower indices than their parents, so index order is an order
    /// of evaluation.
    fn eval_cone(&self, e: NodeId, leaves: &Leaves, param: &dyn Fn(u32) -> f64) -> f64 {
        let mut cone: Vec<usize> = Vec::new();
        let mut seen: HashMap<usize, f64> = HashMap::new();
        let mut stack = vec![e];
        while let Some(id) = stack.pop() {
            if seen.insert(id.index(), 0.0).is_none() {
                cone.push(id.index());
                stack.extend(self.nodes[id.index()].children());
            }
        }
        cone.sort_unstable();
        for i in cone {
            let x = self.eval_node(
                self.nodes[i],
                &|id: NodeId| seen[&id.index()],
                param,
                leaves,
            );
            seen.insert(i, x);
        }
        seen[&e.index()]
    }

    /// Evaluates many nodes at once.
    pub fn eval_many(&self, es: &[NodeId], leaves: &Leaves) -> Vec<f64> {
        let top = es
            .iter()
            .map(|e| e.index())
            .max()
            .map(|m| m + 1)
            .unwrap_or(0);
        let mut v = vec![0.0; top];
        for i in 0..top {
            let at = |p: u32| leaves.params.get(p as usize).copied().unwrap_or(f64::NAN);
            v[i] = self.eval_node(self.nodes[i], &|id: NodeId| v[id.index()], &at, leaves);
        }
        es.iter().map(|e| v[e.index()]).collect()
    }

    fn eval_node(
        &self,
        n: Node,
        g: &dyn Fn(NodeId) -> f64,
        param: &dyn Fn(u32) -> f64,
        l: &Leaves,
    ) -> f64 {
        let at = |s: &[f64], i: u32| s.get(i as usize).copied().unwrap_or(f64::NAN);
        match n {
            Node::Const(b) => f64::from_bits(b),
            Node::Param(i) => param(i),
            Node::State(i) => at(l.states, i),
            Node::Input(i) => at(l.inputs, i),
            Node::Time => l.time,
            Node::Add(a, b) => g(a) + g(b),
            Node::Sub(a, b) => g(a) - g(b),
            Node::Mul(a, b) => g(a) * g(b),
            Node::Div(a, b) => g(a) / g(b),
            Node::Neg(a) => -g(a),
            Node::Powi(a, k) => g(a).powi(k),
            Node::Pow(a, b) => g(a).powf(g(b)),
            Node::Func(f, a) => f.apply(g(a)),
            Node::Atan2(a, b) => g(a).atan2(g(b)),
            Node::Select(s, a, b) => {
                if l.modes.get(s as usize).copied().unwrap_or(false) {
                    g(a)
                } else {
                    g(b)
                }
            }
        }
    }

    /// Which leaves a node depends on, as flags.
    pub fn dependencies(&self) -> Vec<Deps> {
        let mut out: Vec<Deps> = Vec::with_capacity(self.nodes.len());
        for n in &self.nodes {
            let own = match n {
                Node::Param(_) => Deps::PARAM,
                Node::State(_) => Deps::STATE,
                Node::Input(_) => Deps::INPUT,
                Node::Time => Deps::TIME,
                Node::Select(..) => Deps::MODE,
                _ => Deps::NONE,
            };
            let d = n.children().fold(own, |acc, c| acc.union(out[c.index()]));
            out.push(d);
        }
        out
    }

    /// Nodes reachable from `roots` (including them), in topological order.
    pub fn reachable(&self, roots: &[NodeId]) -> Vec<NodeId> {
        let mut mark = vec![false; self.nodes.len()];
        let mut stack: Vec<NodeId> = roots.to_vec();
        while let Some(id) = stack.pop() {
            if mark[id.index()] {
                continue;
            }
            mark[id.index()] = true;
            stack.extend(self.nodes[id.index()].children());
        }
        (0..self.nodes.len())
            .filter(|&i| mark[i])
            .map(|i| NodeId(i as u32))
            .collect()
    }

    /// Replaces leaves by other nodes (e.g. a parameter by a constant) and
    /// returns the rebuilt roots, simplifying as it goes.
    pub fn substitute(&mut self, roots: &[NodeId], map: &HashMap<Node, NodeId>) -> Vec<NodeId> {
        let top = roots.iter().map(|r| r.index() + 1).max().unwrap_or(0);
        let mut new: Vec<NodeId> = Vec::with_capacity(top);
        for i in 0..top {
            let n = self.nodes[i];
            let m = |id: NodeId| new[id.index()];
            let id = match n {
                _ if map.contains_key(&n) => map[&n],
                Node::Const(_) | Node::Param(_) | Node::State(_) | Node::Input(_) | Node::Time => {
                    NodeId(i as u32)
                }
                Node::Add(a, b) => self.add(m(a), m(b)),
                Node::Sub(a, b) => self.sub(m(a), m(b)),
                Node::Mul(a, b) => self.mul(m(a), m(b)),
                Node::Div(a, b) => self.div(m(a), m(b)),
                Node::Neg(a) => self.neg(m(a)),
                Node::Powi(a, k) => self.powi(m(a), k),
                Node::Pow(a, b) => self.pow(m(a), m(b)),
                Node::Func(f, a) => self.func(f, m(a)),
                Node::Atan2(a, b) => self.atan2(m(a), m(b)),
                Node::Select(s, a, b) => self.select(s as usize, m(a), m(b)),
            };
            new.push(id);
        }
        roots.iter().map(|r| new[r.index()]).collect()
    }
}

fn node_is_fixed(n: &Node, fixed: &[bool]) -> bool {
    match n {
        Node::State(_) | Node::Input(_) | Node::Time | Node::Select(..) => false,
        Node::Const(_) | Node::Param(_) => true,
        other => other
            .children()
            .all(|c| fixed.get(c.index()).copied().unwrap_or(false)),
    }
}

/// Factors of a product, sorted by node id, with nonzero exponents.
type Factors = Vec<(NodeId, i32)>;

struct SumParts {
    k: f64,
    terms: Vec<(f64, Factors)>,
}

/// a * b^sign, both sorted.
fn merge_factors(a: Factors, b: Factors, sign: i32) -> Factors {
    let mut out: Factors = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() || j < b.len() {
        let take_a = j >= b.len() || (i < a.len() && a[i].0 < b[j].0);
        let take_b = i >= a.len() || (j < b.len() && b[j].0 < a[i].0);
        if take_a {
            out.push(a[i]);
            i += 1;
        } else if take_b {
            out.push((b[j].0, b[j].1 * sign));
            j += 1;
        } else {
            let e = a[i].1 + b[j].1 * sign;
            if e != 0 {
                out.push((a[i].0, e));
            }
            i += 1;
            j += 1;
        }
    }
    out
}

/// Dependency flags of a node.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Deps(u8);

impl Deps {
    pub const NONE: Deps = Deps(0);
    pub const PARAM: Deps = Deps(1);
    pub const STATE: Deps = Deps(2);
    pub const INPUT: Deps = Deps(4);
    pub const TIME: Deps = Deps(8);
    pub const MODE: Deps = Deps(16);

    pub fn union(self, o: Deps) -> Deps {
        Deps(self.0 | o.0)
    }
    pub fn has(self, o: Deps) -> bool {
        self.0 & o.0 != 0
    }
    /// Depends on nothing that changes during a simulation.
    pub fn is_static(self) -> bool {
        !self.has(Deps(
            Deps::STATE.0 | Deps::INPUT.0 | Deps::TIME.0 | Deps::MODE.0,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leaves<'a>(states: &'a [f64], params: &'a [f64]) -> Leaves<'a> {
        Leaves {
            params,
            states,
            inputs: &[],
            time: 0.0,
            modes: &[],
        }
    }

    #[test]
    fn hash_consing_and_simplification() {
        let mut d = Dag::new();
        let x = d.state(0);
        let s1 = d.sin(x);
        let s2 = d.sin(x);
        assert_eq!(s1, s2);
        let z = d.constant(0.0);
        assert_eq!(d.add(s1, z), s1);
        let one = d.constant(1.0);
        assert_eq!(d.mul(one, s1), s1);
        let n = d.neg(s1);
        assert_eq!(d.neg(n), s1);
        assert_eq!(d.sub(s1, s1), z);
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let mut d = Dag::new();
        let x = d.state(0);
        let p = d.param(0);
        // f = sqrt(p^2 + x^2 - 2 p x cos x) * atan2(x, p) / exp(x) + x^x
        let p2 = d.powi(p, 2);
        let x2 = d.powi(x, 2);
        let c = d.cos(x);
        let two = d.constant(2.0);
        let t = d.mul(two, p);
        let t = d.mul(t, x);
        let t = d.mul(t, c);
        let s = d.add(p2, x2);
        let s = d.sub(s, t);
        let r = d.sqrt(s);
        let a = d.atan2(x, p);
        let e = d.func(Func::Exp, x);
        let f = d.mul(r, a);
        let f = d.div(f, e);
        let xx = d.pow(x, x);
        let f = d.add(f, xx);
        let df = d.diff(f, Node::State(0));
        for &x0 in &[0.3, 1.1, 2.0] {
            let h = 1e-6;
            let fp = d.eval(f, &leaves(&[x0 + h], &[0.7]));
            let fm = d.eval(f, &leaves(&[x0 - h], &[0.7]));
            let fd = (fp - fm) / (2.0 * h);
            let ex = d.eval(df, &leaves(&[x0], &[0.7]));
            assert!((fd - ex).abs() < 1e-7 * (1.0 + ex.abs()), "{fd} vs {ex}");
        }
    }

    #[test]
    fn substitution_folds_constants() {
        let mut d = Dag::new();
        let p = d.param(0);
        let x = d.state(0);
        let m = d.mul(p, x);
        let mut map = HashMap::new();
        let zero = d.constant(0.0);
        map.insert(Node::Param(0), zero);
        let r = d.substitute(&[m], &map);
        assert_eq!(d.as_const(r[0]), Some(0.0));
    }

    // The simplifier's rules, one each: the canonical form makes equal
    // expressions the same node, whatever the order they were built in.

    fn xy(d: &mut Dag) -> (NodeId, NodeId) {
        (d.state(0), d.state(1))
    }

    #[test]
    fn rule_sum_cancels_a_term_added_and_subtracted() {
        let mut d = Dag::new();
        let (x, y) = xy(&mut d);
        let s = d.add(x, y);
        assert_eq!(d.sub(s, y), x);
    }

    #[test]
    fn rule_products_commute() {
        let mut d = Dag::new();
        let (x, y) = xy(&mut d);
        let a = d.mul(x, y);
        let b = d.mul(y, x);
        assert_eq!(a, b);
        let z = d.constant(0.0);
        assert_eq!(d.sub(a, b), z);
    }

    #[test]
    fn rule_common_coefficients_cancel_in_a_quotient() {
        let mut d = Dag::new();
        let (x, y) = xy(&mut d);
        let two = d.constant(2.0);
        let n = d.mul(two, x);
        let m = d.mul(two, y);
        let q = d.div(n, m);
        assert_eq!(q, d.div(x, y));
        let one = d.constant(1.0);
        assert_eq!(d.div(x, x), one);
    }

    #[test]
    fn rule_like_terms_combine() {
        let mut d = Dag::new();
        let (x, _) = xy(&mut d);
        let two = d.constant(2.0);
        let a = d.add(x, x);
        assert_eq!(a, d.mul(two, x));
        let three = d.constant(3.0);
        let t = d.mul(three, x);
        let back = d.sub(t, a);
        assert_eq!(back, x);
    }

    #[test]
    fn rule_constants_fold_and_neutral_elements_vanish() {
        let mut d = Dag::new();
        let (x, _) = xy(&mut d);
        let (two, three) = (d.constant(2.0), d.constant(3.0));
        let six = d.constant(6.0);
        assert_eq!(d.mul(two, three), six);
        let zero = d.constant(0.0);
        assert_eq!(d.mul(zero, x), zero);
        let one = d.constant(1.0);
        assert_eq!(d.powi(x, 0), one);
        assert_eq!(d.powi(x, 1), x);
        let m = d.neg(x);
        assert_eq!(d.neg(m), x);
        // -0.0 is the one zero.
        assert_eq!(d.constant(-0.0), zero);
    }

    #[test]
    fn rule_powers_of_one_base_merge() {
        let mut d = Dag::new();
        let (x, _) = xy(&mut d);
        let x2 = d.powi(x, 2);
        let x3 = d.mul(x2, x);
        assert_eq!(x3, d.powi(x, 3));
        assert_eq!(d.div(x3, x), x2);
    }

    #[test]
    fn rule_a_constant_distributes_over_a_sum() {
        let mut d = Dag::new();
        let (x, y) = xy(&mut d);
        let two = d.constant(2.0);
        let s = d.add(x, y);
        let a = d.mul(two, s);
        let tx = d.mul(two, x);
        let ty = d.mul(two, y);
        assert_eq!(a, d.add(tx, ty));
    }

    #[test]
    fn rule_sin_squared_plus_cos_squared_is_one() {
        let mut d = Dag::new();
        let (x, y) = xy(&mut d);
        let s = d.sin(x);
        let c = d.cos(x);
        let s2 = d.powi(s, 2);
        let c2 = d.powi(c, 2);
        // With a common factor y and coefficient 3: 3 y sin^2 + 3 y cos^2 = 3 y.
        let three = d.constant(3.0);
        let k = d.mul(three, y);
        let a = d.mul(k, s2);
        let b = d.mul(k, c2);
        assert_eq!(d.add(a, b), k);
    }

    #[test]
    fn rule_products_of_sines_and_cosines_fold_into_the_angle_difference() {
        let mut d = Dag::new();
        let (x, y) = xy(&mut d);
        let (sx, cx, sy, cy) = (d.sin(x), d.cos(x), d.sin(y), d.cos(y));
        let a = d.mul(sx, cy);
        let b = d.mul(cx, sy);
        let diff = d.sub(x, y);
        let want = d.sin(diff);
        assert_eq!(d.sub(a, b), want);
        let c = d.mul(cx, cy);
        let e = d.mul(sx, sy);
        let want = d.cos(diff);
        assert_eq!(d.add(c, e), want);
    }

    #[test]
    fn rule_the_law_of_cosines_comes_out_of_a_squared_distance() {
        // |p - q|^2 with p = a (cos x, sin x) and q = (b, 0): a^2 + b^2 - 2 a b cos x.
        let mut d = Dag::new();
        let (x, _) = xy(&mut d);
        let (a, b) = (d.param(0), d.param(1));
        let (sx, cx) = (d.sin(x), d.cos(x));
        let px = d.mul(a, cx);
        let py = d.mul(a, sx);
        let dx = d.sub(px, b);
        let dx2 = d.powi(dx, 2);
        let py2 = d.powi(py, 2);
        let r2 = d.add(dx2, py2);
        let a2 = d.powi(a, 2);
        let b2 = d.powi(b, 2);
        let two = d.constant(2.0);
        let ab = d.mul(a, b);
        let t = d.mul(two, ab);
        let t = d.mul(t, cx);
        let s = d.add(a2, b2);
        assert_eq!(r2, d.sub(s, t));
    }

    #[test]
    fn rules_keep_the_value() {
        // Every rule above is an identity: spot-check the values of an
        // expression that uses them all against a direct evaluation.
        let mut d = Dag::new();
        let (x, y) = xy(&mut d);
        let p = d.param(0);
        let (sx, cy) = (d.sin(x), d.cos(y));
        let s = d.add(x, p);
        let s2 = d.powi(s, 2);
        let t = d.mul(sx, cy);
        let u = d.div(s2, t);
        let v = d.sub(u, x);
        for (x0, y0, p0) in [(0.3f64, 1.2f64, 0.7f64), (2.0, -0.4, 1.5)] {
            let want = (x0 + p0).powi(2) / (f64::sin(x0) * f64::cos(y0)) - x0;
            let got = d.eval(v, &leaves(&[x0, y0], &[p0]));
            assert!(
                (got - want).abs() < 1e-12 * (1.0 + want.abs()),
                "{got} vs {want}"
            );
        }
    }
}
