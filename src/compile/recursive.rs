//! Equations of motion by the articulated-body algorithm, for large trees.
//!
//! The symbolic Lagrangian (mechanics.rs) expands M(q) and the velocity
//! terms into sums of products: readable for `msk ode` and small models,
//! but its size (and the compiler's work) grows like a high power of the
//! number of segments. Here the same dynamics are built as a numeric
//! recursion in the DAG: plain nodes (no canonical sums, only trivial
//! constant folding), one outward pass for velocities, one inward pass for
//! articulated inertias, one outward pass for accelerations (Featherstone,
//! "Rigid Body Dynamics Algorithms", ch. 7), each O(1) per segment. The IR
//! then holds M = I and f = q'', which every consumer reads unchanged.
//!
//! Planar spatial vectors are written about the world origin: a motion
//! (w, vx, vy) is the angular rate and the velocity of the body point at the
//! origin, a force (n, fx, fy) the moment about the origin and the force.
//! In these coordinates a joint's transform is the identity, so a relative
//! hinge at c is S = (1, c_y, -c_x) and a slider along e is S = (0, e_x, e_y).
//! An absolute hinge (its coordinate is the child's own angle) removes the
//! parent's rate about c: v = v_p + S (q' - w_p).

use super::Ctx;
use super::mechanics::{JointGeom, MassElement};
use crate::ir::expr::{Node, NodeId};
use crate::syntax::ast::JointKind;

type V3 = [NodeId; 3];
type M3 = [[NodeId; 3]; 3];

/// The recursion's results the compiler keeps.
pub struct Recursion {
    /// q'' per coordinate.
    pub accelerations: Vec<NodeId>,
    /// The articulated pivots D_i = S^T I^A S: all positive exactly when
    /// M(q) is positive definite (they are the pivots of its block LDL^T).
    pub pivots: Vec<NodeId>,
    pub kinetic: NodeId,
    pub potential: NodeId,
    /// Generalized gravity force per coordinate.
    pub gravity: Vec<NodeId>,
}

/// One moving segment of the tree, in outward order.
struct Body {
    joint: usize,
    /// Index (in the outward order) of the parent body; None for a fixed one.
    parent: Option<usize>,
    /// The parent's world angle.
    parent_phi: NodeId,
    absolute: bool,
}

/// Plain arithmetic with only the folding that keeps the recursion small
/// (0 and 1 entries of S and of the base velocity).
struct Plain<'d> {
    dag: &'d mut crate::ir::expr::Dag,
}

impl Plain<'_> {
    fn k(&mut self, v: f64) -> NodeId {
        self.dag.constant(v)
    }
    fn c(&self, a: NodeId) -> Option<f64> {
        self.dag.as_const(a)
    }
    fn add(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.c(a), self.c(b)) {
            (Some(x), Some(y)) => self.k(x + y),
            (Some(0.0), _) => b,
            (_, Some(0.0)) => a,
            _ => self.dag.plain(Node::Add(a, b)),
        }
    }
    fn sub(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.c(a), self.c(b)) {
            (Some(x), Some(y)) => self.k(x - y),
            (_, Some(0.0)) => a,
            (Some(0.0), _) => self.neg(b),
            _ => self.dag.plain(Node::Sub(a, b)),
        }
    }
    fn neg(&mut self, a: NodeId) -> NodeId {
        match (self.c(a), self.dag.node(a)) {
            (Some(x), _) => self.k(-x),
            (_, Node::Neg(b)) => b,
            _ => self.dag.plain(Node::Neg(a)),
        }
    }
    fn mul(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.c(a), self.c(b)) {
            (Some(x), Some(y)) => self.k(x * y),
            (Some(0.0), _) | (_, Some(0.0)) => self.k(0.0),
            (Some(1.0), _) => b,
            (_, Some(1.0)) => a,
            (Some(-1.0), _) => self.neg(b),
            (_, Some(-1.0)) => self.neg(a),
            _ => self.dag.plain(Node::Mul(a, b)),
        }
    }
    fn div(&mut self, a: NodeId, b: NodeId) -> NodeId {
        match (self.c(a), self.c(b)) {
            (Some(0.0), _) => a,
            (_, Some(1.0)) => a,
            _ => self.dag.plain(Node::Div(a, b)),
        }
    }
    fn sin(&mut self, a: NodeId) -> NodeId {
        self.dag.sin(a)
    }
    fn cos(&mut self, a: NodeId) -> NodeId {
        self.dag.cos(a)
    }
    fn dot(&mut self, a: V3, b: V3) -> NodeId {
        let t0 = self.mul(a[0], b[0]);
        let t1 = self.mul(a[1], b[1]);
        let t2 = self.mul(a[2], b[2]);
        let s = self.add(t0, t1);
        self.add(s, t2)
    }
    fn axpy(&mut self, y: V3, s: NodeId, x: V3) -> V3 {
        let mut out = y;
        for k in 0..3 {
            let t = self.mul(s, x[k]);
            out[k] = self.add(y[k], t);
        }
        out
    }
    fn vadd(&mut self, a: V3, b: V3) -> V3 {
        [
            self.add(a[0], b[0]),
            self.add(a[1], b[1]),
            self.add(a[2], b[2]),
        ]
    }
    fn mat_vec(&mut self, m: &M3, v: V3) -> V3 {
        [self.dot(m[0], v), self.dot(m[1], v), self.dot(m[2], v)]
    }
    /// A point (u, v) of a frame at `o` turned by phi (axis (sin, -cos)).
    fn world(
        &mut self,
        o: (NodeId, NodeId),
        s: NodeId,
        c: NodeId,
        u: NodeId,
        v: NodeId,
    ) -> (NodeId, NodeId) {
        let us = self.mul(u, s);
        let vc = self.mul(v, c);
        let vs = self.mul(v, s);
        let uc = self.mul(u, c);
        let dx = self.add(us, vc);
        let dy = self.sub(vs, uc);
        (self.add(o.0, dx), self.add(o.1, dy))
    }
    /// Motion cross product v x S (its angular part is zero in the plane).
    fn cross_motion(&mut self, v: V3, s: V3) -> V3 {
        let a = self.mul(v[0], s[2]);
        let b = self.mul(s[0], v[2]);
        let c = self.mul(v[0], s[1]);
        let d = self.mul(s[0], v[1]);
        let z = self.k(0.0);
        [z, self.sub(b, a), self.sub(c, d)]
    }
    /// Force cross product v x* h.
    fn cross_force(&mut self, v: V3, h: V3) -> V3 {
        let a = self.mul(v[1], h[2]);
        let b = self.mul(v[2], h[1]);
        let c = self.mul(v[0], h[2]);
        let d = self.mul(v[0], h[1]);
        [self.sub(a, b), self.neg(c), d]
    }
}

impl Ctx<'_> {
    /// Moving segments in outward order (parents first).
    fn outward_bodies(&self) -> Vec<Body> {
        let joints = &self.mech.joints;
        let mut order: Vec<usize> = Vec::with_capacity(joints.len());
        let mut placed = vec![false; joints.len()];
        while order.len() < joints.len() {
            let before = order.len();
            for (ji, g) in joints.iter().enumerate() {
                let parent_ready = !joints.iter().any(|p| p.child == g.parent)
                    || joints
                        .iter()
                        .position(|p| p.child == g.parent)
                        .is_some_and(|p| placed[p]);
                if !placed[ji] && parent_ready {
                    placed[ji] = true;
                    order.push(ji);
                }
            }
            if order.len() == before {
                break; // a loop was reported when the tree was built
            }
        }
        order
            .iter()
            .map(|&ji| {
                let g = &joints[ji];
                let parent = order.iter().position(|&p| joints[p].child == g.parent);
                let j = &self.file.joints[ji];
                Body {
                    joint: ji,
                    parent,
                    parent_phi: self.mech.frames[&g.parent].phi,
                    absolute: j.kind == JointKind::Hinge
                        && j.coordinate.as_ref().is_some_and(|c| c.absolute),
                }
            })
            .collect()
    }

    /// The articulated-body recursion for q'' given the generalized forces
    /// in `self.forces` (joints, muscles, inputs, drag; not gravity).
    pub(super) fn articulated(&mut self, gx: NodeId, gy: NodeId) -> Recursion {
        let n = self.mech.dof;
        let bodies = self.outward_bodies();
        let masses = self.mech.masses.clone();
        let seg_of: Vec<usize> = bodies
            .iter()
            .map(|b| {
                let child = &self.mech.joints[b.joint].child;
                self.file
                    .segments
                    .iter()
                    .position(|s| &s.name.name == child)
                    .unwrap_or(usize::MAX)
            })
            .collect();
        let geoms: Vec<JointGeom> = bodies
            .iter()
            .map(|b| self.mech.joints[b.joint].clone())
            .collect();
        let tau: Vec<NodeId> = bodies.iter().map(|b| self.forces[b.joint]).collect();
        let mut p = Plain { dag: &mut self.dag };
        let mut kin = Kinematics::new(&mut p, bodies.len());
        for (i, b) in bodies.iter().enumerate() {
            let own = masses.iter().filter(|e| e.seg == seg_of[i]);
            kin.body(&mut p, i, b, &geoms[i], n, own, (gx, gy));
        }
        let art = inward(&mut p, n, &bodies, &mut kin, &tau);
        let qdd = accelerations(&mut p, n, &bodies, &kin, &art, (gx, gy));
        let z = p.k(0.0);
        let mut pivots = vec![z; n];
        for (i, b) in bodies.iter().enumerate() {
            pivots[b.joint] = art.d[i];
        }
        Recursion {
            accelerations: qdd,
            pivots,
            kinetic: kin.kinetic,
            potential: kin.potential,
            gravity: art.gravity,
        }
    }
}

/// The first outward pass: each body's frame, joint axis, velocity, bias
/// acceleration, spatial inertia about its origin and gravity force, and
/// the energies.
struct Kinematics {
    z: NodeId,
    phi: Vec<NodeId>,
    origin: Vec<(NodeId, NodeId)>,
    axis: Vec<V3>,
    vel: Vec<V3>,
    bias: Vec<V3>,
    inertia: Vec<M3>,
    grav_force: Vec<V3>,
    kinetic: NodeId,
    potential: NodeId,
}

impl Kinematics {
    fn new(p: &mut Plain, nb: usize) -> Kinematics {
        let z = p.k(0.0);
        Kinematics {
            z,
            phi: vec![z; nb],
            origin: vec![(z, z); nb],
            axis: vec![[z; 3]; nb],
            vel: vec![[z; 3]; nb],
            bias: vec![[z; 3]; nb],
            inertia: vec![[[z; 3]; 3]; nb],
            grav_force: vec![[z; 3]; nb],
            kinetic: z,
            potential: z,
        }
    }

    /// Body i (its parent done): frame and motion, then its mass elements.
    #[allow(clippy::too_many_arguments)]
    fn body<'e>(
        &mut self,
        p: &mut Plain,
        i: usize,
        b: &Body,
        g: &JointGeom,
        n: usize,
        own: impl Iterator<Item = &'e MassElement>,
        gravity: (NodeId, NodeId),
    ) {
        let z = self.z;
        let q = p.dag.state(b.joint);
        let qd = p.dag.state(n + b.joint);
        let (pphi, po, pv) = match b.parent {
            Some(k) => (self.phi[k], self.origin[k], self.vel[k]),
            None => (b.parent_phi, (z, z), [z; 3]),
        };
        let (ps, pc) = (p.sin(pphi), p.cos(pphi));
        let (o, s) = match g.axis {
            None => {
                let c = p.world(po, ps, pc, g.pu, g.pv);
                let base = if b.absolute { z } else { pphi };
                let a = p.add(base, q);
                self.phi[i] = p.add(a, g.offset);
                let ny = p.neg(c.0);
                (c, [p.k(1.0), c.1, ny])
            }
            Some(beta) => {
                let (cb, sb) = (p.cos(beta), p.sin(beta));
                let qc = p.mul(q, cb);
                let qs = p.mul(q, sb);
                let u = p.add(g.pu, qc);
                let v = p.add(g.pv, qs);
                let o = p.world(po, ps, pc, u, v);
                let e = p.world((z, z), ps, pc, cb, sb);
                self.phi[i] = p.add(pphi, g.offset);
                (o, [z, e.0, e.1])
            }
        };
        self.origin[i] = o;
        self.axis[i] = s;
        let rho = if b.absolute { p.sub(qd, pv[0]) } else { qd };
        self.vel[i] = p.axpy(pv, rho, s);
        let vs = p.cross_motion(pv, s);
        self.bias[i] = [z, p.mul(vs[1], rho), p.mul(vs[2], rho)];
        self.masses(p, i, own, gravity);
    }

    /// Spatial inertia of body i's mass elements about its origin, the
    /// gravity force m g at each and its moment, and the energies.
    fn masses<'e>(
        &mut self,
        p: &mut Plain,
        i: usize,
        own: impl Iterator<Item = &'e MassElement>,
        (gx, gy): (NodeId, NodeId),
    ) {
        let z = self.z;
        let o = self.origin[i];
        let (fs, fc) = (p.sin(self.phi[i]), p.cos(self.phi[i]));
        let mut m3 = [[z; 3]; 3];
        let mut fg = [z; 3];
        for e in own {
            let (px, py) = p.world(o, fs, fc, e.u, e.v);
            let mx = p.mul(e.mass, px);
            let my = p.mul(e.mass, py);
            let r2 = {
                let a = p.mul(px, mx);
                let b = p.mul(py, my);
                p.add(a, b)
            };
            let i00 = p.add(e.inertia, r2);
            m3[0][0] = p.add(m3[0][0], i00);
            m3[0][1] = p.sub(m3[0][1], my);
            m3[0][2] = p.add(m3[0][2], mx);
            m3[1][1] = p.add(m3[1][1], e.mass);
            // Gravity: the force m g at p, its moment about the origin.
            let fx = p.mul(e.mass, gx);
            let fy = p.mul(e.mass, gy);
            let a = p.mul(px, fy);
            let bb = p.mul(py, fx);
            let nm = p.sub(a, bb);
            fg = [p.add(fg[0], nm), p.add(fg[1], fx), p.add(fg[2], fy)];
            let gxp = p.mul(fx, px);
            let gyp = p.mul(fy, py);
            let w = p.add(gxp, gyp);
            self.potential = p.sub(self.potential, w);
        }
        m3[1][0] = m3[0][1];
        m3[2][0] = m3[0][2];
        m3[2][2] = m3[1][1];
        self.inertia[i] = m3;
        self.grav_force[i] = fg;
        let h = p.mat_vec(&m3, self.vel[i]);
        let e2 = p.dot(self.vel[i], h);
        let half = p.k(0.5);
        let e = p.mul(half, e2);
        self.kinetic = p.add(self.kinetic, e);
    }
}

/// The inward pass's results per body: U = I^A S, D = S^T U, u = tau -
/// S^T p^A; and the generalized gravity force per coordinate.
struct Articulated {
    u_vec: Vec<V3>,
    d: Vec<NodeId>,
    u: Vec<NodeId>,
    gravity: Vec<NodeId>,
}

/// Inward: articulated inertias and forces, and the gravity torques.
fn inward(
    p: &mut Plain,
    n: usize,
    bodies: &[Body],
    kin: &mut Kinematics,
    tau: &[NodeId],
) -> Articulated {
    let (z, nb) = (kin.z, bodies.len());
    let mut ia: Vec<M3> = kin.inertia.clone();
    let mut pa: Vec<V3> = (0..nb)
        .map(|i| {
            let h = p.mat_vec(&kin.inertia[i], kin.vel[i]);
            p.cross_force(kin.vel[i], h)
        })
        .collect();
    let mut art = Articulated {
        u_vec: vec![[z; 3]; nb],
        d: vec![z; nb],
        u: vec![z; nb],
        gravity: vec![z; n],
    };
    let grav_force = &mut kin.grav_force;
    for i in (0..nb).rev() {
        let s = kin.axis[i];
        art.u_vec[i] = p.mat_vec(&ia[i], s);
        art.d[i] = p.dot(s, art.u_vec[i]);
        let sp = p.dot(s, pa[i]);
        art.u[i] = p.sub(tau[i], sp);
        let qg = p.dot(s, grav_force[i]);
        art.gravity[bodies[i].joint] = qg;
        let Some(k) = bodies[i].parent else { continue };
        let mut child = [[z; 3]; 3];
        for r in 0..3 {
            for c in r..3 {
                let uu = p.mul(art.u_vec[i][r], art.u_vec[i][c]);
                let t = p.div(uu, art.d[i]);
                child[r][c] = p.sub(ia[i][r][c], t);
                child[c][r] = child[r][c];
            }
        }
        let ic = p.mat_vec(&child, kin.bias[i]);
        let uud = p.div(art.u[i], art.d[i]);
        let mut fwd = p.vadd(pa[i], ic);
        fwd = p.axpy(fwd, uud, art.u_vec[i]);
        let mut gf = grav_force[i];
        if bodies[i].absolute {
            // A^T = 1 - e_w S^T: the parent does not take the torque
            // on the child's own angle.
            fwd[0] = p.sub(fwd[0], tau[i]);
            gf[0] = p.sub(gf[0], qg);
        }
        for r in 0..3 {
            for c in 0..3 {
                ia[k][r][c] = p.add(ia[k][r][c], child[r][c]);
            }
        }
        pa[k] = p.vadd(pa[k], fwd);
        grav_force[k] = p.vadd(grav_force[k], gf);
    }
    art
}

/// Outward: accelerations, from the base accelerating against gravity.
fn accelerations(
    p: &mut Plain,
    n: usize,
    bodies: &[Body],
    kin: &Kinematics,
    art: &Articulated,
    (gx, gy): (NodeId, NodeId),
) -> Vec<NodeId> {
    let z = kin.z;
    let ngx = p.neg(gx);
    let ngy = p.neg(gy);
    let base = [z, ngx, ngy];
    let mut acc = vec![[z; 3]; bodies.len()];
    let mut qdd = vec![z; n];
    for (i, b) in bodies.iter().enumerate() {
        let ap = b.parent.map(|k| acc[k]).unwrap_or(base);
        let mut a = p.vadd(ap, kin.bias[i]);
        if b.absolute {
            let t = p.neg(ap[0]);
            a = p.axpy(a, t, kin.axis[i]);
        }
        let ua = p.dot(art.u_vec[i], a);
        let num = p.sub(art.u[i], ua);
        let x = p.div(num, art.d[i]);
        qdd[b.joint] = x;
        acc[i] = p.axpy(a, x, kin.axis[i]);
    }
    qdd
}
