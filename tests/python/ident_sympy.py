"""Independent structural identifiability computations with sympy, for
tests/ident.rs to compare msk ident against.

Nothing here reads msk's compiled model: each system is derived from the
element laws of docs/physics.md (sections 3 and 5) and thesis section 4.2.4,
linearised, turned into transfer functions with sympy's cancel, and the
verdicts come from solving c(p) = c(p*) at a random rational point p* with
sympy's solve (global: one value in every solution; local: finitely many;
unidentifiable: free in some solution).

Prints one JSON object. `--time` adds the wall time of each analysis.
"""

import json
import random
import sys
import time

import sympy as sp

s = sp.Symbol("s")


def tf_coefficients(A, B, C, D=None, x0=None):
    """Normalised coefficients (monic denominator, common factors cancelled)
    of every output/input transfer function, and of the initial-condition
    response when x0 is given."""
    n = A.shape[0]
    inv = (s * sp.eye(n) - A).inv()
    out = []
    columns = [B[:, j] for j in range(B.shape[1])] if B is not None else []
    for i in range(C.shape[0]):
        for j, b in enumerate(columns):
            h = (C[i, :] * inv * b)[0, 0]
            if D is not None:
                h += D[i, j]
            out.extend(normalised(h))
        if x0 is not None:
            out.extend(normalised((C[i, :] * inv * x0)[0, 0]))
    return out


def normalised(h):
    h = sp.cancel(sp.together(h))
    num, den = sp.fraction(h)
    if num == 0:
        return []
    pd = sp.Poly(den, s)
    lc = pd.LC()
    coeffs = [sp.cancel(c / lc) for c in sp.Poly(num, s).all_coeffs()]
    coeffs += [sp.cancel(c / lc) for c in pd.all_coeffs()[1:]]
    return coeffs


def verdicts(coeffs, params, seed=1, point=None, positive=()):
    """Solve c(p) = c(p*) at a random rational p*."""
    rng = random.Random(seed)
    if point is None:
        point = {p: sp.Rational(rng.randint(2, 97), rng.randint(1, 9)) for p in params}
    eqs = []
    dens = []
    for c in coeffs:
        c = sp.cancel(c)
        if not (c.free_symbols & set(params)):
            continue
        num, den = sp.fraction(sp.cancel(c - c.subs(point)))
        eqs.append(sp.expand(num))
        dens.append(den)
    sols = sp.solve(eqs, params, dict=True) if eqs else [{}]
    good = []
    for sol in sols:
        if any(sp.simplify(d.subs(sol)) == 0 for d in dens):
            continue
        good.append(sol)
    out = {}
    for p in params:
        values = set()
        free = False
        for sol in good:
            v = sol.get(p, p)
            if v.free_symbols:
                free = True
            else:
                values.add(sp.nsimplify(v))
        if free or not good:
            out[str(p)] = "unidentifiable"
        elif len(values) == 1:
            out[str(p)] = "global"
        else:
            out[str(p)] = "local"
    return out


def hill_modified(m_unknown):
    """m x'' = m g - F, F = k_p (x - x0) + b x' + u (tension); about the
    equilibrium x* = x0 + m g / k_p. States (x, x')."""
    k_p, b, m = sp.symbols("k_p b m", positive=True)
    mv = m if m_unknown else sp.Integer(2)
    x, v, u = sp.symbols("x v u")
    g, x0 = sp.Rational(981, 100), sp.Rational(3, 10)
    F = k_p * (x - x0) + b * v + u
    f = [v, (mv * g - F) / mv]
    X = [x, v]
    xs = {x: x0 + mv * g / k_p, v: 0, u: 0}
    A = sp.Matrix([[sp.diff(fi, xj).subs(xs) for xj in X] for fi in f])
    B = sp.Matrix([[sp.diff(fi, u).subs(xs)] for fi in f])
    C = sp.Matrix([[1, 0]])
    params = [k_p, b] + ([m] if m_unknown else [])
    return verdicts(tf_coefficients(A, B, C), params)


def hill_classical(outputs, m_unknown):
    """Series spring k_s with [damper b || CE u], all in parallel with k_p,
    holding a hanging mass: F_s = k_s (x - c - l_s0) = b c' + u,
    F = k_p (x - x0) + F_s, m x'' = m g - F. States (x, x', c)."""
    k_p, k_s, b, m = sp.symbols("k_p k_s b m", positive=True)
    mv = m if m_unknown else sp.Integer(2)
    x, v, c, u = sp.symbols("x v c u")
    g, x0, ls0 = sp.Rational(981, 100), sp.Rational(3, 10), sp.Rational(1, 20)
    Fs = k_s * (x - c - ls0)
    F = k_p * (x - x0) + Fs
    f = [v, (mv * g - F) / mv, (Fs - u) / b]
    X = [x, v, c]
    xe = x0 + mv * g / k_p
    xs = {x: xe, v: 0, c: xe - ls0, u: 0}
    A = sp.Matrix([[sp.diff(fi, xj).subs(xs) for xj in X] for fi in f])
    B = sp.Matrix([[sp.diff(fi, u).subs(xs)] for fi in f])
    rows = []
    D = []
    for o in outputs:
        if o == "x":
            rows.append([1, 0, 0])
            D.append([0])
        else:
            rows.append([sp.diff(F, xj).subs(xs) for xj in X])
            D.append([sp.diff(F, u)])
    params = [k_p, k_s, b] + ([m] if m_unknown else [])
    return verdicts(tf_coefficients(A, B, sp.Matrix(rows), sp.Matrix(D)), params)


def first_order():
    """Thesis Eqns 4.33-4.35: x' = p1 x + p2 u, y = p3 x."""
    p1, p2, p3 = sp.symbols("p1 p2 p3")
    A, B, C = sp.Matrix([[p1]]), sp.Matrix([[p2]]), sp.Matrix([[p3]])
    coeffs = tf_coefficients(A, B, C)
    full = verdicts(coeffs, [p1, p2, p3])
    # Knowing p2: substitute a value and solve for the rest.
    known = verdicts([c.subs(p2, 3) for c in coeffs], [p1, p3])
    return {"verdicts": full, "p2_known": known}


# docs/physics.md section 3, subject P2 (thesis Tables 5.2, 5.3).
P2 = dict(
    m_arm="1.28", d_arm="0.163", l_arm="0.370", r_arm="0.039", d_load="0.360",
    d11="0.050", d12="0.285", d21="0.050", d22="0.255", x1t="0.116", x2t="0.130",
    x10="0.150", x20="0.161",
)
NOMINAL = dict(b_arm="0.285", k_m1="218", b_m1="0.188", k_m2="148", b_m2="0.192",
               k_lim="0.0436", b_lim="0.306")
EST = ["b_arm", "k_m1", "b_m1", "k_m2", "b_m2", "k_lim", "b_lim"]


def elbow_torque(theta, omega, alpha, m_load, sym):
    """Net torque about the elbow (both muscles taut, no limit active) and J."""
    q = {k: sp.Rational(v) for k, v in P2.items()}
    g = sp.Rational(981, 100)
    tau_g = (q["m_arm"] * q["d_arm"] + m_load * q["d_load"]) * g * sp.sin(theta + alpha)
    l1 = sp.sqrt(q["d11"] ** 2 + q["d12"] ** 2 - 2 * q["d11"] * q["d12"] * sp.cos(theta))
    x1 = l1 - q["x1t"]
    r1 = q["d11"] * q["d12"] * sp.sin(theta) / l1
    F1 = sym["k_m1"] * (x1 - q["x10"]) + sym["b_m1"] * r1 * omega
    l2 = sp.sqrt(q["d22"] ** 2 - q["d21"] ** 2) + q["d21"] * (sp.pi - theta)
    x2 = l2 - q["x2t"]
    F2 = sym["k_m2"] * (x2 - q["x20"]) - sym["b_m2"] * q["d21"] * omega
    tau = tau_g - F1 * r1 + F2 * q["d21"] - sym["b_arm"] * omega
    J = q["m_arm"] * q["r_arm"] ** 2 / 4 + q["m_arm"] * q["l_arm"] ** 2 / 3 + m_load * q["d_load"] ** 2
    return tau, J, (x1 - q["x10"], x2 - q["x20"])


def to_rational(v):
    return sp.Rational(str(sp.N(v, 30)))


def elbow_experiment(alpha_deg, start_deg):
    """One free-fall trial linearised at its rest angle: the equilibrium at
    the nominal values (nsolve from the hanging position), read to 0.01 deg."""
    th, om = sp.symbols("theta omega")
    sym = {k: sp.Symbol(k) for k in EST}
    alpha = sp.pi * alpha_deg / 180
    tau, J, stretch = elbow_torque(th, om, alpha, 0, sym)
    nominal = {sym[k]: sp.Rational(v) for k, v in NOMINAL.items()}
    rest = sp.nsolve(tau.subs(nominal).subs(om, 0), th, float(sp.pi - alpha))
    rest_deg = round(float(rest) * 180 / float(sp.pi), 2)
    th_r = sp.pi * sp.Rational(str(rest_deg)) / 180
    assert 50 < rest_deg < 150, "a limit is active at rest"
    assert all(float(e.subs(th, th_r)) > 0 for e in stretch), "a muscle is slack at rest"
    # Linearise: theta'' = (dtau/dtheta dtheta + dtau/domega domega) / J,
    # known constants (trig of the rest angle) as 30-digit rationals.
    K = -sp.diff(tau, th).subs({th: th_r, om: 0})
    Bd = -sp.diff(tau, om).subs({th: th_r, om: 0})
    K = sp.expand(K)
    K = sum(to_rational(K.coeff(sym[k])) * sym[k] for k in EST) + to_rational(K.subs({sym[k]: 0 for k in EST}))
    Bd = sp.expand(Bd)
    Bd = sum(to_rational(Bd.coeff(sym[k])) * sym[k] for k in EST)
    Jq = to_rational(J)
    A = sp.Matrix([[0, 1], [-K / Jq, -Bd / Jq]])
    C = sp.Matrix([[1, 0]])
    x0 = sp.Matrix([[sp.pi * (start_deg - sp.Rational(str(rest_deg))) / 180], [0]]).applyfunc(to_rational)
    coeffs = tf_coefficients(A, None, C, x0=x0)
    return rest_deg, coeffs, K, Bd, sym


def elbow(names):
    exps = {"exp2": (90, 150), "exp3": (45, 45)}
    coeffs = []
    out = {}
    sym = None
    for name in names:
        rest_deg, c, K, Bd, sym = elbow_experiment(*exps[name])
        coeffs += c
        out[name] = {
            "rest_deg": rest_deg,
            "K": {k: float(K.coeff(sym[k])) for k in EST},
            "B": {k: float(Bd.coeff(sym[k])) for k in EST},
        }
    out["verdicts"] = verdicts(coeffs, [sym[k] for k in EST])
    return out


def main():
    timing = "--time" in sys.argv
    results = {}
    times = {}

    def run(name, f):
        t0 = time.perf_counter()
        results[name] = f()
        times[name] = time.perf_counter() - t0

    run("hill_modified_x", lambda: hill_modified(False))
    run("hill_modified_x_m_unknown", lambda: hill_modified(True))
    run("hill_classical_x_F", lambda: hill_classical(["x", "F"], False))
    run("hill_classical_x", lambda: hill_classical(["x"], False))
    run("hill_classical_x_m_unknown", lambda: hill_classical(["x"], True))
    run("hill_classical_F_m_unknown", lambda: hill_classical(["F"], True))
    run("first_order", first_order)
    run("elbow_exp3", lambda: elbow(["exp3"]))
    run("elbow_exp2_exp3", lambda: elbow(["exp2", "exp3"]))
    if timing:
        results["seconds"] = times
    print(json.dumps(results))


if __name__ == "__main__":
    main()
