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


# ---------------------------------------------------------------------------
# The cases of tests/data/ident (each derived from its element laws here).

G = sp.Rational(981, 100)


def release_coefficients(A, C, x0, E=None):
    """Initial-condition response coefficients of E x' = A x, y = C x."""
    if E is None:
        return tf_coefficients(A, None, C, x0=x0)
    n = A.shape[0]
    P = s * E - A
    out = []
    b = E * x0
    for i in range(C.shape[0]):
        h = (C[i, :] * P.LUsolve(b))[0, 0]
        out.extend(normalised(h))
    return out


def read_rest(value, angle=True):
    """An observed rest: 0.01 deg (or 0.01 mm), as msk reads it."""
    if angle:
        deg = round(float(value) * 180 / float(sp.pi), 2)
        return sp.pi * sp.Rational(str(deg)) / 180
    return sp.Rational(str(round(float(value), 5)))


def six_extensors():
    """m x'' = m g - sum k_i (x - x0) - sum b_i x' (all taut), released
    from 0.12 m about the rest; and each set of ten measured."""
    ks = sp.symbols("k1:7")
    bs = sp.symbols("b1:7")
    m, x0 = sp.Integer(1), sp.Rational(5, 100)
    nominal_k = [200, 210, 220, 230, 240, 250]
    xr = read_rest(x0 + m * G / sum(nominal_k), angle=False)
    A = sp.Matrix([[0, 1], [-sum(ks) / m, -sum(bs) / m]])
    C = sp.Matrix([[1, 0]])
    coeffs = release_coefficients(A, C, sp.Matrix([sp.Rational(12, 100) - xr, 0]))
    params = list(ks) + list(bs)
    out = {"verdicts": verdicts(coeffs, params)}
    rng = random.Random(5)
    sets = {}
    for kk in ks:
        for bb in bs:
            known = [p for p in params if p not in (kk, bb)]
            point = {p: sp.Rational(rng.randint(2, 97), rng.randint(1, 9)) for p in known}
            v = verdicts([sp.cancel(c.subs(point)) for c in coeffs], [kk, bb])
            sets[",".join(sorted(str(p) for p in known))] = sorted(set(v.values()))
    out["if_known"] = sets
    return out


def kink(sides):
    """I theta'' = -m g l sin(theta) - c theta' - k theta [theta > 0]: the
    rest theta = 0 on the limit's surface. Each side visited contributes
    its own response (the limit side from the start, the other from a
    state on the surface with a velocity)."""
    k, c = sp.symbols("k c")
    I, mgl = sp.Rational(5, 100), sp.Rational(5, 10) * G * sp.Rational(3, 10)
    C = sp.Matrix([[1, 0]])
    coeffs = []
    if "on" in sides:
        A = sp.Matrix([[0, 1], [-(mgl + k) / I, -c / I]])
        coeffs += release_coefficients(A, C, sp.Matrix([sp.Rational(3, 10), 0]))
    if "off" in sides:
        A = sp.Matrix([[0, 1], [-mgl / I, -c / I]])
        coeffs += release_coefficients(A, C, sp.Matrix([0, -1]))
    return verdicts(coeffs, [k, c])


def sensor(static):
    """I theta'' = -m g l sin(theta) - c theta'; theta_m(t) = theta(t - T) +
    off. The release response times e^(-sT): T is a coefficient of its own;
    the reading at rest (theta = 0) is off."""
    I, c, T, off = sp.symbols("I c T off")
    mgl = sp.Rational(5, 10) * G * sp.Rational(3, 10)
    A = sp.Matrix([[0, 1], [-mgl / I, -c / I]])
    coeffs = release_coefficients(A, sp.Matrix([[1, 0]]), sp.Matrix([sp.Rational(3, 10), 0]))
    coeffs.append(T)
    if static:
        coeffs.append(0 + off)
    return verdicts(coeffs, [I, c, T, off])


def rest_formula(static):
    """m x'' = m g - k (x - x0) - b x' at rest, nothing exciting it; the
    observed rest 0.3981 m gives k (x_r - x0) = m g."""
    k, b = sp.symbols("k b")
    m, x0, xr = 2, sp.Rational(3, 10), sp.Rational(3981, 10000)
    coeffs = []
    if static:
        # The balance solved for the stiffness: an observed value.
        coeffs.append(k * (xr - x0) - m * G)
    return verdicts(coeffs, [k, b], point={k: m * G / (xr - x0), b: 7})


def wrap():
    """I theta'' = -m g d sin(theta) + r k (sqrt(D^2 - r^2) + r (pi - theta)
    - x0) - c theta', released from 100 deg about the rest (nsolve at the
    nominal values, read to 0.01 deg). The static balance has the square
    root in it and is not used."""
    r, k, c, th = sp.symbols("r k c theta")
    m, d, I, D, x0 = 1, sp.Rational(15, 100), sp.Rational(5, 100), sp.Rational(2, 10), sp.Rational(17, 100)
    tau = -m * G * d * sp.sin(th) + r * k * (sp.sqrt(D**2 - r**2) + r * (sp.pi - th) - x0)
    nominal = {r: sp.Rational(3, 100), k: 470}
    rest = sp.nsolve(tau.subs(nominal), th, 1.0)
    thr = read_rest(rest)
    K = to_rational(-sp.diff(-m * G * d * sp.sin(th), th).subs(th, thr)) + r**2 * k
    A = sp.Matrix([[0, 1], [-K / I, -c / I]])
    x0v = sp.Matrix([to_rational(sp.pi * 100 / 180 - thr), 0])
    coeffs = release_coefficients(A, sp.Matrix([[1, 0]]), x0v)
    return verdicts(coeffs, [r, k, c])


def chain3(unknown):
    """Three links hanging from a pivot (relative angles q1..q3), torque
    on the top joint: M(0) q'' + C q' + K q = e1 tau from the Lagrangian,
    in descriptor form (M never inverted): Y = (s^2 M + s C + K)^-1 e1 U."""
    names = ["m1", "m2", "m3", "a1", "a2", "a3", "I1", "I2", "I3", "c1", "c2", "c3"]
    nominal = dict(m1=sp.Rational(12, 10), m2=sp.Rational(9, 10), m3=sp.Rational(5, 10),
                   a1=sp.Rational(15, 100), a2=sp.Rational(12, 100), a3=sp.Rational(1, 10),
                   I1=sp.Rational(1, 100), I2=sp.Rational(5, 1000), I3=sp.Rational(2, 1000),
                   c1=sp.Rational(5, 100), c2=sp.Rational(4, 100), c3=sp.Rational(3, 100))
    sym = {n: (sp.Symbol(n) if n in unknown else nominal[n]) for n in names}
    L1, L2 = sp.Rational(3, 10), sp.Rational(25, 100)
    q = sp.symbols("q1:4")
    qd = sp.symbols("w1:4")
    phi = [q[0], q[0] + q[1], q[0] + q[1] + q[2]]
    joints = [(0, 0), None, None]
    T = 0
    V = 0
    jx, jy = sp.Integer(0), sp.Integer(0)
    for i in range(3):
        m, a, I = sym[f"m{i+1}"], sym[f"a{i+1}"], sym[f"I{i+1}"]
        cx, cy = jx + a * sp.sin(phi[i]), jy - a * sp.cos(phi[i])
        w = sum(qd[: i + 1])
        vx = sum(sp.diff(cx, q[j]) * qd[j] for j in range(3))
        vy = sum(sp.diff(cy, q[j]) * qd[j] for j in range(3))
        T += m * (vx**2 + vy**2) / 2 + I * w**2 / 2
        V += m * G * cy
        if i < 2:
            Lk = [L1, L2][i]
            jx, jy = jx + Lk * sp.sin(phi[i]), jy - Lk * sp.cos(phi[i])
    at0 = {**{x: 0 for x in q}, **{x: 0 for x in qd}}
    M = sp.Matrix(3, 3, lambda i, j: sp.diff(T, qd[i], qd[j]).subs(at0))
    K = sp.Matrix(3, 3, lambda i, j: sp.diff(V, q[i], q[j]).subs(at0))
    Cd = sp.diag(sym["c1"], sym["c2"], sym["c3"])
    P = (s**2 * M + s * Cd + K).applyfunc(sp.expand)
    detP = sp.expand(P.det(method="berkowitz"))
    adj = P.adjugate(method="berkowitz")
    coeffs = []
    for i in range(3):
        coeffs.extend(normalised(adj[i, 0] / detP))
    return verdicts(coeffs, [sp.Symbol(n) for n in names if n in unknown])


CHAIN_UNKNOWNS = {
    6: ["I1", "I2", "I3", "c1", "c2", "c3"],
    9: ["m1", "m2", "m3", "I1", "I2", "I3", "c1", "c2", "c3"],
    12: ["m1", "m2", "m3", "a1", "a2", "a3", "I1", "I2", "I3", "c1", "c2", "c3"],
}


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
    run("elbow_exp3", lambda: elbow(["exp3"]))
    run("elbow_exp2_exp3", lambda: elbow(["exp2", "exp3"]))
    if "--chain" in sys.argv:
        # Only the chain with this many unknowns (for the benchmark).
        k = int(sys.argv[sys.argv.index("--chain") + 1])
        results.clear()
        times.clear()
        run(f"chain3_{k}", lambda: chain3(CHAIN_UNKNOWNS[k]))
        results["seconds"] = times
        print(json.dumps(results))
        return
    run("six_extensors", six_extensors)
    run("kink_both_sides", lambda: kink({"on", "off"}))
    run("kink_slack_side_alone", lambda: kink({"off"}))
    run("sensor", lambda: sensor(False))
    run("sensor_with_static", lambda: sensor(True))
    run("rest_formula", lambda: rest_formula(False))
    run("rest_formula_with_static", lambda: rest_formula(True))
    run("wrap", wrap)
    run("chain3_6", lambda: chain3(CHAIN_UNKNOWNS[6]))
    if timing:
        results["seconds"] = times
    print(json.dumps(results))


if __name__ == "__main__":
    main()
