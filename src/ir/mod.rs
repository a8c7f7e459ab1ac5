//! The compiled model: states, inputs, parameters, outputs and the
//! expression DAG for x' = f(x, u, p) and y = h(x, u, p), with every
//! discontinuity as an explicit switch. Everything downstream of the checker
//! (simulator, FMU, linearizer, fitter) reads only this.

pub mod expr;
pub mod print;

use crate::units::{Dim, Unit};
use expr::{Dag, NodeId};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Role {
    /// Measured or known; fixed during fitting.
    Known,
    /// To be estimated, with bounds and a start guess (SI).
    Estimated { lower: f64, upper: f64, guess: f64 },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Param {
    pub name: String,
    pub unit: Unit,
    /// Value in SI for the compiled subject and experiment.
    pub value: f64,
    pub role: Role,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum StateKind {
    /// Joint coordinate q_i (index of the degree of freedom).
    Position(usize),
    /// Its time derivative.
    Velocity(usize),
    /// Internal length of a muscle (classical Hill CE, or the bulk length
    /// in series with a compliant tendon).
    MuscleLength(String),
    /// Filtered contractile force (first-order activation dynamics).
    Activation(String),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub name: String,
    pub unit: Unit,
    pub kind: StateKind,
    /// Start value: depends on parameters, and for internal states also on
    /// the start of the coordinates (equilibrium of the muscle).
    pub start: NodeId,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum InputKind {
    /// Contractile-element tension of a muscle (N, >= 0).
    Contractile(String),
    /// External torque (or force, for a slider) on a joint.
    Torque(String),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Input {
    pub name: String,
    pub unit: Unit,
    pub kind: InputKind,
    /// The experiment's signal, an expression of time and parameters; the
    /// input is this unless a caller (FMU master, data file) drives it.
    pub signal: NodeId,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Switch {
    pub name: String,
    /// The switch is on while this is positive; its sign change is the event.
    pub zero_crossing: NodeId,
    /// Only matters while another switch has the given mode (e.g. a limit's
    /// "entering" damping only inside the limit): outside, the mode follows
    /// its sign without stopping the integrator.
    pub guard: Option<(usize, bool)>,
    /// Evaluated once at the start (to pick a start branch), never monitored.
    pub init_only: bool,
    pub description: String,
}

/// Coulomb friction at a joint. It is not an expression because sticking
/// is a constraint: the evaluator solves for the friction torque that holds
/// the joint and lets it slip when that exceeds `torque`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Friction {
    pub joint: String,
    /// Relative velocity of the joint.
    pub velocity: NodeId,
    /// d(relative coordinate)/dq, one entry per degree of freedom.
    pub jacobian: Vec<NodeId>,
    /// Friction torque magnitude (N m, or N for a slider).
    pub torque: NodeId,
}

/// Equations of motion M(q) q'' = f(q, q', u, p) for the n coordinates
/// (states 0..n), their velocities (states n..2n) and x_i' = other[i - 2n]
/// for the remaining states.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dynamics {
    pub dof: usize,
    /// Row-major n x n, symmetric positive definite.
    pub mass_matrix: Vec<NodeId>,
    /// Generalized forces including gravity, Coriolis, muscles, joints and
    /// inputs, but not Coulomb friction.
    pub forces: Vec<NodeId>,
    pub other: Vec<NodeId>,
}

impl Dynamics {
    /// Every expression of the equations of motion: M(q), the forces and
    /// the other states' derivatives.
    pub fn roots(&self) -> Vec<NodeId> {
        self.mass_matrix
            .iter()
            .chain(&self.forces)
            .chain(&self.other)
            .copied()
            .collect()
    }
}

/// A named quantity that can be output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quantity {
    pub name: String,
    pub dim: Dim,
    pub expr: NodeId,
    /// Measurement delay (s), for sensors.
    pub delay: Option<NodeId>,
    pub description: String,
}

/// A `sensor` of the model: a quantity of its own name (offset, delayed)
/// that stands for a measured column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    pub name: String,
    /// The quantity it measures when that is a plain name (`theta` in
    /// `sensor theta_m = theta offset 2 deg`): a data column of that name
    /// is compared with the sensor rather than with the quantity itself.
    pub reads: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Model {
    pub name: String,
    pub title: String,
    pub subject: Option<String>,
    pub experiment: Option<String>,
    pub dag: Dag,
    pub params: Vec<Param>,
    pub states: Vec<State>,
    pub inputs: Vec<Input>,
    pub switches: Vec<Switch>,
    pub frictions: Vec<Friction>,
    pub dynamics: Dynamics,
    pub quantities: Vec<Quantity>,
    /// Names of the quantities output by default.
    pub outputs: Vec<String>,
    /// Experiment duration (s) and data file, when the experiment gives them.
    pub duration: Option<f64>,
    pub data: Option<String>,
    /// Declared range of each coordinate (SI), if any; the geometry was
    /// checked over it (over a full turn for an undeclared hinge range).
    pub ranges: Vec<Option<(f64, f64)>>,
    /// The sensors, in declaration order (each is also a quantity).
    /// Omitted from the JSON when there are none, so a model without
    /// sensors serialises (and hashes into its FMU GUID) as before.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sensors: Vec<Sensor>,
}

impl Model {
    pub fn param_index(&self, name: &str) -> Option<usize> {
        self.params.iter().position(|p| p.name == name)
    }
    pub fn state_index(&self, name: &str) -> Option<usize> {
        self.states.iter().position(|s| s.name == name)
    }
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.inputs.iter().position(|s| s.name == name)
    }
    pub fn quantity(&self, name: &str) -> Option<&Quantity> {
        self.quantities.iter().find(|q| q.name == name)
    }
    /// The model quantity a data column named `column` is compared with:
    /// the first sensor reading it, else the quantity of that name.
    pub fn quantity_for_column(&self, column: &str) -> Option<&Quantity> {
        self.sensors
            .iter()
            .find(|s| s.reads.as_deref() == Some(column))
            .and_then(|s| self.quantity(&s.name))
            .or_else(|| self.quantity(column))
    }
    pub fn param_values(&self) -> Vec<f64> {
        self.params.iter().map(|p| p.value).collect()
    }

    /// Checks the internal consistency of an IR that came from outside (a
    /// file in an FMU's resources): every index in range, DAG topological.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.dag.len();
        if !self.dag.is_topological() {
            return Err("expression DAG is not in topological order".into());
        }
        for node in self.dag.nodes() {
            let bad = match *node {
                expr::Node::Param(i) => i as usize >= self.params.len(),
                expr::Node::State(i) => i as usize >= self.states.len(),
                expr::Node::Input(i) => i as usize >= self.inputs.len(),
                expr::Node::Select(s, ..) => s as usize >= self.switches.len(),
                _ => false,
            };
            if bad {
                return Err(format!("DAG node {node:?} refers to a missing variable"));
            }
        }
        let d = &self.dynamics;
        let ids = d
            .mass_matrix
            .iter()
            .chain(&d.forces)
            .chain(&d.other)
            .chain(self.states.iter().map(|s| &s.start))
            .chain(self.inputs.iter().map(|i| &i.signal))
            .chain(self.switches.iter().map(|s| &s.zero_crossing))
            .chain(self.quantities.iter().map(|q| &q.expr))
            .chain(self.quantities.iter().filter_map(|q| q.delay.as_ref()))
            .chain(self.frictions.iter().flat_map(|f| {
                std::iter::once(&f.velocity)
                    .chain(&f.jacobian)
                    .chain([&f.torque])
            }));
        for id in ids {
            if id.index() >= n {
                return Err(format!("node id {} out of range", id.0));
            }
        }
        if d.mass_matrix.len() != d.dof * d.dof || d.forces.len() != d.dof {
            return Err("mass matrix or force vector has the wrong size".into());
        }
        if self.states.len() != 2 * d.dof + d.other.len() {
            return Err("state count does not match the dynamics".into());
        }
        for f in &self.frictions {
            if f.jacobian.len() != d.dof {
                return Err("friction jacobian has the wrong size".into());
            }
        }
        for q in &self.outputs {
            if self.quantity(q).is_none() {
                return Err(format!("output `{q}` is not a quantity"));
            }
        }
        Ok(())
    }
}
