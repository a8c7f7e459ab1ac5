"""Independent reference for tests/stiff.rs: the elbow of docs/physics.md
section 3 (subject P2, experiment exp1: no tilt, no load, released at
90 deg) with its biceps made stiff, derived again here and integrated by
scipy's Radau at rtol 1e-10.

  compliant: the modified Hill biceps with a compliant tendon of 2e5 N/m:
    state x (bulk length), tendon force F = kt (l - x - x1t) when taut,
    b x' = F - k (x - x10).
  classical: a classical Hill biceps with a 2e5 N/m series element of rest
    length 20 mm: state xc (CE length), Fs = ks (l - x1t - xc - ls0),
    b xc' = Fs, F = max(0, Fs + k (l - x1t - x10)).

Prints {"t": [...], "compliant": [theta...], "classical": [theta...]} as
JSON, every 10 ms over 2 s.
"""

import json
import math

import numpy as np
from scipy.integrate import solve_ivp

m_arm, d_arm, l_arm, r_arm = 1.28, 0.163, 0.370, 0.039
d11, d12, d21, d22 = 0.050, 0.285, 0.050, 0.255
x1t, x2t, x10, x20 = 0.116, 0.130, 0.150, 0.161
b_arm, k_m1, b_m1, k_m2, b_m2 = 0.285, 218.0, 0.188, 148.0, 0.192
k_lim, b_lim = 0.0436, 0.306
th_ext, th_flx = math.radians(150.0), math.radians(50.0)
g = 9.81
k_stiff = 2e5
ls0 = 0.020
J = m_arm * r_arm**2 / 4 + m_arm * l_arm**2 / 3


def biceps_path(th):
    """Length origin to insertion (law of cosines) and dl/dtheta."""
    l = math.sqrt(d11**2 + d12**2 - 2 * d11 * d12 * math.cos(th))
    return l, d11 * d12 * math.sin(th) / l


def joint_torques(th, thd):
    """Everything but the biceps: gravity, triceps, damping, soft limits."""
    tau = m_arm * d_arm * g * math.sin(th)
    # The triceps wraps an arc of radius d21 that is empty at 180 deg.
    l2 = math.sqrt(d22**2 - d21**2) + d21 * (math.pi - th)
    f2 = max(0.0, k_m2 * (l2 - x2t - x20) - b_m2 * d21 * thd)
    tau += f2 * d21 - b_arm * thd
    if th > th_ext:
        tau += -k_lim * (th - th_ext) - (b_lim * thd if thd > 0 else 0.0)
    if th < th_flx:
        tau += -k_lim * (th - th_flx) - (b_lim * thd if thd < 0 else 0.0)
    return tau


def compliant(t, y):
    th, thd, x = y
    l, dl = biceps_path(th)
    stretch = l - x - x1t
    f = k_stiff * stretch if stretch > 0 else 0.0
    return [thd, (joint_torques(th, thd) - f * dl) / J, (f - k_m1 * (x - x10)) / b_m1]


def classical(t, y):
    th, thd, xc = y
    l, dl = biceps_path(th)
    fs = k_stiff * (l - x1t - xc - ls0)
    f = max(0.0, fs + k_m1 * (l - x1t - x10))
    return [thd, (joint_torques(th, thd) - f * dl) / J, fs / b_m1]


def jac(rhs):
    """Central-difference Jacobian for Radau's Newton iteration."""

    def j(t, y):
        y = np.asarray(y, dtype=float)
        out = np.zeros((3, 3))
        for i in range(3):
            h = 1e-7 * max(1.0, abs(y[i]))
            yp, ym = y.copy(), y.copy()
            yp[i] += h
            ym[i] -= h
            out[:, i] = (np.array(rhs(t, yp)) - np.array(rhs(t, ym))) / (2 * h)
        return out

    return j


def main():
    th0 = math.pi / 2
    l0, _ = biceps_path(th0)
    # Start at rest, internal state at equilibrium (no contractile force).
    x0 = (k_stiff * (l0 - x1t) + k_m1 * x10) / (k_stiff + k_m1)
    xc0 = l0 - x1t - ls0
    t = np.round(np.arange(0, 201) * 0.01, 12)
    out = {"t": t.tolist()}
    for name, rhs, s0 in [("compliant", compliant, x0), ("classical", classical, xc0)]:
        sol = solve_ivp(
            rhs,
            (0.0, 2.0),
            [th0, 0.0, s0],
            method="Radau",
            rtol=1e-10,
            atol=1e-12,
            jac=jac(rhs),
            t_eval=t,
        )
        if not sol.success:
            raise SystemExit(f"{name}: {sol.message}")
        out[name] = sol.y[0].tolist()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
