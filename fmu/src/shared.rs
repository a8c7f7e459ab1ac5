//! What all instances of one FMU share: the compiled model read from the
//! FMU's `resources/`, its evaluator and variable list, cached by content;
//! and the start state an instance computes from its parameters.

use msk::eval::jacobian::Jacobian;
use msk::eval::{Evaluator, Workspace};
use msk::fmi::vars::{self, Vars};
use msk::fmi::{RESOURCE_FILE, Resource};
use msk::ir::expr::{Leaves, Node, NodeId};
use msk::sim::{Inputs, Method, Stepper};
use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// Everything derived from one resource file, shared by its instances.
pub struct Shared {
    pub res: Resource,
    pub ev: Arc<Evaluator>,
    pub vars: Vars,
    /// Per state: the declared (exact) start value of its `.start`
    /// parameter, None for internal states.
    pub declared_start: Vec<Option<f64>>,
    /// Built on the first fmi2GetDirectionalDerivative.
    jac: OnceLock<Jacobian>,
}

impl Shared {
    pub fn jacobian(&self) -> &Jacobian {
        self.jac.get_or_init(|| {
            let m = &self.ev.model;
            let mut knowns: Vec<Node> =
                (0..m.states.len()).map(|i| Node::State(i as u32)).collect();
            knowns.extend((0..m.inputs.len()).map(|j| Node::Input(j as u32)));
            let qs: Vec<NodeId> = m.quantities.iter().map(|q| q.expr).collect();
            Jacobian::new(m, &knowns, &qs)
        })
    }

    /// The inputs a stepper plays: the experiment's signal for every input
    /// the host has not set, the host's value held for the others.
    pub fn inputs(set: &[Option<f64>]) -> Inputs {
        if set.iter().all(Option::is_none) {
            Inputs::Model
        } else if set.iter().all(Option::is_some) {
            Inputs::Held(set.iter().map(|v| v.unwrap_or(0.0)).collect())
        } else {
            Inputs::Partly(set.to_vec())
        }
    }

    /// The input values at (t, switches): signals, replaced by the set ones.
    pub fn input_values(
        &self,
        ws: &mut Workspace,
        set: &[Option<f64>],
        t: f64,
        switches: &[bool],
    ) -> Vec<f64> {
        let mut u = vec![0.0; set.len()];
        self.ev.input_signals(ws, t, switches, &mut u);
        for (ui, s) in u.iter_mut().zip(set) {
            if let Some(v) = s {
                *ui = *v;
            }
        }
        u
    }

    /// A stepper at t0 from the start state of these parameters: every
    /// coordinate and velocity at its `.start` value (the host's, or the
    /// declared one: they are `initial="exact"`), internal states derived
    /// from them by their start expressions.
    pub fn start_stepper(
        &self,
        params: &[f64],
        inputs: &[Option<f64>],
        starts: &[Option<f64>],
        t0: f64,
        method: Method,
    ) -> Result<Stepper<'static>, String> {
        let spec = Shared::inputs(inputs);
        let st = Stepper::new(
            self.ev.clone(),
            Some(params),
            t0,
            None,
            spec.clone(),
            method,
        )
        .map_err(|e| e.render())?;
        let mut x = st.state().to_vec();
        let mut moved = false;
        for (i, d) in self.declared_start.iter().enumerate() {
            if let Some(d) = d {
                let want = starts[i].unwrap_or(*d);
                if x[i] != want {
                    x[i] = want;
                    moved = true;
                }
            }
        }
        if !moved {
            return Ok(st);
        }
        let mut ws = self.ev.workspace_with(params);
        let switches = st.modes().switches;
        let u = self.input_values(&mut ws, inputs, t0, &switches);
        self.derive_internal_starts(params, &u, t0, &switches, &mut x);
        Stepper::new(self.ev.clone(), Some(params), t0, Some(x), spec, method)
            .map_err(|e| e.render())
    }

    /// Internal states (muscle lengths, activations) from their start
    /// expressions, which may read the coordinates and each other: iterated
    /// to a fixed point.
    fn derive_internal_starts(
        &self,
        params: &[f64],
        u: &[f64],
        t0: f64,
        switches: &[bool],
        x: &mut [f64],
    ) {
        let m = &self.ev.model;
        let internal: Vec<usize> = (0..x.len())
            .filter(|&i| self.declared_start[i].is_none())
            .collect();
        if internal.is_empty() {
            return;
        }
        let roots: Vec<NodeId> = m.states.iter().map(|s| s.start).collect();
        for _ in 0..=x.len() {
            let leaves = Leaves {
                params,
                states: x,
                inputs: u,
                time: t0,
                modes: switches,
            };
            let v = m.dag.eval_many(&roots, &leaves);
            let mut changed = false;
            for &i in &internal {
                if v[i] != x[i] {
                    x[i] = v[i];
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
    }
}

/// Compiled models by content hash: instantiating the same FMU again costs
/// one file read. The cache lives as long as the library is loaded.
static CACHE: OnceLock<Mutex<HashMap<u64, Arc<Shared>>>> = OnceLock::new();

fn cache() -> &'static Mutex<HashMap<u64, Arc<Shared>>> {
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// Drops the cached models (when the library is unloaded).
pub fn clear_cache() {
    if let Some(c) = CACHE.get()
        && let Ok(mut m) = c.lock()
    {
        *m = HashMap::new();
    }
}

/// Turns fmuResourceLocation (a file URI) into a path. Accepts `file:///p`,
/// `file://localhost/p`, `file:/p` and OMSimulator's `file:////p`, with
/// percent-encoding.
pub fn resource_path(uri: &str) -> Result<PathBuf, String> {
    let rest = uri
        .strip_prefix("file:")
        .ok_or_else(|| format!("fmuResourceLocation `{uri}` is not a file: URI"))?;
    let rest = rest.strip_prefix("//localhost").unwrap_or(rest);
    let trimmed = rest.trim_start_matches('/');
    let mut bytes = Vec::with_capacity(trimmed.len() + 1);
    bytes.push(b'/');
    let b = trimmed.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = std::str::from_utf8(&b[i + 1..i + 3])
                .ok()
                .and_then(|h| u8::from_str_radix(h, 16).ok());
            if let Some(v) = hex {
                bytes.push(v);
                i += 3;
                continue;
            }
        }
        bytes.push(b[i]);
        i += 1;
    }
    let s = String::from_utf8(bytes)
        .map_err(|_| format!("fmuResourceLocation `{uri}` is not UTF-8"))?;
    Ok(PathBuf::from(s))
}

fn guid_mismatch(have: &str, given: &str) -> String {
    format!("GUID mismatch: the FMU's model has {have}, the master passed {given}")
}

pub fn load_shared(resources: &Path, guid: &str) -> Result<Arc<Shared>, String> {
    let file = resources.join(RESOURCE_FILE);
    let bytes = std::fs::read(&file).map_err(|e| format!("cannot read {}: {e}", file.display()))?;
    let mut h = std::collections::hash_map::DefaultHasher::new();
    bytes.hash(&mut h);
    let key = h.finish();
    if let Some(s) = cache()
        .lock()
        .map_err(|_| "model cache poisoned")?
        .get(&key)
    {
        if s.res.guid != guid {
            return Err(guid_mismatch(&s.res.guid, guid));
        }
        return Ok(s.clone());
    }
    let res: Resource = serde_json::from_slice(&bytes)
        .map_err(|e| format!("{}: not a compiled msk model: {e}", file.display()))?;
    if res.format != msk::fmi::FORMAT {
        return Err(format!(
            "{}: format `{}`, this runtime reads `{}`",
            file.display(),
            res.format,
            msk::fmi::FORMAT
        ));
    }
    res.model
        .validate()
        .map_err(|e| format!("{}: invalid model: {e}", file.display()))?;
    if msk::fmi::guid(&res.model, &res.settings) != res.guid {
        return Err(format!(
            "{}: the model does not match its GUID (file modified?)",
            file.display()
        ));
    }
    if res.guid != guid {
        return Err(guid_mismatch(&res.guid, guid));
    }
    let ev = Evaluator::new(res.model.clone());
    let method = Method::Dopri5 {
        rtol: res.settings.rtol,
        atol: res.settings.atol,
    };
    let default_start = vars::default_start(&ev, method)?;
    let vars = vars::variables(&res.model, &default_start);
    let declared_start = vars
        .start_var
        .iter()
        .map(|k| k.and_then(|k| vars.vars[k].start))
        .collect();
    let shared = Arc::new(Shared {
        res,
        ev: Arc::new(ev),
        vars,
        declared_start,
        jac: OnceLock::new(),
    });
    cache()
        .lock()
        .map_err(|_| "model cache poisoned")?
        .insert(key, shared.clone());
    Ok(shared)
}
