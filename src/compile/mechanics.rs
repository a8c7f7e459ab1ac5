//! Planar multibody mechanics for any tree of hinge and slider joints.
//!
//! Each segment has a frame: an origin (at its proximal joint) and an axis
//! angle phi measured counter-clockwise from straight down, so the axis is
//! e = (sin phi, -cos phi) and its normal n = (cos phi, sin phi). Positions
//! of every mass element are DAG expressions of the coordinates q; the
//! equations of motion follow from the Lagrangian by symbolic
//! differentiation:
//!
//!   M = sum_k m_k J_k^T J_k + I_k J_phi,k^T J_phi,k
//!   f = sum_k m_k J_k^T g - m_k J_k^T (dJ_k/dt q') + generalized joint,
//!       muscle and input forces
//!
//! where J_k = dp_k/dq. Nothing here is special-cased by chain length.

use super::lower::{Binding, Scope, show_dim};
use super::{Coord, Ctx};
use crate::diag::Diagnostic;
use crate::ir::expr::{Node, NodeId};
use crate::ir::{Friction, Quantity, State, StateKind, Switch};
use crate::syntax::ast::*;
use crate::units::{Dim, Unit};
use std::collections::HashMap;

#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub x: NodeId,
    pub y: NodeId,
    pub phi: NodeId,
}

#[derive(Clone, Debug)]
#[allow(dead_code)] // `kind`, `cx`, `cy` are kept for the joint's consumers to come
pub struct JointGeom {
    pub kind: JointKind,
    /// The joint's position in its parent's frame.
    pub pu: NodeId,
    pub pv: NodeId,
    /// World position of the joint centre.
    pub cx: NodeId,
    pub cy: NodeId,
    /// Relative coordinate of the joint (angle between the segments, or
    /// slider travel), its rate and d(rel)/dq.
    pub rel: NodeId,
    pub rel_rate: NodeId,
    pub jac: Vec<NodeId>,
    pub parent: String,
    pub child: String,
    /// A slider's direction in its parent's frame.
    pub axis: Option<NodeId>,
    /// The child frame's constant rotation.
    pub offset: NodeId,
}

#[derive(Clone, Debug)]
pub struct MassElement {
    /// The segment it belongs to.
    pub seg: usize,
    pub mass: NodeId,
    pub x: NodeId,
    pub y: NodeId,
    pub phi: NodeId,
    /// Inertia about the element's own centre of mass.
    pub inertia: NodeId,
    /// Its centre in the segment's frame.
    pub u: NodeId,
    pub v: NodeId,
}

/// How the equations of motion are built.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Form {
    /// The expanded Lagrangian below (readable; `msk ode`).
    Symbolic,
    /// The articulated-body recursion (recursive.rs): M = I, f = q''.
    Recursive,
    /// Recursive from `RECURSIVE_FROM` coordinates on, and for no model
    /// with Coulomb friction (whose stuck constraint needs M itself).
    #[default]
    Auto,
}

/// Coordinates from which the recursion is faster than the expanded
/// equations, both to compile and per evaluation (measured: README).
pub const RECURSIVE_FROM: usize = 4;

/// A planar pose: origin (along, across) and angle, in some frame.
#[derive(Clone, Copy, Debug)]
pub struct Pose {
    pub u: NodeId,
    pub v: NodeId,
    pub angle: NodeId,
}

#[derive(Clone, Debug)]
pub struct Local {
    pub parent: Option<String>,
    pub pose: Pose,
}

#[derive(Default)]
pub struct Mechanics {
    /// Each segment's frame in its parent's frame (fixed segments: in the
    /// world), to compose relative poses without world angles.
    pub local: HashMap<String, Local>,
    pub dof: usize,
    pub gx: Option<NodeId>,
    pub gy: Option<NodeId>,
    pub frames: HashMap<String, Frame>,
    pub joints: Vec<JointGeom>,
    pub masses: Vec<MassElement>,
    pub drags: Vec<(NodeId, NodeId)>,
    pub mass_matrix: Vec<NodeId>,
    pub form: Form,
    /// Recursive form: the articulated pivots, positive exactly where M is
    /// positive definite (checked over the range instead of M).
    pub pivots: Vec<NodeId>,
}

impl Ctx<'_> {
    pub(super) fn build_gravity(&mut self) {
        let f = self.file;
        let Some(g) = f.gravity.first() else {
            let span = f.name.as_ref().map(|n| n.span).unwrap_or_default();
            self.push(
                Diagnostic::error("the model declares no gravity")
                    .at(span)
                    .help("add `gravity 9.81 m/s^2 down` (or `gravity 0 m/s^2` for a model without it)"),
            );
            return;
        };
        let Some(mag) = self.lower_as(&g.magnitude, Scope::Static, Dim::ACCELERATION, "gravity")
        else {
            return;
        };
        let (sx, cy) = match &g.direction {
            GravityDir::Down => (self.dag.constant(0.0), self.dag.constant(1.0)),
            GravityDir::Angle(a) => {
                let Some(a) =
                    self.lower_as(a, Scope::Static, Dim::ANGLE, "the direction of gravity")
                else {
                    return;
                };
                (self.dag.sin(a), self.dag.cos(a))
            }
        };
        // g points along (sin gamma, -cos gamma), gamma from straight down.
        self.mech.gx = Some(self.dag.mul(mag, sx));
        let gy = self.dag.mul(mag, cy);
        self.mech.gy = Some(self.dag.neg(gy));
    }

    fn segment(&self, name: &str) -> Option<&Segment> {
        self.file.segments.iter().find(|s| s.name.name == name)
    }

    fn unknown_segment(&mut self, id: &Ident) {
        let hint = super::names::closest(
            &id.name,
            self.file.segments.iter().map(|s| s.name.name.as_str()),
        );
        let mut d = Diagnostic::error(format!("unknown segment `{}`", id.name))
            .at(id.span)
            .label("no such segment");
        if let Some(h) = hint {
            d = d.help(format!("did you mean `{h}`?"));
        }
        self.push(d);
    }

    /// Kinematic tree: frames of every segment, coordinates and their states.
    pub(super) fn build_tree(&mut self) {
        let f = self.file;
        if !self.check_topology() {
            return;
        }
        // A joint without a coordinate was reported with the names.
        if self.has_errors() || f.joints.iter().any(|j| j.coordinate.is_none()) {
            return;
        }
        let n = f.joints.len();
        self.mech.dof = n;
        self.coordinate_states();
        self.forces = vec![self.dag.constant(0.0); n];
        self.fixed_frames();
        self.joint_frames();
    }

    /// Errors for a tree that cannot be built: no segments, no ground, an
    /// unknown or self-connected segment, a segment moved twice or by
    /// nothing. False when it cannot even be checked further.
    fn check_topology(&mut self) -> bool {
        let f = self.file;
        if f.segments.is_empty() {
            let span = f.name.as_ref().map(|n| n.span).unwrap_or_default();
            self.push(
                Diagnostic::error("the model has no segments")
                    .at(span)
                    .help("declare at least a fixed segment and one moving segment with a joint"),
            );
            return false;
        }
        if !f
            .segments
            .iter()
            .any(|s| matches!(s.kind, SegmentKind::Fixed { .. }))
        {
            self.push(
                Diagnostic::error("the model has no fixed segment")
                    .at(f.segments[0].name.span)
                    .help("declare the ground, e.g. `segment ground fixed`"),
            );
            return false;
        }
        let mut child_of: HashMap<&str, usize> = HashMap::new();
        for (ji, j) in f.joints.iter().enumerate() {
            let mut ok = true;
            for id in [&j.parent, &j.child] {
                if self.segment(&id.name).is_none() {
                    self.unknown_segment(id);
                    ok = false;
                }
            }
            if !ok {
                // The child is still attached (by this broken joint): no
                // second error that it hangs from nothing.
                if self.segment(&j.child.name).is_some() {
                    child_of.entry(&j.child.name).or_insert(ji);
                }
                continue;
            }
            if j.parent.name == j.child.name {
                self.push(
                    Diagnostic::error("a joint cannot connect a segment to itself")
                        .at(j.child.span),
                );
                continue;
            }
            if let Some(Segment {
                kind: SegmentKind::Fixed { .. },
                ..
            }) = self.segment(&j.child.name)
            {
                self.push(
                    Diagnostic::error(format!(
                        "`{}` is fixed and cannot be moved by joint `{}`",
                        j.child.name, j.name.name
                    ))
                    .at(j.child.span)
                    .help("the segment after `->` is the one the joint moves"),
                );
                continue;
            }
            if let Some(prev) = child_of.insert(&j.child.name, ji) {
                self.push(
                    Diagnostic::error(format!(
                        "`{}` is already moved by joint `{}`; each segment hangs from one joint",
                        j.child.name, f.joints[prev].name.name
                    ))
                    .at(j.child.span),
                );
            }
        }
        for s in &f.segments {
            if matches!(s.kind, SegmentKind::Moving(_))
                && !child_of.contains_key(s.name.name.as_str())
            {
                self.push(
                    Diagnostic::error(format!(
                        "segment `{}` is not attached by any joint",
                        s.name.name
                    ))
                    .at(s.name.span)
                    .help(format!(
                        "add `joint NAME hinge PARENT -> {} {{ coordinate ... }}`",
                        s.name.name
                    )),
                );
            }
        }
        true
    }

    /// States (coordinates, then velocities) and their names' bindings.
    fn coordinate_states(&mut self) {
        let f = self.file;
        let n = f.joints.len();
        for (ji, j) in f.joints.iter().enumerate() {
            let c = j
                .coordinate
                .as_ref()
                .expect("every joint has a coordinate (checked above)");
            let dim = if j.kind == JointKind::Hinge {
                Dim::ANGLE
            } else {
                Dim::LENGTH
            };
            let start = match &c.start {
                Some(e) => self
                    .lower_as(e, Scope::Static, dim, "a start position")
                    .unwrap_or_else(|| self.dag.constant(0.0)),
                None => self.dag.constant(0.0),
            };
            let unit = if j.kind == JointKind::Hinge {
                Unit::si(Dim::ANGLE)
            } else {
                Unit::si(Dim::LENGTH)
            };
            self.states.push(State {
                name: c.name.name.clone(),
                unit,
                kind: StateKind::Position(ji),
                start,
            });
            self.coords.push(Coord {
                name: c.name.name.clone(),
                joint: ji,
                span: c.name.span,
            });
        }
        for (ji, j) in f.joints.iter().enumerate() {
            let c = j
                .coordinate
                .as_ref()
                .expect("every joint has a coordinate (checked above)");
            let dim = if j.kind == JointKind::Hinge {
                Dim::ANGULAR_VELOCITY
            } else {
                Dim::VELOCITY
            };
            let start = match &c.velocity {
                Some(e) => self
                    .lower_as(e, Scope::Static, dim, "a start velocity")
                    .unwrap_or_else(|| self.dag.constant(0.0)),
                None => self.dag.constant(0.0),
            };
            self.states.push(State {
                name: format!("{}_dot", c.name.name),
                unit: Unit::si(dim),
                kind: StateKind::Velocity(ji),
                start,
            });
        }
        for (ji, j) in f.joints.iter().enumerate() {
            let c = j
                .coordinate
                .as_ref()
                .expect("every joint has a coordinate (checked above)");
            let (pd, vd) = if j.kind == JointKind::Hinge {
                (Dim::ANGLE, Dim::ANGULAR_VELOCITY)
            } else {
                (Dim::LENGTH, Dim::VELOCITY)
            };
            let q = self.dag.state(ji);
            let qd = self.dag.state(n + ji);
            self.bindings
                .insert(c.name.name.clone(), Binding::Dynamic(q, pd));
            self.bindings
                .insert(format!("{}_dot", c.name.name), Binding::Dynamic(qd, vd));
        }
    }

    /// The fixed segments' frames, where the tree starts.
    fn fixed_frames(&mut self) {
        for s in &self.file.segments {
            if let SegmentKind::Fixed { angle } = &s.kind {
                let phi = match angle {
                    Some(a) => self
                        .lower_as(a, Scope::Static, Dim::ANGLE, "a segment angle")
                        .unwrap_or_else(|| self.dag.constant(0.0)),
                    None => self.dag.constant(0.0),
                };
                let z = self.dag.constant(0.0);
                self.mech
                    .frames
                    .insert(s.name.name.clone(), Frame { x: z, y: z, phi });
                self.mech.local.insert(
                    s.name.name.clone(),
                    Local {
                        parent: None,
                        pose: Pose {
                            u: z,
                            v: z,
                            angle: phi,
                        },
                    },
                );
            }
        }
    }

    /// Each joint's frame, outward from the fixed segments; a joint never
    /// reached hangs in a loop.
    fn joint_frames(&mut self) {
        let f = self.file;
        let mut geoms: Vec<Option<JointGeom>> = vec![None; f.joints.len()];
        loop {
            let mut progress = false;
            for (ji, j) in f.joints.iter().enumerate() {
                if geoms[ji].is_some() {
                    continue;
                }
                let Some(pf) = self.mech.frames.get(&j.parent.name).copied() else {
                    continue;
                };
                let g = self.joint_frame(ji, j, pf);
                geoms[ji] = Some(g);
                progress = true;
            }
            if !progress {
                break;
            }
        }
        for (ji, g) in geoms.iter().enumerate() {
            if g.is_none() {
                let j = &f.joints[ji];
                self.push(
                    Diagnostic::error(format!(
                        "joint `{}` does not connect to a fixed segment (the chain forms a loop)",
                        j.name.name
                    ))
                    .at(j.span),
                );
            }
        }
        self.mech.joints = geoms.into_iter().flatten().collect();
    }

    fn compose(&mut self, a: Pose, b: Pose) -> Pose {
        let (u, v) = self.apply(a, b.u, b.v);
        Pose {
            u,
            v,
            angle: self.dag.add(a.angle, b.angle),
        }
    }

    /// A point (u, v) of a frame whose pose is `p`, in the outer frame.
    pub(super) fn apply(&mut self, p: Pose, u: NodeId, v: NodeId) -> (NodeId, NodeId) {
        let c = self.dag.cos(p.angle);
        let s = self.dag.sin(p.angle);
        let uc = self.dag.mul(u, c);
        let vs = self.dag.mul(v, s);
        let us = self.dag.mul(u, s);
        let vc = self.dag.mul(v, c);
        let x = self.dag.sub(uc, vs);
        let y = self.dag.add(us, vc);
        (self.dag.add(p.u, x), self.dag.add(p.v, y))
    }

    fn inverse(&mut self, p: Pose) -> Pose {
        let angle = self.dag.neg(p.angle);
        let z = self.dag.constant(0.0);
        let (u, v) = self.apply(Pose { u: z, v: z, angle }, p.u, p.v);
        Pose {
            u: self.dag.neg(u),
            v: self.dag.neg(v),
            angle,
        }
    }

    fn chain(&self, seg: &str) -> Vec<String> {
        let mut out = vec![seg.to_string()];
        let mut cur = seg.to_string();
        while let Some(Local {
            parent: Some(p), ..
        }) = self.mech.local.get(&cur)
        {
            if out.contains(p) {
                break;
            }
            out.push(p.clone());
            cur = p.clone();
        }
        out
    }

    /// Pose of `seg`'s frame in the frame of its ancestor `anc` (or in the
    /// world when `anc` is None).
    fn pose_up(&mut self, seg: &str, anc: Option<&str>) -> Pose {
        let z = self.dag.constant(0.0);
        let mut t = Pose {
            u: z,
            v: z,
            angle: z,
        };
        let mut cur = seg.to_string();
        loop {
            if Some(cur.as_str()) == anc {
                return t;
            }
            let Some(l) = self.mech.local.get(&cur).cloned() else {
                return t;
            };
            t = self.compose(l.pose, t);
            match l.parent {
                Some(p) => cur = p,
                None => return t,
            }
        }
    }

    /// Pose of `seg`'s frame in `frame`'s coordinates, through their lowest
    /// common ancestor so that only relative joint angles appear.
    pub(super) fn pose_in(&mut self, seg: &str, frame: &str) -> Pose {
        let a = self.chain(seg);
        let b = self.chain(frame);
        let common = b.iter().find(|x| a.contains(x)).cloned();
        let to_common = self.pose_up(seg, common.as_deref());
        let frame_in_common = self.pose_up(frame, common.as_deref());
        let inv = self.inverse(frame_in_common);
        self.compose(inv, to_common)
    }

    /// World position of a point given in a segment's frame.
    pub(super) fn world(&mut self, f: Frame, u: NodeId, v: NodeId) -> (NodeId, NodeId) {
        let s = self.dag.sin(f.phi);
        let c = self.dag.cos(f.phi);
        let us = self.dag.mul(u, s);
        let vc = self.dag.mul(v, c);
        let uc = self.dag.mul(u, c);
        let vs = self.dag.mul(v, s);
        let dx = self.dag.add(us, vc);
        let dy = self.dag.sub(vs, uc);
        (self.dag.add(f.x, dx), self.dag.add(f.y, dy))
    }

    pub(super) fn point(&mut self, p: &Point) -> (NodeId, NodeId) {
        let u = self
            .lower_as(&p.along, Scope::Static, Dim::LENGTH, "a position")
            .unwrap_or_else(|| self.dag.constant(0.0));
        let v = match &p.across {
            Some(e) => self
                .lower_as(e, Scope::Static, Dim::LENGTH, "a position")
                .unwrap_or_else(|| self.dag.constant(0.0)),
            None => self.dag.constant(0.0),
        };
        (u, v)
    }

    fn joint_frame(&mut self, ji: usize, j: &Joint, pf: Frame) -> JointGeom {
        let n = self.mech.dof;
        let (au, av) = match &j.at {
            Some(p) => self.point(p),
            None => (self.dag.constant(0.0), self.dag.constant(0.0)),
        };
        let offset = match &j.offset {
            Some(e) => {
                // The child frame's rotation, for hinges and sliders alike.
                self.lower_as(e, Scope::Static, Dim::ANGLE, "a joint offset")
                    .unwrap_or_else(|| self.dag.constant(0.0))
            }
            None => self.dag.constant(0.0),
        };
        let q = self.dag.state(ji);
        let absolute = j.coordinate.as_ref().is_some_and(|c| c.absolute);
        let mut slider_axis = None;
        let (cf, rel) = match j.kind {
            JointKind::Hinge => {
                let (cx, cy) = self.world(pf, au, av);
                let base = if absolute {
                    self.dag.constant(0.0)
                } else {
                    pf.phi
                };
                let s = self.dag.add(base, q);
                let phi = self.dag.add(s, offset);
                let d = self.dag.sub(phi, pf.phi);
                let rel = self.dag.sub(d, offset);
                let pose = Pose {
                    u: au,
                    v: av,
                    angle: d,
                };
                self.mech.local.insert(
                    j.child.name.clone(),
                    Local {
                        parent: Some(j.parent.name.clone()),
                        pose,
                    },
                );
                (Frame { x: cx, y: cy, phi }, rel)
            }
            JointKind::Slider => {
                if absolute {
                    self.push(
                        Diagnostic::warning("`absolute` has no meaning for a slider; ignored")
                            .at(j.span),
                    );
                }
                let beta = match &j.axis {
                    Some(e) => self
                        .lower_as(e, Scope::Static, Dim::ANGLE, "a slider axis")
                        .unwrap_or_else(|| self.dag.constant(0.0)),
                    None => self.dag.constant(0.0),
                };
                slider_axis = Some(beta);
                let cb = self.dag.cos(beta);
                let sb = self.dag.sin(beta);
                let qc = self.dag.mul(q, cb);
                let qs = self.dag.mul(q, sb);
                let u = self.dag.add(au, qc);
                let v = self.dag.add(av, qs);
                let (cx, cy) = self.world(pf, u, v);
                let phi = self.dag.add(pf.phi, offset);
                let pose = Pose {
                    u,
                    v,
                    angle: offset,
                };
                self.mech.local.insert(
                    j.child.name.clone(),
                    Local {
                        parent: Some(j.parent.name.clone()),
                        pose,
                    },
                );
                (Frame { x: cx, y: cy, phi }, q)
            }
        };
        self.mech.frames.insert(j.child.name.clone(), cf);
        let (jcx, jcy) = self.world(pf, au, av);
        let jac: Vec<NodeId> = (0..n)
            .map(|i| self.dag.diff(rel, Node::State(i as u32)))
            .collect();
        let mut terms = Vec::new();
        for (i, &ji_) in jac.iter().enumerate() {
            let qd = self.dag.state(n + i);
            terms.push(self.dag.mul(ji_, qd));
        }
        let rel_rate = self.dag.sum(terms);
        JointGeom {
            kind: j.kind,
            pu: au,
            pv: av,
            cx: jcx,
            cy: jcy,
            rel,
            rel_rate,
            jac,
            parent: j.parent.name.clone(),
            child: j.child.name.clone(),
            axis: slider_axis,
            offset,
        }
    }

    /// Adds a torque acting on a relative joint coordinate to f.
    pub(super) fn add_generalized(&mut self, torque: NodeId, jac: &[NodeId]) {
        for (i, &j) in jac.iter().enumerate() {
            let t = self.dag.mul(torque, j);
            self.forces[i] = self.dag.add(self.forces[i], t);
        }
    }

    /// d(expr)/dq for every coordinate.
    pub(super) fn gradient_q(&mut self, e: NodeId) -> Vec<NodeId> {
        (0..self.mech.dof)
            .map(|i| self.dag.diff(e, Node::State(i as u32)))
            .collect()
    }

    /// d(expr)/dt along the motion, sum_i d(expr)/dq_i q_i'.
    pub(super) fn rate(&mut self, e: NodeId) -> NodeId {
        let n = self.mech.dof;
        let g = self.gradient_q(e);
        let mut terms = Vec::new();
        for (i, gi) in g.into_iter().enumerate() {
            let qd = self.dag.state(n + i);
            terms.push(self.dag.mul(gi, qd));
        }
        self.dag.sum(terms)
    }

    fn rotates(&self, phi: NodeId) -> bool {
        let deps = self.dag.reachable(&[phi]);
        deps.iter()
            .any(|d| matches!(self.dag.node(*d), Node::State(_)))
    }

    /// Mass elements of every moving segment, with sanity checks.
    pub(super) fn build_bodies(&mut self) {
        let f = self.file;
        for (seg_index, s) in f.segments.iter().enumerate() {
            let SegmentKind::Moving(body) = &s.kind else {
                continue;
            };
            let Some(frame) = self.mech.frames.get(&s.name.name).copied() else {
                continue;
            };
            self.build_body(seg_index, s, body, frame);
        }
    }

    /// One moving segment: its mass element, its loads and its drag.
    fn build_body(&mut self, seg_index: usize, s: &Segment, body: &SegmentBody, frame: Frame) {
        let Some(m) = self.segment_mass(s, body) else {
            return;
        };
        let (cu, cv) = match &body.com {
            Some(p) => self.point(p),
            None => (self.dag.constant(0.0), self.dag.constant(0.0)),
        };
        let c2 = {
            let a = self.dag.powi(cu, 2);
            let b = self.dag.powi(cv, 2);
            self.dag.add(a, b)
        };
        let m_c2 = self.dag.mul(m, c2);
        let Some((i_com, ijv, used_desc)) = self.segment_inertia(s, body, frame, m, m_c2) else {
            return;
        };
        self.check_inertias(s, body, m, m_c2, ijv, &used_desc);
        let (x, y) = self.world(frame, cu, cv);
        self.mech.masses.push(MassElement {
            seg: seg_index,
            mass: m,
            x,
            y,
            phi: frame.phi,
            inertia: i_com,
            u: cu,
            v: cv,
        });
        self.body_loads(seg_index, body, frame);
        self.body_drag(body, frame);
    }

    /// A segment's own mass, which must be positive.
    fn segment_mass(&mut self, s: &Segment, body: &SegmentBody) -> Option<NodeId> {
        let Some(mass_e) = &body.mass else {
            self.push(
                Diagnostic::error(format!("segment `{}` has no mass", s.name.name))
                    .at(s.name.span)
                    .help("add `mass 1.2 kg`"),
            );
            return None;
        };
        let (m, mv) = self.lower_value(mass_e, Dim::MASS, "a mass")?;
        if !(mv > 0.0) {
            self.push(
                Diagnostic::error(format!("the mass of `{}` must be positive, found {mv} kg", s.name.name))
                    .at(mass_e.span)
                    .help("a segment's own mass cannot be zero or negative; a hand-held weight is a `load`"),
            );
            return None;
        }
        Some(m)
    }

    /// Inertia about the centre of mass, its value about the joint (frame
    /// origin), and how it was declared; errors for a missing, doubled or
    /// impossible one.
    fn segment_inertia(
        &mut self,
        s: &Segment,
        body: &SegmentBody,
        frame: Frame,
        m: NodeId,
        m_c2: NodeId,
    ) -> Option<(NodeId, f64, String)> {
        let used: Vec<&Inertia> = body.inertia.iter().filter(|i| !i.check_only).collect();
        if used.len() > 1 {
            self.push(
                Diagnostic::error(format!(
                    "segment `{}` declares its inertia twice",
                    s.name.name
                ))
                .at(used[1].span)
                .help("keep one; write `check inertia ...` for a value to compare against"),
            );
            return None;
        }
        let rotates = self.rotates(frame.phi);
        let (i_com, i_joint, used_desc) = match used.first() {
            Some(spec) => self.inertia_of(spec, m, m_c2, body)?,
            None => {
                if rotates {
                    self.push(
                        Diagnostic::error(format!("segment `{}` has no inertia", s.name.name))
                            .at(s.name.span)
                            .help("add e.g. `inertia 0.03 kg m^2 about joint` or `inertia cylinder(radius = 35 mm, length = 340 mm) about joint`"),
                    );
                    return None;
                }
                let z = self.dag.constant(0.0);
                (z, m_c2, String::new())
            }
        };
        let icv = self.eval_static(i_com);
        let ijv = self.eval_static(i_joint);
        if icv < -1e-12 * ijv.abs().max(1e-12) {
            let span = used.first().map(|u| u.span).unwrap_or(s.name.span);
            self.push(
                Diagnostic::error(format!(
                    "the inertia of `{}` about its joint ({ijv:.4e} kg m^2) is less than m d^2 = {:.4e} kg m^2 of its centre of mass",
                    s.name.name,
                    self.eval_static(m_c2)
                ))
                .at(span)
                .help("no body has a negative inertia about its centre of mass: check the value, `about com`/`about joint`, or the com"),
            );
            return None;
        }
        Some((i_com, ijv, used_desc))
    }

    /// `check inertia` lines: a warning when one is more than 5 % from the
    /// inertia used (ijv about the joint).
    fn check_inertias(
        &mut self,
        s: &Segment,
        body: &SegmentBody,
        m: NodeId,
        m_c2: NodeId,
        ijv: f64,
        used_desc: &str,
    ) {
        for chk in body.inertia.iter().filter(|i| i.check_only) {
            let Some((_, cj, _)) = self.inertia_of(chk, m, m_c2, body) else {
                continue;
            };
            let cspan = match &chk.spec {
                InertiaSpec::Value(e) => e.span,
                InertiaSpec::Shape { span, .. } => *span,
            };
            let cdesc = format!(
                "`{}`",
                self.src.text.get(cspan.start..cspan.end).unwrap_or("value")
            );
            let cjv = self.eval_static(cj);
            let rel = (cjv - ijv).abs() / ijv.abs().max(cjv.abs()).max(1e-300);
            if rel > 0.05 {
                self.push(
                    Diagnostic::warning(format!(
                        "redundant data disagree: the inertia of `{}` about its joint is {ijv:.4} kg m^2{used_desc}, but the checked {cdesc} is {cjv:.4} kg m^2 ({:.0} % apart)",
                        s.name.name,
                        100.0 * rel
                    ))
                    .at(chk.span)
                    .label(format!("{cjv:.4} kg m^2"))
                    .help("one of the two is wrong; the value used is the `inertia` line"),
                );
            }
        }
    }

    /// Point masses a segment carries (`load`).
    fn body_loads(&mut self, seg_index: usize, body: &SegmentBody, frame: Frame) {
        for load in &body.loads {
            let Some((lm, lmv)) = self.lower_value(&load.mass, Dim::MASS, "a load mass") else {
                continue;
            };
            if lmv < 0.0 {
                self.push(
                    Diagnostic::error(format!("a load mass must not be negative, found {lmv} kg"))
                        .at(load.mass.span),
                );
                continue;
            }
            let (lu, lv) = self.point(&load.at);
            let (lx, ly) = self.world(frame, lu, lv);
            let z = self.dag.constant(0.0);
            self.mech.masses.push(MassElement {
                seg: seg_index,
                mass: lm,
                x: lx,
                y: ly,
                phi: frame.phi,
                inertia: z,
                u: lu,
                v: lv,
            });
        }
    }

    /// Quadratic air or water drag on a segment's rotation.
    fn body_drag(&mut self, body: &SegmentBody, frame: Frame) {
        if let Some(d) = &body.drag
            && let Some((c, cv)) = self.lower_value(
                d,
                Dim::INERTIA,
                "a quadratic drag coefficient (N m s^2/rad^2)",
            )
        {
            if cv < 0.0 {
                self.push(Diagnostic::error("a drag coefficient must not be negative").at(d.span));
            } else {
                self.mech.drags.push((c, frame.phi));
            }
        }
    }

    /// (inertia about com, inertia about joint, description) of one spec.
    fn inertia_of(
        &mut self,
        spec: &Inertia,
        m: NodeId,
        m_c2: NodeId,
        _body: &SegmentBody,
    ) -> Option<(NodeId, NodeId, String)> {
        match &spec.spec {
            InertiaSpec::Value(e) => {
                let (v, vv) = self.lower_value(e, Dim::INERTIA, "an inertia")?;
                if vv < 0.0 {
                    self.push(
                        Diagnostic::error(format!(
                            "an inertia must not be negative, found {vv} kg m^2"
                        ))
                        .at(e.span),
                    );
                    return None;
                }
                Some(match spec.about {
                    About::Com => (
                        v,
                        self.dag.add(v, m_c2),
                        " (declared about the centre of mass)".into(),
                    ),
                    About::Joint => (self.dag.sub(v, m_c2), v, " (declared)".into()),
                })
            }
            InertiaSpec::Shape { kind, args, span } => {
                let allowed: &[&str] = match kind {
                    ShapeKind::Bar => &["length", "width", "mass"],
                    ShapeKind::Cylinder => &["radius", "length", "mass"],
                    ShapeKind::Rod => &["length", "mass"],
                };
                let kname = match kind {
                    ShapeKind::Bar => "bar",
                    ShapeKind::Cylinder => "cylinder",
                    ShapeKind::Rod => "rod",
                };
                let mut vals: HashMap<&str, NodeId> = HashMap::new();
                for (k, e) in args {
                    if !allowed.contains(&k.name.as_str()) {
                        self.push(
                            Diagnostic::error(format!("`{kname}` has no argument `{}`", k.name))
                                .at(k.span)
                                .help(format!("its arguments are {}", allowed.join(", "))),
                        );
                        return None;
                    }
                    let dim = if k.name == "mass" {
                        Dim::MASS
                    } else {
                        Dim::LENGTH
                    };
                    let (n, v) = self.lower_value(e, dim, &format!("`{}`", k.name))?;
                    if !(v > 0.0) {
                        self.push(
                            Diagnostic::error(format!("`{}` of a shape must be positive", k.name))
                                .at(e.span),
                        );
                        return None;
                    }
                    vals.insert(
                        allowed
                            .iter()
                            .find(|a| **a == k.name)
                            .copied()
                            .unwrap_or("mass"),
                        n,
                    );
                }
                for need in allowed.iter().filter(|a| **a != "mass") {
                    if !vals.contains_key(need) {
                        self.push(
                            Diagnostic::error(format!("`{kname}` needs `{need} = ...`"))
                                .at(*span)
                                .help(format!(
                                    "e.g. `{kname}({})`",
                                    allowed
                                        .iter()
                                        .filter(|a| **a != "mass")
                                        .map(|a| format!("{a} = ..."))
                                        .collect::<Vec<_>>()
                                        .join(", ")
                                )),
                        );
                        return None;
                    }
                }
                let ms = vals.get("mass").copied().unwrap_or(m);
                let l = vals["length"];
                let l2 = self.dag.powi(l, 2);
                let twelve = self.dag.constant(12.0);
                let i_c = match kind {
                    ShapeKind::Bar => {
                        let w2 = self.dag.powi(vals["width"], 2);
                        let s = self.dag.add(l2, w2);
                        let ms_ = self.dag.mul(ms, s);
                        self.dag.div(ms_, twelve)
                    }
                    ShapeKind::Cylinder => {
                        let r2 = self.dag.powi(vals["radius"], 2);
                        let four = self.dag.constant(4.0);
                        let a = self.dag.div(r2, four);
                        let b = self.dag.div(l2, twelve);
                        let s = self.dag.add(a, b);
                        self.dag.mul(ms, s)
                    }
                    ShapeKind::Rod => {
                        let ml = self.dag.mul(ms, l2);
                        self.dag.div(ml, twelve)
                    }
                };
                let desc = format!(
                    " (from a {kname} {})",
                    if spec.about == About::Com {
                        "centred on the centre of mass"
                    } else {
                        "extending from the joint"
                    }
                );
                Some(match spec.about {
                    // Centred on the centre of mass.
                    About::Com => (i_c, self.dag.add(i_c, m_c2), desc),
                    // Extending from the joint along the axis: its centroid at l/2.
                    About::Joint => {
                        let four = self.dag.constant(4.0);
                        let ml2 = self.dag.mul(ms, l2);
                        let pa = self.dag.div(ml2, four);
                        let ij = self.dag.add(i_c, pa);
                        (self.dag.sub(ij, m_c2), ij, desc)
                    }
                })
            }
        }
    }

    /// Damping, limits, friction of every joint.
    pub(super) fn build_joint_torques(&mut self) {
        let f = self.file;
        for (ji, j) in f.joints.iter().enumerate() {
            let Some(g) = self.mech.joints.get(ji).cloned() else {
                continue;
            };
            let dims = JointDims::of(j);
            let damping_torque = self.joint_damping(j, &g, &dims);
            let limit_torque = self.joint_limits(j, &g, &dims);
            self.check_limit_order(j, dims.pos);
            self.add_generalized(limit_torque, &g.jac);
            self.joint_friction(j, &g, &dims);
            let name = &j.name.name;
            let what = if dims.hinge { "angle" } else { "position" };
            self.quantity(
                &format!("{name}.{what}"),
                dims.pos,
                g.rel,
                &format!("relative {what} of joint {name}"),
            );
            self.quantity(
                &format!("{name}.damping_torque"),
                dims.tq,
                damping_torque,
                "joint damping torque",
            );
            self.quantity(
                &format!("{name}.limit_torque"),
                dims.tq,
                limit_torque,
                "soft-limit torque",
            );
            let range = self.joint_range(j, &dims);
            self.ranges.push(range);
            self.declared_ranges.push(j.range.as_ref().map(|_| range));
        }
    }

    /// Viscous joint damping -b q_rel', applied to the coordinates.
    fn joint_damping(&mut self, j: &Joint, g: &JointGeom, dims: &JointDims) -> NodeId {
        let Some(b) = &j.damping else {
            return self.dag.constant(0.0);
        };
        let Some((bn, bv)) = self.lower_value(b, dims.damp, "a joint damping") else {
            return self.dag.constant(0.0);
        };
        if bv < 0.0 {
            self.push(
                Diagnostic::error(
                    "a damping coefficient must not be negative (it would inject energy)",
                )
                .at(b.span),
            );
        }
        let t = self.dag.mul(bn, g.rel_rate);
        let damping_torque = self.dag.neg(t);
        self.add_generalized(damping_torque, &g.jac);
        damping_torque
    }

    /// The sum of a joint's soft-limit torques (one limit per side).
    fn joint_limits(&mut self, j: &Joint, g: &JointGeom, dims: &JointDims) -> NodeId {
        let mut limit_torque = self.dag.constant(0.0);
        let mut seen_side = [false, false];
        for lim in &j.limits {
            let side = usize::from(lim.side == LimitSide::Below);
            if seen_side[side] {
                self.push(
                    Diagnostic::error("this side of the joint already has a limit").at(lim.span),
                );
                continue;
            }
            seen_side[side] = true;
            if let Some((t, (k, d, inside))) = self.soft_limit(&j.name.name, lim, g, dims) {
                limit_torque = self.dag.add(limit_torque, t);
                let e = self.spring_energy(k, d, Some(inside));
                self.elastic.push(e);
            }
        }
        limit_torque
    }

    /// A soft limit: a spring (and damper, optionally only while entering)
    /// acting while the joint is past the limit, a switch marking that;
    /// its torque, and its spring (stiffness, stretch, switch) for the energy.
    fn soft_limit(
        &mut self,
        name: &str,
        lim: &Limit,
        g: &JointGeom,
        dims: &JointDims,
    ) -> Option<(NodeId, (NodeId, NodeId, usize))> {
        let (at, _) = self.lower_value(&lim.at, dims.pos, "a limit position")?;
        let (k, kv) = self.lower_value(&lim.stiffness, dims.stiff, "a limit stiffness")?;
        if kv < 0.0 {
            self.push(
                Diagnostic::error("a limit stiffness must not be negative").at(lim.stiffness.span),
            );
        }
        let (sign, label) = if lim.side == LimitSide::Above {
            (1.0, "above")
        } else {
            (-1.0, "below")
        };
        let zero = self.dag.constant(0.0);
        let s = self.dag.constant(sign);
        let d = self.dag.sub(g.rel, at);
        let depth = self.dag.mul(s, d);
        let inside = self.add_switch(Switch {
            name: format!("{name}.limit_{label}"),
            zero_crossing: depth,
            guard: None,
            init_only: false,
            description: format!("inside the {label} limit of `{name}`"),
        });
        let kd = self.dag.mul(k, d);
        let mut t = self.dag.neg(kd);
        if let Some(bl) = &lim.damping
            && let Some((b, bv)) = self.lower_value(bl, dims.damp, "a limit damping")
        {
            if bv < 0.0 {
                self.push(Diagnostic::error("a limit damping must not be negative").at(bl.span));
            }
            let bt = self.dag.mul(b, g.rel_rate);
            let bt = self.dag.neg(bt);
            let bt = if lim.only_entering {
                let into = self.dag.mul(s, g.rel_rate);
                let entering = self.add_switch(Switch {
                    name: format!("{name}.limit_{label}.entering"),
                    zero_crossing: into,
                    guard: Some((inside, true)),
                    init_only: false,
                    description: format!("moving further into the {label} limit of `{name}`"),
                });
                self.dag.select(entering, bt, zero)
            } else {
                bt
            };
            t = self.dag.add(t, bt);
        }
        let t = self.dag.select(inside, t, zero);
        Some((t, (k, d, inside)))
    }

    fn check_limit_order(&mut self, j: &Joint, pos_dim: Dim) {
        if let [Some(a), Some(b)] = [
            j.limits.iter().find(|l| l.side == LimitSide::Above),
            j.limits.iter().find(|l| l.side == LimitSide::Below),
        ] {
            let av = self.lower_value(&a.at, pos_dim, "a limit").map(|x| x.1);
            let bv = self.lower_value(&b.at, pos_dim, "a limit").map(|x| x.1);
            if let (Some(av), Some(bv)) = (av, bv)
                && av <= bv
            {
                self.push(
                    Diagnostic::error("the `above` limit must be greater than the `below` limit")
                        .at(a.at.span.join(b.at.span)),
                );
            }
        }
    }

    /// Dry (Coulomb) friction: recorded for the simulator's stick-slip modes.
    fn joint_friction(&mut self, j: &Joint, g: &JointGeom, dims: &JointDims) {
        if let Some(fr) = &j.friction
            && let Some((mu, muv)) = self.lower_value(fr, dims.tq, "a dry-friction torque")
        {
            if muv < 0.0 {
                self.push(Diagnostic::error("a friction torque must not be negative").at(fr.span));
            }
            self.frictions.push(Friction {
                joint: j.name.name.clone(),
                velocity: g.rel_rate,
                jacobian: g.jac.clone(),
                torque: mu,
            });
        }
    }

    /// The declared range (geometry is checked over it), or a default.
    fn joint_range(&mut self, j: &Joint, dims: &JointDims) -> (f64, f64) {
        match &j.range {
            Some((lo, hi, sp)) => {
                let lo = self.lower_value(lo, dims.pos, "a range bound").map(|x| x.1);
                let hi = self.lower_value(hi, dims.pos, "a range bound").map(|x| x.1);
                match (lo, hi) {
                    (Some(lo), Some(hi)) if lo < hi => (lo, hi),
                    (Some(_), Some(_)) => {
                        self.push(
                            Diagnostic::error(
                                "a range must go from the smaller to the larger value",
                            )
                            .at(*sp),
                        );
                        (0.0, 1.0)
                    }
                    _ => (0.0, 1.0),
                }
            }
            None if dims.hinge => (-std::f64::consts::PI, std::f64::consts::PI),
            None => (-1.0, 1.0),
        }
    }

    pub(super) fn build_torque_inputs(&mut self) {
        let f = self.file;
        for u in &f.torque_inputs {
            let Some(ji) = f.joints.iter().position(|j| j.name.name == u.joint.name) else {
                let hint = super::names::closest(
                    &u.joint.name,
                    f.joints.iter().map(|j| j.name.name.as_str()),
                );
                let mut d =
                    Diagnostic::error(format!("unknown joint `{}`", u.joint.name)).at(u.joint.span);
                if let Some(h) = hint {
                    d = d.help(format!("did you mean `{h}`?"));
                }
                self.push(d);
                continue;
            };
            let hinge = f.joints[ji].kind == JointKind::Hinge;
            if let (true, Some(at)) = (hinge, u.force) {
                self.push(
                    Diagnostic::error(format!(
                        "`{}` is a hinge: an input on it is a torque, written `torque on {}` (in N m)",
                        u.joint.name, u.joint.name
                    ))
                    .at(at)
                    .help("`force on JOINT` is for a slider"),
                );
                continue;
            }
            // A slider's input is a force, written `force on` (or, as
            // before, `torque on`): in N either way.
            let (want, what) = if hinge {
                (Dim::TORQUE, "torque")
            } else {
                (Dim::FORCE, "force")
            };
            if !u.unit.0.dim.compatible(want) {
                self.push(
                    Diagnostic::error(format!(
                        "unit mismatch: a {what} input on `{}` must be in {}",
                        u.joint.name,
                        show_dim(want)
                    ))
                    .at(u.unit.1),
                );
                continue;
            }
            let idx = self.inputs.len();
            let zero = self.dag.constant(0.0);
            self.inputs.push(crate::ir::Input {
                name: u.name.name.clone(),
                unit: u.unit.0.clone(),
                kind: crate::ir::InputKind::Torque(u.joint.name.clone()),
                signal: zero,
            });
            let node = self.dag.input(idx);
            self.bindings
                .insert(u.name.name.clone(), Binding::Dynamic(node, want));
            let jac = self.mech.joints[ji].jac.clone();
            self.add_generalized(node, &jac);
        }
    }

    pub(super) fn quantity(&mut self, name: &str, dim: Dim, expr: NodeId, desc: &str) {
        self.quantities.push(Quantity {
            name: name.to_string(),
            dim,
            expr,
            delay: None,
            description: desc.to_string(),
        });
        self.bindings
            .entry(name.to_string())
            .or_insert(Binding::Dynamic(expr, dim));
    }

    /// Mass matrix, gravity and velocity terms, drag, energies.
    pub(super) fn build_equations(&mut self) {
        let n = self.mech.dof;
        let (Some(gx), Some(gy)) = (self.mech.gx, self.mech.gy) else {
            return;
        };
        let recursive = match self.mech.form {
            Form::Symbolic => false,
            Form::Recursive => true,
            Form::Auto => n >= RECURSIVE_FROM && self.frictions.is_empty(),
        };
        self.add_drags();
        let (kinetic, potential, gravity_force) = if recursive {
            let r = self.articulated(gx, gy);
            self.forces = r.accelerations;
            self.mech.pivots = r.pivots;
            let (zero, one) = (self.dag.constant(0.0), self.dag.constant(1.0));
            self.mech.mass_matrix = (0..n * n)
                .map(|k| if k % (n + 1) == 0 { one } else { zero })
                .collect();
            (r.kinetic, r.potential, r.gravity)
        } else {
            self.lagrangian(gx, gy)
        };
        self.quantity(
            "energy.kinetic",
            Dim::ENERGY,
            kinetic,
            "kinetic energy of all segments and loads",
        );
        self.quantity(
            "energy.potential",
            Dim::ENERGY,
            potential,
            "gravitational potential energy",
        );
        let elastic = self.dag.sum(self.elastic.clone());
        self.quantity(
            "energy.elastic",
            Dim::ENERGY,
            elastic,
            "energy in stretched muscle, tendon and limit springs",
        );
        let total = self.dag.add(kinetic, potential);
        let total = self.dag.add(total, elastic);
        self.quantity(
            "energy.total",
            Dim::ENERGY,
            total,
            "kinetic, gravitational and elastic energy",
        );
        for (i, c) in self.coords.clone().iter().enumerate() {
            let j = &self.file.joints[c.joint];
            let dim = if j.kind == JointKind::Hinge {
                Dim::TORQUE
            } else {
                Dim::FORCE
            };
            let name = if n == 1 {
                "gravity.torque".to_string()
            } else {
                format!("gravity.torque.{}", c.name)
            };
            self.quantity(
                &name,
                dim,
                gravity_force[i],
                "generalized gravity force on the coordinate",
            );
        }
    }

    /// Quadratic drag of the segments, as generalized forces.
    fn add_drags(&mut self) {
        let n = self.mech.dof;
        let qd: Vec<NodeId> = (0..n).map(|i| self.dag.state(n + i)).collect();
        for (c, phi) in self.mech.drags.clone() {
            let jp = self.gradient_q(phi);
            let w = self.dot(&jp, &qd);
            let aw = self.dag.func(crate::ir::expr::Func::Abs, w);
            let t = self.dag.mul(w, aw);
            let t = self.dag.mul(c, t);
            let t = self.dag.neg(t);
            self.add_generalized(t, &jp);
        }
    }

    /// The expanded Lagrangian: M into `mech.mass_matrix`, gravity and the
    /// velocity terms added to f; returns the kinetic and potential energy
    /// and the generalized gravity forces.
    fn lagrangian(&mut self, gx: NodeId, gy: NodeId) -> (NodeId, NodeId, Vec<NodeId>) {
        let n = self.mech.dof;
        let zero = self.dag.constant(0.0);
        let mut mm = vec![zero; n * n];
        let mut kinetic = zero;
        let mut potential = zero;
        let mut gravity_force = vec![zero; n];
        let masses = self.mech.masses.clone();
        let qd: Vec<NodeId> = (0..n).map(|i| self.dag.state(n + i)).collect();
        let mut bias: HashMap<String, (NodeId, NodeId)> = HashMap::new();
        for e in &masses {
            let jx = self.gradient_q(e.x);
            let jy = self.gradient_q(e.y);
            let jp = self.gradient_q(e.phi);
            for r in 0..n {
                for c in r..n {
                    let a = self.dag.mul(jx[r], jx[c]);
                    let b = self.dag.mul(jy[r], jy[c]);
                    let t = self.dag.add(a, b);
                    let t = self.dag.mul(e.mass, t);
                    let ir = self.dag.mul(jp[r], jp[c]);
                    let ir = self.dag.mul(e.inertia, ir);
                    let t = self.dag.add(t, ir);
                    mm[r * n + c] = self.dag.add(mm[r * n + c], t);
                }
            }
            // Velocity-product terms m J^T (dJ/dt q'): the acceleration of the
            // element at q'' = 0, from the kinematic recursion (no angular
            // acceleration term: planar angles are linear in q).
            let seg = self.file.segments[e.seg].name.name.clone();
            let frame = self.mech.frames[&seg];
            let (ox, oy) = self.origin_bias(&seg, &mut bias);
            let w = self.rate(frame.phi);
            let w2 = self.dag.powi(w, 2);
            let dx = self.dag.sub(e.x, frame.x);
            let dy = self.dag.sub(e.y, frame.y);
            let cx = self.dag.mul(w2, dx);
            let cy = self.dag.mul(w2, dy);
            let ax = self.dag.sub(ox, cx);
            let ay = self.dag.sub(oy, cy);
            for i in 0..n {
                let gxj = self.dag.mul(gx, jx[i]);
                let gyj = self.dag.mul(gy, jy[i]);
                let gj = self.dag.add(gxj, gyj);
                let g_i = self.dag.mul(e.mass, gj);
                gravity_force[i] = self.dag.add(gravity_force[i], g_i);
                let bx = self.dag.mul(jx[i], ax);
                let by = self.dag.mul(jy[i], ay);
                let b = self.dag.add(bx, by);
                let b = self.dag.mul(e.mass, b);
                self.forces[i] = self.dag.sub(self.forces[i], b);
            }
            let gxx = self.dag.mul(gx, e.x);
            let gyy = self.dag.mul(gy, e.y);
            let gp = self.dag.add(gxx, gyy);
            let v = self.dag.mul(e.mass, gp);
            potential = self.dag.sub(potential, v);
        }
        // T = q'^T M q' / 2.
        for r in 0..n {
            for c in 0..n {
                let m_rc = if r <= c { mm[r * n + c] } else { mm[c * n + r] };
                let t = self.dag.mul(qd[r], qd[c]);
                let t = self.dag.mul(m_rc, t);
                let h = self.half();
                let t = self.dag.mul(h, t);
                kinetic = self.dag.add(kinetic, t);
            }
        }
        for (i, g) in gravity_force.iter().enumerate() {
            self.forces[i] = self.dag.add(self.forces[i], *g);
        }
        for r in 0..n {
            for c in 0..r {
                mm[r * n + c] = mm[c * n + r];
            }
        }
        self.mech.mass_matrix = mm;
        (kinetic, potential, gravity_force)
    }

    /// Acceleration of a segment's origin at q'' = 0 (centripetal and
    /// Coriolis parts), recursively from the fixed segments.
    fn origin_bias(
        &mut self,
        seg: &str,
        memo: &mut HashMap<String, (NodeId, NodeId)>,
    ) -> (NodeId, NodeId) {
        if let Some(b) = memo.get(seg) {
            return *b;
        }
        let zero = self.dag.constant(0.0);
        let Some(ji) = self.mech.joints.iter().position(|g| g.child == seg) else {
            memo.insert(seg.to_string(), (zero, zero));
            return (zero, zero);
        };
        let g = self.mech.joints[ji].clone();
        let pf = self.mech.frames[&g.parent];
        let (apx, apy) = self.origin_bias(&g.parent, memo);
        let wp = self.rate(pf.phi);
        let wp2 = self.dag.powi(wp, 2);
        let n = self.mech.dof;
        // Offset of this origin from the parent's, in the world.
        let (u, v) = match g.axis {
            Some(beta) => {
                let q = self.dag.state(ji);
                let cb = self.dag.cos(beta);
                let sb = self.dag.sin(beta);
                let qc = self.dag.mul(q, cb);
                let qs = self.dag.mul(q, sb);
                (self.dag.add(g.pu, qc), self.dag.add(g.pv, qs))
            }
            None => (g.pu, g.pv),
        };
        let (wx, wy) = self.world(pf, u, v);
        let dx = self.dag.sub(wx, pf.x);
        let dy = self.dag.sub(wy, pf.y);
        let cx = self.dag.mul(wp2, dx);
        let cy = self.dag.mul(wp2, dy);
        let mut ax = self.dag.sub(apx, cx);
        let mut ay = self.dag.sub(apy, cy);
        if let Some(beta) = g.axis {
            // Coriolis: 2 w_p q' times the axis turned by 90 degrees.
            let cb = self.dag.cos(beta);
            let sb = self.dag.sin(beta);
            let (ex, ey) = self.world(pf, cb, sb);
            let ex = self.dag.sub(ex, pf.x);
            let ey = self.dag.sub(ey, pf.y);
            let qd = self.dag.state(n + ji);
            let two = self.dag.constant(2.0);
            let k = self.dag.mul(two, wp);
            let k = self.dag.mul(k, qd);
            let kx = self.dag.mul(k, ey);
            let ky = self.dag.mul(k, ex);
            ax = self.dag.sub(ax, kx);
            ay = self.dag.add(ay, ky);
        }
        memo.insert(seg.to_string(), (ax, ay));
        (ax, ay)
    }

    pub(super) fn half(&mut self) -> NodeId {
        self.dag.constant(0.5)
    }

    /// 1/2 k s^2, active while switch `sw` (if any) is on.
    pub(super) fn spring_energy(
        &mut self,
        k: NodeId,
        stretch: NodeId,
        sw: Option<usize>,
    ) -> NodeId {
        let h = self.half();
        let hk = self.dag.mul(h, k);
        let s2 = self.dag.powi(stretch, 2);
        let e = self.dag.mul(hk, s2);
        match sw {
            Some(s) => {
                let z = self.dag.constant(0.0);
                self.dag.select(s, e, z)
            }
            None => e,
        }
    }

    fn dot(&mut self, a: &[NodeId], b: &[NodeId]) -> NodeId {
        let mut terms = Vec::new();
        for (x, y) in a.iter().zip(b) {
            terms.push(self.dag.mul(*x, *y));
        }
        self.dag.sum(terms)
    }
}

/// The dimensions of a joint's position, torque (or force), damping and
/// stiffness: a hinge's are angular, a slider's linear.
struct JointDims {
    hinge: bool,
    pos: Dim,
    tq: Dim,
    damp: Dim,
    stiff: Dim,
}

impl JointDims {
    fn of(j: &Joint) -> JointDims {
        let hinge = j.kind == JointKind::Hinge;
        let (pos, tq) = if hinge {
            (Dim::ANGLE, Dim::TORQUE)
        } else {
            (Dim::LENGTH, Dim::FORCE)
        };
        JointDims {
            hinge,
            pos,
            tq,
            damp: tq.div(pos.div(Dim::TIME)),
            stiff: tq.div(pos),
        }
    }
}
