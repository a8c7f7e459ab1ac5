"""Planar chains in msk and MuJoCo, timed in one run at equal accuracy.

    pip install mujoco numpy
    python tests/python/bench/chain_mujoco.py [--quick]

Runs `cargo bench --bench chain -- --json FILE` (msk's compile, RHS and
10 s simulations at rtol 1e-5 .. 1e-8, each with its error at 10 s against
msk at rtol 1e-12), then simulates the same damped chains 10 s in MuJoCo
with RK4 at 1 ms (mujoco.rollout, no Python in the loop), measures MuJoCo's
error against the same reference, and prints, per chain, MuJoCo's time and
msk's time at the loosest tolerance that is at least as accurate.
"""

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import mujoco
from mujoco import rollout

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
# The chain of benches/chain.rs: 0.1 kg bars, com 0.1 m, joints 0.2 m apart,
# bar(0.2 m, 0.02 m) inertia about the com, damping 0.005 N m s/rad.
MASS, COM, LENGTH = 0.1, 0.1, 0.2
INERTIA = MASS * (0.2**2 + 0.02**2) / 12.0
DAMPING = 0.005


def mjcf(n):
    """The chain hanging along -z, hinges about y (the mirror image of
    msk's, so the joint angles are the same)."""
    body = ""
    for i in range(n, 0, -1):
        pos = "0 0 0" if i == 1 else f"0 0 {-LENGTH}"
        body = (
            f'<body name="s{i}" pos="{pos}">'
            f'<joint name="q{i}" type="hinge" axis="0 1 0" damping="{DAMPING}"/>'
            f'<inertial pos="0 0 {-COM}" mass="{MASS}" diaginertia="{INERTIA} {INERTIA} {INERTIA}"/>'
            f"{body}</body>"
        )
    return (
        '<mujoco><option timestep="0.001" integrator="RK4" gravity="0 0 -9.81">'
        '<flag contact="disable"/></option>'
        f"<worldbody>{body}</worldbody></mujoco>"
    )


def mujoco_run(n, reps):
    model = mujoco.MjModel.from_xml_string(mjcf(n))
    data = mujoco.MjData(model)
    data.qpos[:] = [0.5] + [0.1] * (n - 1)
    mujoco.mj_forward(model, data)
    size = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.empty(size)
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    nstep = 10_000
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        st, _ = rollout.rollout(model, data, state, nstep=nstep)
        times.append(time.perf_counter() - t0)
    # FULLPHYSICS state: time, qpos, qvel, ...
    q_end = st[0, -1, 1 : 1 + n]
    return float(np.median(times)), q_end


def main():
    quick = "--quick" in sys.argv
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "chain.json")
        args = ["cargo", "bench", "--bench", "chain", "--", "--json", out]
        if quick:
            args.append("--quick")
        subprocess.run(args, cwd=ROOT, check=True)
        with open(out) as f:
            rows = json.load(f)
    print("\nN | MuJoCo RK4 1 ms: time, max |q - q_ref| at 10 s | msk at equal accuracy: rtol, time | ratio")
    for row in rows:
        n = row["n"]
        t_mj, q_mj = mujoco_run(n, 5 if n < 20 else 3)
        err_mj = float(np.max(np.abs(np.asarray(q_mj) - np.asarray(row["reference"]))))
        ok = [s for s in row["sims"] if s["error"] <= err_mj]
        if ok:
            best = min(ok, key=lambda s: s["time_s"])
            print(
                f"{n:2} | {t_mj * 1e3:.1f} ms, {err_mj:.1e} | rtol {best['rtol']:.0e}, "
                f"{best['time_s'] * 1e3:.2f} ms ({best['error']:.1e}) | MuJoCo / msk = {t_mj / best['time_s']:.1f}"
            )
        else:
            print(f"{n:2} | {t_mj * 1e3:.1f} ms, {err_mj:.1e} | no msk tolerance as accurate")


if __name__ == "__main__":
    main()
