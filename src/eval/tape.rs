//! A DAG compiled to a flat tape of f64 operations over a register file.
//!
//! Registers are the reachable nodes renumbered in topological order.
//! A program may be specialized to fixed switch modes, which drops every
//! untaken branch.
//! Nodes that depend only on parameters are computed once per parameter
//! change (`set_params`); the rest on every evaluation. Hand-written: no
//! crate evaluates an expression DAG without allocation on the hot path.

use crate::ir::expr::{Dag, Func, Node, NodeId};
use std::collections::HashMap;

#[derive(Clone, Copy, Debug)]
enum Op {
    Add(u32, u32, u32),
    Sub(u32, u32, u32),
    Mul(u32, u32, u32),
    Div(u32, u32, u32),
    Neg(u32, u32),
    Square(u32, u32),
    Powi(u32, u32, i32),
    Pow(u32, u32, u32),
    Sin(u32, u32),
    Cos(u32, u32),
    Func(Func, u32, u32),
    Atan2(u32, u32, u32),
    Select(u32, u32, u32, u32),
    /// d = a * b + c, d = a * b - c, d = c - a * b: a product used only
    /// once, fused with its sum to save a dispatch (same rounding as two ops).
    MulAdd(u32, u32, u32, u32),
    MulSub(u32, u32, u32, u32),
    SubMul(u32, u32, u32, u32),
}

impl Op {
    fn dst(&self) -> u32 {
        match *self {
            Op::Add(d, ..)
            | Op::Sub(d, ..)
            | Op::Mul(d, ..)
            | Op::Div(d, ..)
            | Op::Neg(d, _)
            | Op::Square(d, _)
            | Op::Powi(d, ..)
            | Op::Pow(d, ..)
            | Op::Sin(d, _)
            | Op::Cos(d, _)
            | Op::Func(_, d, _)
            | Op::Atan2(d, ..)
            | Op::Select(d, ..)
            | Op::MulAdd(d, ..)
            | Op::MulSub(d, ..)
            | Op::SubMul(d, ..) => d,
        }
    }

    fn srcs(&self) -> Vec<u32> {
        match *self {
            Op::Add(_, a, b)
            | Op::Sub(_, a, b)
            | Op::Mul(_, a, b)
            | Op::Div(_, a, b)
            | Op::Pow(_, a, b)
            | Op::Atan2(_, a, b) => {
                vec![a, b]
            }
            Op::Neg(_, a)
            | Op::Square(_, a)
            | Op::Powi(_, a, _)
            | Op::Sin(_, a)
            | Op::Cos(_, a)
            | Op::Func(_, _, a) => vec![a],
            Op::Select(_, _, a, b) => vec![a, b],
            Op::MulAdd(_, a, b, c) | Op::MulSub(_, a, b, c) | Op::SubMul(_, a, b, c) => {
                vec![a, b, c]
            }
        }
    }
}

/// Fuses single-use products into the sums that consume them.
fn fuse(ops: Vec<Op>, roots: &[u32], n_regs: usize) -> Vec<Op> {
    let mut uses = vec![0u32; n_regs];
    for op in &ops {
        for s in op.srcs() {
            uses[s as usize] += 1;
        }
    }
    for r in roots {
        uses[*r as usize] += 1;
    }
    let mut producer: Vec<Option<usize>> = vec![None; n_regs];
    for (i, op) in ops.iter().enumerate() {
        producer[op.dst() as usize] = Some(i);
    }
    let mut dead = vec![false; ops.len()];
    let mut out = ops.clone();
    let single_mul = |r: u32, dead: &[bool]| -> Option<(usize, u32, u32)> {
        let i = producer[r as usize]?;
        if uses[r as usize] != 1 || dead[i] {
            return None;
        }
        match ops[i] {
            Op::Mul(_, a, b) => Some((i, a, b)),
            _ => None,
        }
    };
    for k in 0..ops.len() {
        match ops[k] {
            Op::Add(d, x, y) => {
                if let Some((i, a, b)) = single_mul(x, &dead) {
                    dead[i] = true;
                    out[k] = Op::MulAdd(d, a, b, y);
                } else if let Some((i, a, b)) = single_mul(y, &dead) {
                    dead[i] = true;
                    out[k] = Op::MulAdd(d, a, b, x);
                }
            }
            Op::Sub(d, x, y) => {
                if let Some((i, a, b)) = single_mul(y, &dead) {
                    dead[i] = true;
                    out[k] = Op::SubMul(d, a, b, x);
                } else if let Some((i, a, b)) = single_mul(x, &dead) {
                    dead[i] = true;
                    out[k] = Op::MulSub(d, a, b, y);
                }
            }
            _ => {}
        }
    }
    out.into_iter()
        .zip(dead)
        .filter(|(_, d)| !d)
        .map(|(o, _)| o)
        .collect()
}

#[derive(Clone, Debug)]
pub struct Program {
    n_regs: usize,
    consts: Vec<(u32, f64)>,
    params: Vec<(u32, u32)>,
    states: Vec<(u32, u32)>,
    inputs: Vec<(u32, u32)>,
    time: Option<u32>,
    static_ops: Vec<Op>,
    ops: Vec<Op>,
    roots: Vec<u32>,
}

/// Register file of one evaluation context (one per thread/instance).
#[derive(Clone, Debug)]
pub struct Registers(Vec<f64>);

impl Program {
    /// Compiles the nodes needed for `roots`.
    pub fn new(dag: &Dag, roots: &[NodeId]) -> Program {
        Program::build(dag, roots, None)
    }

    /// A program for fixed switch modes: every `Select` is resolved to the
    /// branch the modes choose, and the other branch is not computed. The
    /// simulator holds modes between events, so this is the hot path.
    pub fn specialized(dag: &Dag, roots: &[NodeId], modes: &[bool]) -> Program {
        Program::build(dag, roots, Some(modes))
    }

    fn build(dag: &Dag, roots: &[NodeId], modes: Option<&[bool]>) -> Program {
        let chosen = |s: u32, a: NodeId, b: NodeId| -> NodeId {
            if modes
                .and_then(|m| m.get(s as usize))
                .copied()
                .unwrap_or(false)
            {
                a
            } else {
                b
            }
        };
        // Reachable nodes, following only the chosen branch of a Select.
        let mut mark = vec![false; dag.len()];
        let mut stack: Vec<NodeId> = roots.to_vec();
        while let Some(id) = stack.pop() {
            if std::mem::replace(&mut mark[id.index()], true) {
                continue;
            }
            match (dag.node(id), modes) {
                (Node::Select(s, a, b), Some(_)) => stack.push(chosen(s, a, b)),
                (n, _) => stack.extend(n.children()),
            }
        }
        let mut reg: HashMap<NodeId, u32> = HashMap::new();
        let mut fixed: HashMap<NodeId, bool> = HashMap::new();
        let mut n_regs = 0u32;
        let mut p = Program {
            n_regs: 0,
            consts: Vec::new(),
            params: Vec::new(),
            states: Vec::new(),
            inputs: Vec::new(),
            time: None,
            static_ops: Vec::new(),
            ops: Vec::new(),
            roots: Vec::new(),
        };
        for i in (0..dag.len()).filter(|&i| mark[i]) {
            let id = NodeId(i as u32);
            let node = dag.node(id);
            // A resolved Select is only another name for its branch.
            if let (Node::Select(s, a, b), Some(_)) = (node, modes) {
                let c = chosen(s, a, b);
                reg.insert(id, reg[&c]);
                fixed.insert(id, fixed[&c]);
                continue;
            }
            let d = n_regs;
            n_regs += 1;
            reg.insert(id, d);
            let r = |x: NodeId| reg[&x];
            let is_fixed = match node {
                Node::Const(_) | Node::Param(_) => true,
                Node::State(_) | Node::Input(_) | Node::Time | Node::Select(..) => false,
                n => n.children().all(|c| fixed[&c]),
            };
            fixed.insert(id, is_fixed);
            let op = match node {
                Node::Const(b) => {
                    p.consts.push((d, f64::from_bits(b)));
                    continue;
                }
                Node::Param(i) => {
                    p.params.push((d, i));
                    continue;
                }
                Node::State(i) => {
                    p.states.push((d, i));
                    continue;
                }
                Node::Input(i) => {
                    p.inputs.push((d, i));
                    continue;
                }
                Node::Time => {
                    p.time = Some(d);
                    continue;
                }
                Node::Add(a, b) => Op::Add(d, r(a), r(b)),
                Node::Sub(a, b) => Op::Sub(d, r(a), r(b)),
                Node::Mul(a, b) => Op::Mul(d, r(a), r(b)),
                Node::Div(a, b) => Op::Div(d, r(a), r(b)),
                Node::Neg(a) => Op::Neg(d, r(a)),
                Node::Powi(a, 2) => Op::Square(d, r(a)),
                Node::Powi(a, k) => Op::Powi(d, r(a), k),
                Node::Pow(a, b) => Op::Pow(d, r(a), r(b)),
                Node::Func(Func::Sin, a) => Op::Sin(d, r(a)),
                Node::Func(Func::Cos, a) => Op::Cos(d, r(a)),
                Node::Func(f, a) => Op::Func(f, d, r(a)),
                Node::Atan2(a, b) => Op::Atan2(d, r(a), r(b)),
                Node::Select(s, a, b) => Op::Select(d, s, r(a), r(b)),
            };
            if is_fixed {
                p.static_ops.push(op);
            } else {
                p.ops.push(op);
            }
        }
        p.n_regs = n_regs as usize;
        p.roots = roots.iter().map(|x| reg[x]).collect();
        p.ops = fuse(std::mem::take(&mut p.ops), &p.roots, p.n_regs);
        p
    }

    pub fn registers(&self) -> Registers {
        let mut regs = vec![0.0; self.n_regs];
        for &(r, v) in &self.consts {
            regs[r as usize] = v;
        }
        Registers(regs)
    }

    /// The register file must be this program's: `run` indexes it without
    /// bounds checks, so a smaller one (another program's) would be written
    /// out of bounds. Checked in every public entry point, in release too.
    #[inline]
    fn check_registers(&self, regs: &Registers) {
        assert!(
            regs.0.len() == self.n_regs,
            "tape: a register file of {} registers passed to a program of {} (registers of another program?)",
            regs.0.len(),
            self.n_regs
        );
    }

    /// Loads parameters and computes everything that depends only on them.
    ///
    /// # Panics
    /// When `regs` was not made by this program's `registers()`.
    pub fn set_params(&self, regs: &mut Registers, params: &[f64]) {
        self.check_registers(regs);
        let regs = &mut regs.0;
        for &(r, i) in &self.params {
            regs[r as usize] = params.get(i as usize).copied().unwrap_or(f64::NAN);
        }
        run(&self.static_ops, regs, &[]);
    }

    /// Evaluates the dynamic part; results are read with `root`.
    ///
    /// # Panics
    /// When `regs` was not made by this program's `registers()`.
    #[inline]
    pub fn eval(&self, regs: &mut Registers, t: f64, x: &[f64], u: &[f64], modes: &[bool]) {
        self.check_registers(regs);
        let regs = &mut regs.0;
        for &(r, i) in &self.states {
            regs[r as usize] = x[i as usize];
        }
        for &(r, i) in &self.inputs {
            regs[r as usize] = u[i as usize];
        }
        if let Some(r) = self.time {
            regs[r as usize] = t;
        }
        run(&self.ops, regs, modes);
    }

    #[inline]
    pub fn root(&self, regs: &Registers, k: usize) -> f64 {
        regs.0[self.roots[k] as usize]
    }

    pub fn n_roots(&self) -> usize {
        self.roots.len()
    }

    /// Number of operations evaluated per call (for benchmarks and docs).
    pub fn op_count(&self) -> usize {
        self.ops.len()
    }
}

/// Runs `ops` over the register file `r`. Unchecked indexing is the point
/// of the tape (bounds checks on every operand cost about a third of the
/// RHS time); it is sound because `ops` and `r` belong to one `Program`:
/// `build` assigns every register index below `n_regs`, the fields are
/// private and never deserialised, and the public entry points assert
/// `r.len() == n_regs` (`check_registers`) before calling this.
#[inline(always)]
#[allow(unsafe_code)]
fn run(ops: &[Op], r: &mut [f64], modes: &[bool]) {
    debug_assert!(
        ops.iter()
            .all(|o| (o.dst() as usize) < r.len()
                && o.srcs().iter().all(|s| (*s as usize) < r.len()))
    );
    let p = r.as_mut_ptr();
    // SAFETY: every index is below `r.len()` (see above), and `p` points to
    // `r.len()` f64s that nothing else borrows while the loop runs.
    let g = |i: u32| unsafe { *p.add(i as usize) };
    // SAFETY: as for `g`.
    let set = |i: u32, v: f64| unsafe { *p.add(i as usize) = v };
    for op in ops {
        match *op {
            Op::Add(d, a, b) => set(d, g(a) + g(b)),
            Op::Sub(d, a, b) => set(d, g(a) - g(b)),
            Op::Mul(d, a, b) => set(d, g(a) * g(b)),
            Op::Div(d, a, b) => set(d, g(a) / g(b)),
            Op::Neg(d, a) => set(d, -g(a)),
            Op::Square(d, a) => {
                let v = g(a);
                set(d, v * v)
            }
            Op::Powi(d, a, k) => set(d, g(a).powi(k)),
            Op::Pow(d, a, b) => set(d, g(a).powf(g(b))),
            Op::Sin(d, a) => set(d, g(a).sin()),
            Op::Cos(d, a) => set(d, g(a).cos()),
            Op::Func(f, d, a) => set(d, f.apply(g(a))),
            Op::Atan2(d, a, b) => set(d, g(a).atan2(g(b))),
            Op::Select(d, s, a, b) => set(
                d,
                if modes.get(s as usize).copied().unwrap_or(false) {
                    g(a)
                } else {
                    g(b)
                },
            ),
            Op::MulAdd(d, a, b, c) => set(d, g(a) * g(b) + g(c)),
            Op::MulSub(d, a, b, c) => set(d, g(a) * g(b) - g(c)),
            Op::SubMul(d, a, b, c) => set(d, g(c) - g(a) * g(b)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::expr::Leaves;

    fn two_programs() -> (Program, Program) {
        let mut d = Dag::new();
        let x = d.state(0);
        let small = Program::new(&d, &[x]);
        let mut e = x;
        for _ in 0..64 {
            let s = d.sin(e);
            e = d.add(s, x);
        }
        (small, Program::new(&d, &[e]))
    }

    #[test]
    #[should_panic(expected = "registers of another program")]
    fn eval_into_another_programs_registers_panics() {
        let (small, big) = two_programs();
        let mut regs = small.registers();
        big.eval(&mut regs, 0.0, &[0.3], &[], &[]);
    }

    #[test]
    #[should_panic(expected = "registers of another program")]
    fn set_params_into_another_programs_registers_panics() {
        let (small, big) = two_programs();
        let mut regs = small.registers();
        big.set_params(&mut regs, &[]);
    }

    #[test]
    fn tape_equals_direct_evaluation() {
        let mut d = Dag::new();
        let x = d.state(0);
        let p = d.param(0);
        let s = d.sin(x);
        let m = d.mul(p, s);
        let c = d.cos(x);
        let e = d.add(m, c);
        let sq = d.powi(e, 2);
        let sel = d.select(0, sq, e);
        let prog = Program::new(&d, &[sel, m]);
        let mut regs = prog.registers();
        prog.set_params(&mut regs, &[2.5]);
        for &mode in &[true, false] {
            prog.eval(&mut regs, 0.0, &[0.4], &[], &[mode]);
            let direct = d.eval(
                sel,
                &Leaves {
                    params: &[2.5],
                    states: &[0.4],
                    inputs: &[],
                    time: 0.0,
                    modes: &[mode],
                },
            );
            assert_eq!(prog.root(&regs, 0), direct);
        }
    }
}
