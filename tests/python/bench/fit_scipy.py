"""The seven-parameter, six-trial elbow fit (thesis 5.4) as a user would
write it today with scipy (solve_ivp + Nelder-Mead, and solve_ivp +
least_squares multi-start until two starts agree, as `msk fit --seeds
global` does), timed in the same run as `msk fit` on the same data
(models/data/elbow_P2_*.csv) and the same least-squares objective; also
`msk fit` of one 2 s trial with the seven parameters, of the six trials
with one effect added (dry friction), and `msk diagnose` of the six
trials; prints the times and the ratios.

Usage: python tests/python/bench/fit_scipy.py [path/to/msk]
"""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares, minimize
from scipy.stats import qmc

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
MSK = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "target", "release", "msk")
TRIALS = ["exp2", "exp2_1kg", "exp2_2kg", "exp3", "exp3_1kg", "exp3_2kg"]
# Subject P2 (thesis Table 5.2), SI.
P2 = dict(m_arm=1.28, d_arm=0.163, l_arm=0.370, r_arm=0.039, d_load=0.360, d11=0.050, d12=0.285,
          d21=0.050, d22=0.255, x1t=0.116, x2t=0.130, x10=0.150, x20=0.161)
TH_EXT, TH_FLX, G = math.radians(150), math.radians(50), 9.81
NAMES = ["b_arm", "k_m1", "b_m1", "k_m2", "b_m2", "k_lim", "b_lim"]
GUESS = [0.2, 90.0, 0.3, 90.0, 0.3, 0.1, 0.05]          # models/elbow.msk's guesses
BOUNDS = [(0, 2), (0, 1000), (0, 20), (0, 1000), (0, 20), (0, 10), (0, 2)]


def setup(name):
    alpha = math.radians(90 if name.startswith("exp2") else 45)
    theta0 = math.radians(150 if name.startswith("exp2") else 45)
    load = 1.0 if name.endswith("1kg") else 2.0 if name.endswith("2kg") else 0.0
    return alpha, theta0, load


def rhs_factory(p, alpha, load):
    b_arm, k_m1, b_m1, k_m2, b_m2, k_lim, b_lim = p
    s = P2
    J = s["m_arm"] * s["r_arm"] ** 2 / 4 + s["m_arm"] * s["l_arm"] ** 2 / 3 + load * s["d_load"] ** 2
    mg = (s["m_arm"] * s["d_arm"] + load * s["d_load"]) * G
    l2c = math.sqrt(s["d22"] ** 2 - s["d21"] ** 2)

    def f(t, y):
        th, w = y
        tau = mg * math.sin(th + alpha) - b_arm * w
        l1 = math.sqrt(s["d11"] ** 2 + s["d12"] ** 2 - 2 * s["d11"] * s["d12"] * math.cos(th))
        r1 = s["d11"] * s["d12"] * math.sin(th) / l1
        f1 = max(0.0, k_m1 * (l1 - s["x1t"] - s["x10"]) + b_m1 * r1 * w)
        tau -= f1 * r1
        l2 = l2c + s["d21"] * (math.pi - th)
        f2 = max(0.0, k_m2 * (l2 - s["x2t"] - s["x20"]) - b_m2 * s["d21"] * w)
        tau += f2 * s["d21"]
        if th > TH_EXT:
            tau -= k_lim * (th - TH_EXT) + (b_lim * w if w > 0 else 0.0)
        if th < TH_FLX:
            tau -= k_lim * (th - TH_FLX) + (b_lim * w if w < 0 else 0.0)
        return [w, tau / J]
    return f


def load_data(name):
    t, th = [], []
    with open(os.path.join(ROOT, "models", "data", f"elbow_P2_{name}.csv")) as fh:
        for line in fh:
            if line.startswith("#") or line.startswith("time"):
                continue
            a, b = line.split(",")
            t.append(float(a))
            th.append(float(b))
    return np.array(t), np.array(th)


DATA = {n: load_data(n) for n in TRIALS}
EVALS = [0]


def residuals(p):
    """Measured minus simulated over the six trials (the least-squares
    residual vector of `msk fit`)."""
    EVALS[0] += 1
    out = []
    for n in TRIALS:
        alpha, th0, load = setup(n)
        t, th = DATA[n]
        sol = solve_ivp(rhs_factory(p, alpha, load), (0.0, t[-1]), [th0, 0.0], t_eval=t,
                        rtol=1e-6, atol=1e-8)
        if not sol.success:
            return np.full(sum(len(DATA[m][0]) for m in TRIALS), 1e5)
        out.append(sol.y[0] - th)
    return np.concatenate(out)


def scipy_multistart(max_starts):
    """least_squares (trf, bounded) from the guesses, then Halton points
    through the bounds (cubed, as msk spreads ranges from zero), until two
    starts reach the best cost within 0.1 %."""
    lo = np.array([b[0] for b in BOUNDS], dtype=float)
    hi = np.array([b[1] for b in BOUNDS], dtype=float)
    design = lo + (hi - lo) * qmc.Halton(d=len(BOUNDS), seed=1).random(max_starts) ** 3
    starts = [np.array(GUESS)] + list(design)
    costs = []
    for x0 in starts[:max_starts]:
        r = least_squares(residuals, x0, bounds=(lo, hi), x_scale="jac")
        costs.append(r.cost)
        best = min(costs)
        if sum(c - best <= 1e-3 * best for c in costs) >= 2:
            break
    return min(costs), len(costs)


def cost(p):
    EVALS[0] += 1
    if any(v < lo or v > hi for v, (lo, hi) in zip(p, BOUNDS)):
        return 1e10
    total = 0.0
    for n in TRIALS:
        alpha, th0, load = setup(n)
        t, th = DATA[n]
        sol = solve_ivp(rhs_factory(p, alpha, load), (0.0, t[-1]), [th0, 0.0], t_eval=t,
                        rtol=1e-6, atol=1e-8)
        if not sol.success:
            return 1e10
        total += 0.5 * float(np.sum((sol.y[0] - th) ** 2))
    return total


def run_msk(method, trials=TRIALS, command="fit", model=None):
    model = model or os.path.join(ROOT, "models", "elbow.msk")
    args = [MSK, command, model, "--subject", "P2", "--json"]
    args += ["--data=" + os.path.join(ROOT, "models", "data", f"elbow_P2_{n}.csv") + "@" + n for n in trials]
    if method == "nm":
        args += ["--method", "nelder-mead"]
    t0 = time.perf_counter()
    out = subprocess.run(args, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    j = json.loads(out.stdout)
    if command == "diagnose":
        return wall, j["effect"], j["after"]["rmse"]
    return wall, j["cost"], j["simulations"], j["rmse"]


def with_friction(path):
    """models/elbow.msk with an estimated dry friction at the elbow."""
    text = open(os.path.join(ROOT, "models", "elbow.msk")).read()
    text = text.replace("  damping b_arm\n", "  damping b_arm\n  friction mu_elbow\n", 1)
    text += "\nestimate mu_elbow : N m in [0, 0.5] guess 0.01\n"
    with open(path, "w") as fh:
        fh.write(text)
    return path


def main():
    lm = run_msk("lm")
    nm = run_msk("nm")
    one = run_msk("lm", trials=["exp3"])
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        eff = run_msk("lm", model=with_friction(os.path.join(d, "elbow_friction.msk")))
    dia = run_msk("lm", command="diagnose")
    print(f"msk fit, one 2 s trial (exp3), 7 parameters, global search: {one[0]:.3f} s wall ({one[2]} simulations)")
    print(f"msk fit, six trials, 7 parameters + dry friction, global search: {eff[0]:.3f} s wall ({eff[2]} simulations, RMSE {eff[3]:.3e} rad)")
    print(f"msk diagnose, six trials: {dia[0]:.3f} s wall (effect {dia[1]}, after-RMSE {dia[2]:.3e} rad)")
    max_starts = int(os.environ.get("MAXSTARTS", "4"))
    EVALS[0] = 0
    t0 = time.perf_counter()
    ls_cost, ls_starts = scipy_multistart(max_starts)
    t_ls = time.perf_counter() - t0
    print(f"scipy solve_ivp+least_squares multi-start: {t_ls:.3f} s (cost {ls_cost:.6e}, {ls_starts} starts, {EVALS[0]} residual evaluations = {6 * EVALS[0]} simulations)")
    print(f"ratio scipy least_squares multi-start / msk fit (global search): {t_ls / lm[0]:.1f}")
    EVALS[0] = 0
    # Nelder-Mead in 7 dimensions needs thousands of evaluations; capped
    # at MAXFEV (default 600) so that the run ends in minutes: the time per
    # evaluation and the cost reached are printed with it.
    maxfev = int(os.environ.get("MAXFEV", "600"))
    t0 = time.perf_counter()
    res = minimize(cost, GUESS, method="Nelder-Mead",
                   options={"maxfev": maxfev, "xatol": 1e-6, "fatol": 1e-10, "adaptive": True})
    t_sp = time.perf_counter() - t0
    rmse = math.sqrt(2 * res.fun / sum(len(DATA[n][0]) for n in TRIALS))
    per_eval = t_sp / EVALS[0]
    print(f"scipy: {EVALS[0]} evaluations in {t_sp:.1f} s, {per_eval * 1e3:.1f} ms each; converged: {res.success} ({res.message})")
    print(f"scipy: msk's LM simulations ({lm[2]}) would take {per_eval / 6 * lm[2]:.1f} s at scipy's cost per simulation;"
          f" msk's Nelder-Mead evaluations ({nm[2] // 6}) {per_eval * nm[2] / 6:.1f} s")
    print(f"msk fit, Levenberg-Marquardt: {lm[0]:.3f} s wall (cost {lm[1]:.6e}, RMSE {lm[3]:.3e} rad, {lm[2]} simulations)")
    print(f"msk fit, Nelder-Mead:         {nm[0]:.3f} s wall (cost {nm[1]:.6e}, RMSE {nm[3]:.3e} rad, {nm[2]} simulations)")
    print(f"scipy solve_ivp+Nelder-Mead:  {t_sp:.3f} s (cost {res.fun:.6e}, RMSE {rmse:.3e} rad, {EVALS[0]} objective evaluations = {6 * EVALS[0]} simulations)")
    print(f"ratio scipy (capped) / msk LM: {t_sp / lm[0]:.1f}")
    print(f"ratio scipy (capped) / msk Nelder-Mead: {t_sp / nm[0]:.1f}")
    print(f"ratio of time per simulation, scipy / msk Nelder-Mead: {per_eval / 6 / (nm[0] / nm[2]):.0f}")


if __name__ == "__main__":
    main()
