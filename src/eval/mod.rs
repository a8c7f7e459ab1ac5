//! Fast numerical evaluation of a compiled model: x' = f(x, u, p), switch
//! functions, outputs and start values, from tapes of the IR's DAG.

pub mod jacobian;
pub mod tape;

use crate::ir::Model;
use crate::ir::expr::NodeId;
use nalgebra::{DMatrix, DVector};
use std::collections::HashMap;
use std::sync::{Arc, OnceLock, RwLock};
use tape::{Program, Registers};

/// Programs specialized to switch modes, compiled on first use and shared
/// by every workspace (and thread) of one evaluator.
#[derive(Clone, Debug)]
struct SpecCache {
    roots: Vec<NodeId>,
    map: Arc<RwLock<HashMap<Vec<bool>, Arc<Program>>>>,
}

impl SpecCache {
    fn new(roots: Vec<NodeId>) -> SpecCache {
        SpecCache {
            roots,
            map: Arc::new(RwLock::new(HashMap::new())),
        }
    }

    fn get(&self, model: &Model, modes: &[bool]) -> Arc<Program> {
        if let Ok(m) = self.map.read()
            && let Some(p) = m.get(modes)
        {
            return p.clone();
        }
        let p = Arc::new(Program::specialized(&model.dag, &self.roots, modes));
        if let Ok(mut m) = self.map.write() {
            m.entry(modes.to_vec()).or_insert_with(|| p.clone());
        }
        p
    }
}

/// A specialized program with its registers, in one workspace.
#[derive(Clone, Debug)]
struct Slot {
    key: Vec<bool>,
    prog: Arc<Program>,
    regs: Registers,
}

/// Slice equality written out: on every right-hand side, and `==` on
/// short bool slices goes through a libc memcmp call that cost half of a
/// double pendulum's evaluation (perf).
#[inline(always)]
fn same_modes(a: &[bool], b: &[bool]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x == y)
}

/// The workspace's specialized programs of one kind, and the current one.
#[derive(Clone, Debug, Default)]
struct Slots {
    slots: Vec<Slot>,
    current: usize,
}

impl Slots {
    /// Index of the slot for `modes`, compiling or fetching it if needed.
    #[inline]
    fn select(
        &mut self,
        cache: &SpecCache,
        model: &Model,
        params: &[f64],
        modes: &[bool],
    ) -> usize {
        if let Some(s) = self.slots.get(self.current)
            && same_modes(&s.key, modes)
        {
            return self.current;
        }
        self.select_slow(cache, model, params, modes)
    }

    #[cold]
    fn select_slow(
        &mut self,
        cache: &SpecCache,
        model: &Model,
        params: &[f64],
        modes: &[bool],
    ) -> usize {
        if let Some(i) = self.slots.iter().position(|s| s.key == modes) {
            self.current = i;
            return i;
        }
        let prog = cache.get(model, modes);
        let mut regs = prog.registers();
        prog.set_params(&mut regs, params);
        self.slots.push(Slot {
            key: modes.to_vec(),
            prog,
            regs,
        });
        self.current = self.slots.len() - 1;
        self.current
    }

    fn set_params(&mut self, params: &[f64]) {
        for s in &mut self.slots {
            s.prog.set_params(&mut s.regs, params);
        }
    }
}

/// Coulomb friction state of one joint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrictionMode {
    /// Slipping with positive relative velocity (friction torque -mu).
    Positive,
    /// Slipping with negative relative velocity (friction torque +mu).
    Negative,
    /// Stuck: the joint's relative acceleration is held at zero.
    Stuck,
}

/// The discrete state of a simulation: one mode per switch and friction.
#[derive(Clone, Debug, PartialEq)]
pub struct Modes {
    pub switches: Vec<bool>,
    pub friction: Vec<FrictionMode>,
}

/// A compiled model ready to evaluate. Immutable and shareable between
/// threads; every evaluation context has its own `Workspace`.
#[derive(Clone, Debug)]
pub struct Evaluator {
    pub model: Model,
    rhs: SpecCache,
    zc: SpecCache,
    out: Program,
    start: Program,
    signal: Program,
    n: usize,
    n_other: usize,
    /// M = I (the recursive form, whose f is already q''): no solve.
    identity_mass: bool,
    /// Roots of `rhs`: M (n*n), f (n), other, then per friction
    /// [velocity, jacobian (n), torque].
    friction_base: usize,
    /// d(x')/dx, differentiated on first use (the implicit integrator's
    /// Newton matrix) and shared by clones.
    state_jacobian: Arc<OnceLock<Arc<jacobian::Jacobian>>>,
}

/// Scratch memory of one evaluation context.
#[derive(Clone, Debug)]
pub struct Workspace {
    rhs: Slots,
    zc: Slots,
    out: Registers,
    start: Registers,
    signal: Registers,
    params: Vec<f64>,
    mass: DMatrix<f64>,
    force: DVector<f64>,
}

impl Evaluator {
    pub fn new(model: Model) -> Evaluator {
        let d = &model.dynamics;
        let n = d.dof;
        let mut roots = d.mass_matrix.clone();
        roots.extend(&d.forces);
        roots.extend(&d.other);
        let friction_base = roots.len();
        for f in &model.frictions {
            roots.push(f.velocity);
            roots.extend(&f.jacobian);
            roots.push(f.torque);
        }
        let rhs = SpecCache::new(roots);
        let zc_roots: Vec<_> = model.switches.iter().map(|s| s.zero_crossing).collect();
        let zc = SpecCache::new(zc_roots);
        let mut out_roots: Vec<_> = model.quantities.iter().map(|q| q.expr).collect();
        out_roots.extend(model.quantities.iter().filter_map(|q| q.delay));
        let out = Program::new(&model.dag, &out_roots);
        let start_roots: Vec<_> = model.states.iter().map(|s| s.start).collect();
        let start = Program::new(&model.dag, &start_roots);
        let sig_roots: Vec<_> = model.inputs.iter().map(|u| u.signal).collect();
        let signal = Program::new(&model.dag, &sig_roots);
        let n_other = d.other.len();
        let identity_mass =
            d.mass_matrix.iter().enumerate().all(|(k, m)| {
                model.dag.as_const(*m) == Some(if k % (n + 1) == 0 { 1.0 } else { 0.0 })
            });
        Evaluator {
            identity_mass,
            model,
            rhs,
            zc,
            out,
            start,
            signal,
            n,
            n_other,
            friction_base,
            state_jacobian: Arc::new(OnceLock::new()),
        }
    }

    /// The exact Jacobian of the right-hand side against the states.
    pub fn state_jacobian(&self) -> Arc<jacobian::Jacobian> {
        self.state_jacobian
            .get_or_init(|| {
                let knowns: Vec<crate::ir::expr::Node> = (0..self.n_states())
                    .map(|i| crate::ir::expr::Node::State(i as u32))
                    .collect();
                Arc::new(jacobian::Jacobian::new(&self.model, &knowns, &[]))
            })
            .clone()
    }

    pub fn dof(&self) -> usize {
        self.n
    }

    pub fn n_states(&self) -> usize {
        2 * self.n + self.n_other
    }

    /// Number of tape operations per derivative evaluation in given modes.
    pub fn rhs_ops(&self, modes: &[bool]) -> usize {
        self.rhs.get(&self.model, modes).op_count()
    }

    /// A workspace with the model's parameter values loaded.
    pub fn workspace(&self) -> Workspace {
        let params = self.model.param_values();
        self.workspace_with(&params)
    }

    pub fn workspace_with(&self, params: &[f64]) -> Workspace {
        let mut ws = Workspace {
            rhs: Slots::default(),
            zc: Slots::default(),
            out: self.out.registers(),
            start: self.start.registers(),
            signal: self.signal.registers(),
            params: params.to_vec(),
            mass: DMatrix::zeros(self.n, self.n),
            force: DVector::zeros(self.n),
        };
        self.load_params(&mut ws);
        ws
    }

    /// Changes parameter values (tunable parameters, fitting).
    pub fn set_params(&self, ws: &mut Workspace, params: &[f64]) {
        ws.params.clear();
        ws.params.extend_from_slice(params);
        self.load_params(ws);
    }

    fn load_params(&self, ws: &mut Workspace) {
        ws.rhs.set_params(&ws.params);
        ws.zc.set_params(&ws.params);
        self.out.set_params(&mut ws.out, &ws.params);
        self.start.set_params(&mut ws.start, &ws.params);
        self.signal.set_params(&mut ws.signal, &ws.params);
    }

    pub fn params<'w>(&self, ws: &'w Workspace) -> &'w [f64] {
        &ws.params
    }

    /// The experiment's input signals at time t.
    pub fn input_signals(&self, ws: &mut Workspace, t: f64, modes: &[bool], out: &mut [f64]) {
        self.signal.eval(&mut ws.signal, t, &[], &[], modes);
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.signal.root(&ws.signal, k);
        }
    }

    /// Start state: coordinates and velocities from their expressions, then
    /// internal muscle states at equilibrium given those.
    pub fn start_state(&self, ws: &mut Workspace, t0: f64, u0: &[f64], modes: &[bool]) -> Vec<f64> {
        let ns = self.n_states();
        let mut x = vec![0.0; ns];
        // Internal starts may use coordinates and earlier internal states,
        // so evaluate in order with what is known so far.
        for _pass in 0..2 {
            self.start.eval(&mut ws.start, t0, &x, u0, modes);
            for (i, xi) in x.iter_mut().enumerate() {
                *xi = self.start.root(&ws.start, i);
            }
        }
        let mut prev = x.clone();
        for _ in 0..ns {
            self.start.eval(&mut ws.start, t0, &x, u0, modes);
            for (i, xi) in x.iter_mut().enumerate() {
                *xi = self.start.root(&ws.start, i);
            }
            if x == prev {
                break;
            }
            prev.clone_from(&x);
        }
        x
    }

    /// x' = f(t, x, u) in the given modes. Returns false when the mass
    /// matrix is singular (the derivative is then NaN).
    pub fn derivative(
        &self,
        ws: &mut Workspace,
        t: f64,
        x: &[f64],
        u: &[f64],
        modes: &Modes,
        dx: &mut [f64],
    ) -> bool {
        let n = self.n;
        let k = ws
            .rhs
            .select(&self.rhs, &self.model, &ws.params, &modes.switches);
        let slot = &mut ws.rhs.slots[k];
        slot.prog.eval(&mut slot.regs, t, x, u, &modes.switches);
        dx[..n].copy_from_slice(&x[n..2 * n]);
        for j in 0..self.n_other {
            dx[2 * n + j] = slot.prog.root(&slot.regs, n * n + n + j);
        }
        if modes.friction.is_empty() && self.identity_mass {
            for i in 0..n {
                dx[n + i] = slot.prog.root(&slot.regs, n * n + i);
            }
            return dx[n..2 * n].iter().all(|a| a.is_finite());
        }
        // One and two coordinates without friction: solve in place (the
        // common case, and worth the few lines: no vectors touched).
        if modes.friction.is_empty() && n <= 2 {
            let r = |k: usize| slot.prog.root(&slot.regs, k);
            return if n == 1 {
                let m = r(0);
                dx[1] = r(1) / m;
                m > 0.0 && m.is_finite()
            } else if n == 2 {
                let (a, b, d, f0, f1) = (r(0), r(1), r(3), r(4), r(5));
                let det = a * d - b * b;
                dx[2] = (d * f0 - b * f1) / det;
                dx[3] = (a * f1 - b * f0) / det;
                det > 0.0 && a > 0.0 && det.is_finite()
            } else {
                true
            };
        }
        let ok = self.accelerations(ws, k, modes, None);
        for i in 0..n {
            dx[n + i] = if ok { ws.force[i] } else { f64::NAN };
        }
        ok
    }

    /// Solves M q'' = f (+ friction) into ws.force; with `hold`, also
    /// returns the friction torques of the stuck joints there.
    fn accelerations(
        &self,
        ws: &mut Workspace,
        slot: usize,
        modes: &Modes,
        hold: Option<&mut Vec<f64>>,
    ) -> bool {
        let n = self.n;
        if n == 0 {
            return true;
        }
        let Workspace {
            rhs, force, mass, ..
        } = ws;
        let Slot { prog, regs, .. } = &rhs.slots[slot];
        let root = |k: usize| prog.root(regs, k);
        for i in 0..n {
            force[i] = root(n * n + i);
        }
        let stride = n + 2;
        let mut stuck: Vec<usize> = Vec::new();
        for (k, m) in modes.friction.iter().enumerate() {
            let base = self.friction_base + k * stride;
            match m {
                FrictionMode::Stuck => stuck.push(k),
                FrictionMode::Positive | FrictionMode::Negative => {
                    let s = if *m == FrictionMode::Positive {
                        -1.0
                    } else {
                        1.0
                    };
                    let mu = root(base + n + 1);
                    for i in 0..n {
                        force[i] += s * mu * root(base + 1 + i);
                    }
                }
            }
        }
        if stuck.is_empty() {
            if n == 1 {
                let m = root(0);
                force[0] /= m;
                return m.is_finite() && m > 0.0;
            }
            if n == 2 {
                // Cramer's rule: cheaper than any factorisation at this size.
                let (a, b, d) = (root(0), root(1), root(3));
                let det = a * d - b * b;
                let (f0, f1) = (force[0], force[1]);
                force[0] = (d * f0 - b * f1) / det;
                force[1] = (a * f1 - b * f0) / det;
                return det.is_finite() && det > 0.0 && a > 0.0;
            }
            for r in 0..n {
                for c in 0..n {
                    mass[(r, c)] = root(r * n + c);
                }
            }
            // Cholesky in place on the workspace matrix (no allocation).
            let m = std::mem::replace(mass, DMatrix::zeros(0, 0));
            match nalgebra::linalg::Cholesky::new(m) {
                Some(ch) => {
                    ch.solve_mut(force);
                    *mass = ch.unpack_dirty();
                    true
                }
                None => {
                    *mass = DMatrix::zeros(n, n);
                    false
                }
            }
        } else {
            // Stuck joints: [M J^T; J 0] [q''; -lambda] = [f; 0], lambda the
            // friction torque that holds them. Rare, so allocation is fine.
            let k = stuck.len();
            let mut a = DMatrix::zeros(n + k, n + k);
            let mut b = DVector::zeros(n + k);
            for r in 0..n {
                for c in 0..n {
                    a[(r, c)] = root(r * n + c);
                }
                b[r] = force[r];
            }
            for (row, &fk) in stuck.iter().enumerate() {
                let base = self.friction_base + fk * stride;
                for i in 0..n {
                    let j = root(base + 1 + i);
                    a[(n + row, i)] = j;
                    a[(i, n + row)] = -j;
                }
            }
            match a.lu().solve(&b) {
                Some(sol) => {
                    for i in 0..n {
                        force[i] = sol[i];
                    }
                    if let Some(h) = hold {
                        h.clear();
                        h.extend((0..k).map(|r| sol[n + r]));
                    }
                    true
                }
                None => false,
            }
        }
    }

    /// Friction torque needed to keep each stuck joint stuck (in the order
    /// of `modes.friction` entries that are Stuck), and each friction's
    /// relative velocity and torque limit.
    pub fn friction_state(
        &self,
        ws: &mut Workspace,
        t: f64,
        x: &[f64],
        u: &[f64],
        modes: &Modes,
    ) -> FrictionState {
        let n = self.n;
        let sk = ws
            .rhs
            .select(&self.rhs, &self.model, &ws.params, &modes.switches);
        let slot = &mut ws.rhs.slots[sk];
        slot.prog.eval(&mut slot.regs, t, x, u, &modes.switches);
        let (prog, regs) = (&slot.prog, &slot.regs);
        let stride = n + 2;
        let velocity: Vec<f64> = (0..modes.friction.len())
            .map(|k| prog.root(regs, self.friction_base + k * stride))
            .collect();
        let limit: Vec<f64> = (0..modes.friction.len())
            .map(|k| prog.root(regs, self.friction_base + k * stride + n + 1))
            .collect();
        let jac: Vec<Vec<f64>> = (0..modes.friction.len())
            .map(|k| {
                (0..n)
                    .map(|i| prog.root(regs, self.friction_base + k * stride + 1 + i))
                    .collect()
            })
            .collect();
        let mut hold = Vec::new();
        self.accelerations(ws, sk, modes, Some(&mut hold));
        let mut held = vec![0.0; modes.friction.len()];
        let mut it = hold.into_iter();
        for (k, m) in modes.friction.iter().enumerate() {
            if *m == FrictionMode::Stuck {
                held[k] = it.next().unwrap_or(0.0);
            }
        }
        FrictionState {
            velocity,
            limit,
            held,
            jacobian: jac,
        }
    }

    pub fn n_switches(&self) -> usize {
        self.model.switches.len()
    }

    /// Every switch's zero-crossing function.
    pub fn zero_crossings(
        &self,
        ws: &mut Workspace,
        t: f64,
        x: &[f64],
        u: &[f64],
        modes: &[bool],
        out: &mut [f64],
    ) {
        let k = ws.zc.select(&self.zc, &self.model, &ws.params, modes);
        let slot = &mut ws.zc.slots[k];
        slot.prog.eval(&mut slot.regs, t, x, u, modes);
        for (j, o) in out.iter_mut().enumerate() {
            *o = slot.prog.root(&slot.regs, j);
        }
    }

    /// Every quantity (in `model.quantities` order), then every delay.
    pub fn quantities(
        &self,
        ws: &mut Workspace,
        t: f64,
        x: &[f64],
        u: &[f64],
        modes: &[bool],
        out: &mut [f64],
    ) {
        self.out.eval(&mut ws.out, t, x, u, modes);
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.out.root(&ws.out, k);
        }
    }

    pub fn n_quantity_roots(&self) -> usize {
        self.out.n_roots()
    }
}

/// What the friction logic needs at one state.
#[derive(Clone, Debug)]
pub struct FrictionState {
    pub velocity: Vec<f64>,
    pub limit: Vec<f64>,
    /// Torque holding each stuck joint (0 for slipping ones).
    pub held: Vec<f64>,
    pub jacobian: Vec<Vec<f64>>,
}
