//! The operating point's numbers, at the nominal parameter values: the
//! modes the simulator holds at a point, the rest state a release settles
//! to, and which sides of a switching surface an experiment visits.

use crate::eval::{Evaluator, FrictionMode, Modes};
use crate::ir::Model;
use crate::ir::expr::{Node, NodeId};
use crate::sim::{Inputs, Method, Stepper};
use nalgebra::{DMatrix, DVector};

/// Does a node depend on time (directly, or through a switch whose
/// function does, like `step(t - 0.1 s)`)?
pub fn depends_on_time(model: &Model, root: NodeId) -> bool {
    let mut seen_sw = vec![false; model.switches.len()];
    let mut todo = vec![root];
    while let Some(r) = todo.pop() {
        for id in model.dag.reachable(&[r]) {
            match model.dag.node(id) {
                Node::Time => return true,
                Node::Select(s, ..) => {
                    let s = s as usize;
                    if s < seen_sw.len() && !seen_sw[s] {
                        seen_sw[s] = true;
                        todo.push(model.switches[s].zero_crossing);
                    }
                }
                _ => {}
            }
        }
    }
    false
}

/// A run of the experiment from `x0` at the nominal parameters, with its
/// end time (the experiment's duration, else 1 s); None when it cannot
/// start.
fn experiment_run<'e>(
    ev: &'e Evaluator,
    params: &[f64],
    x0: &[f64],
    duration: Option<f64>,
) -> Option<(Stepper<'e>, f64)> {
    let st = Stepper::new(
        ev,
        Some(params),
        0.0,
        Some(x0.to_vec()),
        Inputs::Model,
        Method::default(),
    )
    .ok()?;
    Some((st, duration.unwrap_or(1.0).max(1e-3)))
}

/// For switches on their surface at the operating point: the branch each
/// enters first when the experiment runs from there (its inputs), by
/// simulating at the nominal parameters. Switches the run never moves off
/// their surface are left out.
pub(crate) fn branches_entered(
    ev: &Evaluator,
    params: &[f64],
    x0: &[f64],
    duration: Option<f64>,
    on_surface: &[usize],
) -> Vec<(usize, bool)> {
    let Some((mut st, t_end)) = experiment_run(ev, params, x0, duration) else {
        return Vec::new();
    };
    let mut found: Vec<(usize, bool)> = Vec::new();
    let mut ws = ev.workspace_with(params);
    let mut u = vec![0.0; ev.model.inputs.len()];
    let mut z = vec![0.0; ev.n_switches()];
    let steps = 1000;
    for i in 1..=steps {
        let t = t_end * i as f64 / steps as f64;
        if st.advance_to(t).is_err() {
            break;
        }
        let modes = st.modes();
        ev.input_signals(&mut ws, t, &modes.switches, &mut u);
        ev.zero_crossings(&mut ws, t, st.state(), &u, &modes.switches, &mut z);
        for &k in on_surface {
            if z[k].abs() <= 1e-9 {
                continue;
            }
            if !found.iter().any(|f| f.0 == k) {
                found.push((k, z[k] > 0.0));
            }
        }
        if found.len() == on_surface.len() {
            break;
        }
    }
    found
}

/// Modes consistent with a point (what the simulator would hold there).
pub(crate) fn modes_at(
    ev: &Evaluator,
    params: &[f64],
    t: f64,
    x: &[f64],
    u: &[f64],
) -> (Vec<bool>, Vec<f64>) {
    let mut ws = ev.workspace_with(params);
    let n = ev.n_switches();
    let mut modes = vec![false; n];
    let mut z = vec![0.0; n];
    for _ in 0..4 {
        ev.zero_crossings(&mut ws, t, x, u, &modes, &mut z);
        let next: Vec<bool> = z.iter().map(|v| *v > 0.0).collect();
        if next == modes {
            break;
        }
        modes = next;
    }
    (modes, z)
}

/// The rest state near the start, by damped Newton on the accelerations
/// with the velocities at zero (the modes follow the iterate).
pub(crate) fn find_rest(
    ev: &Evaluator,
    model: &Model,
    params: &[f64],
    start: &[f64],
    u: &[f64],
) -> Option<Vec<f64>> {
    let n = model.dynamics.dof;
    let ns = ev.n_states();
    let free: Vec<usize> = (0..n).chain(2 * n..ns).collect();
    // x' at x with the modes the simulator would hold there (one workspace
    // for every evaluation of the search).
    let ws = std::cell::RefCell::new(ev.workspace_with(params));
    let f = |x: &[f64]| -> Option<Vec<f64>> {
        let (modes, _) = modes_at(ev, params, 0.0, x, u);
        let modes = Modes {
            switches: modes,
            friction: vec![FrictionMode::Stuck; model.frictions.len()],
        };
        let mut dx = vec![0.0; ns];
        ev.derivative(&mut ws.borrow_mut(), 0.0, x, u, &modes, &mut dx)
            .then_some(dx)
    };
    let resid = |x: &[f64]| -> Option<Vec<f64>> {
        let dx = f(x)?;
        let r: Vec<f64> = (n..ns).map(|i| dx[i]).collect();
        r.iter().all(|v| v.is_finite()).then_some(r)
    };
    let clamp = |x: &mut [f64]| {
        for (i, r) in model.ranges.iter().enumerate().take(n) {
            if let Some((lo, hi)) = r {
                x[i] = x[i].clamp(*lo, *hi);
            }
        }
    };
    let norm = |r: &[f64]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let try_from = |x0: &[f64]| -> Option<Vec<f64>> {
        let mut x = x0.to_vec();
        x[n..2 * n].fill(0.0);
        let mut r = resid(&x)?;
        for _ in 0..200 {
            let rn = norm(&r);
            if rn < 1e-13 {
                return Some(x);
            }
            let m = free.len();
            let mut jac = DMatrix::zeros(m, m);
            for (c, &k) in free.iter().enumerate() {
                let h = 1e-7 * (1.0 + x[k].abs());
                let (mut xp, mut xm) = (x.clone(), x.clone());
                xp[k] += h;
                xm[k] -= h;
                let (rp, rm) = (resid(&xp)?, resid(&xm)?);
                for row in 0..m {
                    jac[(row, c)] = (rp[row] - rm[row]) / (2.0 * h);
                }
            }
            let step = jac.lu().solve(&DVector::from_vec(r.clone()))?;
            let mut lambda = 1.0;
            let mut accepted = false;
            for _ in 0..40 {
                let mut xn = x.clone();
                for (c, &k) in free.iter().enumerate() {
                    xn[k] -= lambda * step[c];
                }
                clamp(&mut xn);
                if let Some(rn2) = resid(&xn)
                    && norm(&rn2) < rn
                {
                    x = xn;
                    r = rn2;
                    accepted = true;
                    break;
                }
                lambda *= 0.5;
            }
            if !accepted {
                return (rn < 1e-9).then_some(x);
            }
        }
        (norm(&r) < 1e-9).then_some(x)
    };
    let stable = |x: &[f64]| -> bool {
        // Eigenvalues of the numerical Jacobian with Re <= 0 (a hanging, not
        // an inverted, rest).
        let m = ns;
        let mut jac = DMatrix::zeros(m, m);
        for k in 0..m {
            let h = 1e-7 * (1.0 + x[k].abs());
            let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
            xp[k] += h;
            xm[k] -= h;
            let (Some(fp), Some(fm)) = (f(&xp), f(&xm)) else {
                return false;
            };
            for row in 0..m {
                jac[(row, k)] = (fp[row] - fm[row]) / (2.0 * h);
            }
        }
        jac.complex_eigenvalues()
            .iter()
            .all(|e| e.re <= 1e-6 * (1.0 + e.norm()))
    };
    if let Some(x) = try_from(start)
        && stable(&x)
    {
        return Some(x);
    }
    // Other starting points over the declared ranges (one or two coordinates).
    if n == 0 || n > 2 {
        return None;
    }
    let grid = |i: usize| -> Vec<f64> {
        let (lo, hi) = model
            .ranges
            .get(i)
            .copied()
            .flatten()
            .unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
        (0..9)
            .map(|k| lo + (hi - lo) * (k as f64 + 0.5) / 9.0)
            .collect()
    };
    let mut best: Option<(f64, Vec<f64>)> = None;
    let g0 = grid(0);
    let g1 = if n == 2 { grid(1) } else { vec![0.0] };
    for &a in &g0 {
        for &b in &g1 {
            let mut x0 = start.to_vec();
            x0[0] = a;
            if n == 2 {
                x0[1] = b;
            }
            if let Some(x) = try_from(&x0)
                && stable(&x)
            {
                let d: f64 = (0..n).map(|i| (x[i] - start[i]).powi(2)).sum();
                if best.as_ref().is_none_or(|(bd, _)| d < *bd) {
                    best = Some((d, x));
                }
            }
        }
    }
    best.map(|(_, x)| x)
}

pub(crate) fn round_to(v: f64, step: f64) -> f64 {
    (v / step).round() * step
}

/// One side of the switching surfaces a run visits: the modes of the
/// switches on their surface there, and the state at which the run first
/// enters it.
#[derive(Clone, Debug)]
pub(crate) struct SideVisit {
    pub modes: Vec<(usize, bool)>,
    pub entry: Vec<f64>,
}

/// The sides of the switches `on_surface` that a run from `x0` visits
/// (simulated at the nominal parameters over the experiment), in the order
/// it enters them. A side counts when the run spends more than 1 % of its
/// samples in it: a graze is not a visit.
pub(crate) fn sides_visited(
    ev: &Evaluator,
    params: &[f64],
    x0: &[f64],
    duration: Option<f64>,
    on_surface: &[usize],
) -> Vec<SideVisit> {
    let Some((mut st, t_end)) = experiment_run(ev, params, x0, duration) else {
        return Vec::new();
    };
    let mut ws = ev.workspace_with(params);
    let mut u = vec![0.0; ev.model.inputs.len()];
    let mut z = vec![0.0; ev.n_switches()];
    let mut visits: Vec<(SideVisit, usize)> = Vec::new();
    let steps = 2000;
    let record = |z: &[f64], x: &[f64], visits: &mut Vec<(SideVisit, usize)>| {
        if on_surface.iter().any(|&k| z[k].abs() <= 1e-9) {
            return;
        }
        let modes: Vec<(usize, bool)> = on_surface.iter().map(|&k| (k, z[k] > 0.0)).collect();
        match visits.iter_mut().find(|(v, _)| v.modes == modes) {
            Some((_, count)) => *count += 1,
            None => visits.push((
                SideVisit {
                    modes,
                    entry: x.to_vec(),
                },
                1,
            )),
        }
    };
    {
        let modes = st.modes();
        ev.input_signals(&mut ws, 0.0, &modes.switches, &mut u);
        ev.zero_crossings(&mut ws, 0.0, x0, &u, &modes.switches, &mut z);
        record(&z, x0, &mut visits);
    }
    for i in 1..=steps {
        let t = t_end * i as f64 / steps as f64;
        if st.advance_to(t).is_err() {
            break;
        }
        let modes = st.modes();
        ev.input_signals(&mut ws, t, &modes.switches, &mut u);
        ev.zero_crossings(&mut ws, t, st.state(), &u, &modes.switches, &mut z);
        let x = st.state().to_vec();
        record(&z, &x, &mut visits);
    }
    visits
        .into_iter()
        .filter(|(_, count)| *count * 100 > steps)
        .map(|(v, _)| v)
        .collect()
}
