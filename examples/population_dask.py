"""Population fits on Dask: the passive parameters of many subjects, one
Dask task per subject, each calling the msk Python API.

The subjects are simulated here with known truths (the elbow's P2 geometry,
passive parameters spread around thesis Table 5.3), two free-swing trials
each (exp2, exp3). What goes to a worker is plain data: the model text, the
subject's trials as CSV text and the names to estimate; the worker builds
its own `msk.Model` from the text (nothing Rust-side is pickled), fits, and
returns the fitted values as a dict.

    python examples/population_dask.py                       # LocalCluster, 2 workers
    python examples/population_dask.py --scheduler tcp://host:8786   # a real cluster
    python examples/population_dask.py --workers 2 --check   # CI: serial equality, truths, timing

With --check it also fits every subject serially in this process, requires
each Dask fit to equal its serial fit, requires the truths to be recovered,
and prints subjects per second on 1 and on N workers.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

import msk

HERE = Path(__file__).resolve().parent
MODEL = HERE.parent / "models" / "elbow.msk"
TRIALS = ("exp2", "exp3")
#: Thesis Table 5.3, subject P2: the centre of the population.
CENTRE = {"k_m1": 218.0, "b_m1": 0.188, "k_m2": 148.0, "b_m2": 0.192}
#: Fitted relative error allowed against the truth (noise-free data).
RECOVERY = 1e-3


def population(n: int, seed: int = 7) -> List[Dict[str, float]]:
    """n subjects' true passive parameters: each within +-30 % of the centre."""
    rng = np.random.default_rng(seed)
    return [{k: float(v * rng.uniform(0.7, 1.3)) for k, v in CENTRE.items()} for _ in range(n)]


def simulate_trials(model: msk.Model, truth: Dict[str, float]) -> List[Tuple[str, str]]:
    """The subject's trials as (experiment, CSV text) measured at 200 Hz for 2 s."""
    out = []
    for exp in TRIALS:
        sim = model.simulate(experiment=exp, t_end=2, dt=0.005, set=truth, outputs=["theta"])
        rows = "".join(f"{float(t)!r},{float(th)!r}\n" for t, th in zip(sim.t, sim["theta"]))
        out.append((exp, "time [s],theta [rad]\n" + rows))
    return out


def fit_subject(model_text: str, name: str, subject: str, trials: List[Tuple[str, str]],
                estimate: List[str]) -> Dict[str, float]:
    """One task: fits a subject's trials. Runs on a worker; only strings in
    and a dict of floats out."""
    model = msk.Model(model_text, name=name, subject=subject)
    with tempfile.TemporaryDirectory() as d:
        data = []
        for exp, csv in trials:
            path = os.path.join(d, f"{exp}.csv")
            with open(path, "w") as f:
                f.write(csv)
            data.append((path, exp))
        r = model.fit(data=data, estimate=estimate, quiet=True)
    return r.values


def fit_on(client, model: msk.Model, subjects, estimate) -> Tuple[List[Dict[str, float]], float]:
    """Fits every subject on the cluster; (results in order, seconds)."""
    t0 = time.perf_counter()
    futures = [client.submit(fit_subject, model.text, model.name, model.subject, trials, estimate,
                             pure=False) for trials in subjects]
    results = client.gather(futures)
    return results, time.perf_counter() - t0


def local_cluster(workers: int):
    from distributed import Client, LocalCluster

    # One process per worker, one thread each: the fits run in parallel
    # processes, as on a cluster's nodes.
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", default=str(MODEL))
    ap.add_argument("--subjects", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler (instead of a LocalCluster)")
    ap.add_argument("--check", action="store_true",
                    help="also fit serially, compare, check the truths, time 1 and N workers")
    a = ap.parse_args(argv)

    model = msk.load(a.model, subject="P2")
    estimate = list(CENTRE)
    truths = population(a.subjects)
    subjects = [simulate_trials(model, t) for t in truths]
    print(f"{a.subjects} subjects x {len(TRIALS)} trials, estimating {', '.join(estimate)}")

    if a.scheduler:
        from distributed import Client

        with Client(a.scheduler) as client:
            results, secs = fit_on(client, model, subjects, estimate)
        print(f"{len(results)} subjects in {secs:.1f} s ({len(results) / secs:.2f} subjects/s)")
        for i, r in enumerate(results):
            print(f"subject {i}: " + ", ".join(f"{k} {v:.4g}" for k, v in r.items()))
        return 0

    timings = {}
    sizes = [1, a.workers] if a.check and a.workers != 1 else [a.workers]
    results = None
    for n in sizes:
        with local_cluster(n) as client:
            client.wait_for_workers(n)
            # Import msk on every worker before timing.
            client.run(lambda: __import__("msk") and None)
            got, secs = fit_on(client, model, subjects, estimate)
        timings[n] = secs
        if results is not None and got != results:
            print(f"FAIL: fits on {n} workers differ from those on {sizes[0]}", file=sys.stderr)
            return 1
        results = got
        print(f"{n} worker(s): {a.subjects / secs:.2f} subjects/s ({secs:.1f} s)")
    if len(timings) == 2:
        print(f"speed-up on {a.workers} workers: {timings[1] / timings[a.workers]:.2f}x")

    bad = 0
    if a.check:
        t0 = time.perf_counter()
        serial = [fit_subject(model.text, model.name, model.subject, s, estimate) for s in subjects]
        secs = time.perf_counter() - t0
        print(f"serial in this process: {a.subjects / secs:.2f} subjects/s ({secs:.1f} s)")
        for i, (dask_fit, serial_fit, truth) in enumerate(zip(results, serial, truths)):
            if dask_fit != serial_fit:
                print(f"FAIL subject {i}: Dask {dask_fit} != serial {serial_fit}", file=sys.stderr)
                bad += 1
            for k, v in truth.items():
                if abs(dask_fit[k] - v) > RECOVERY * abs(v):
                    print(f"FAIL subject {i}: {k} fitted {dask_fit[k]:.6g}, truth {v:.6g}",
                          file=sys.stderr)
                    bad += 1
    for i, (r, t) in enumerate(zip(results, truths)):
        print(f"subject {i}: " + ", ".join(f"{k} {r[k]:.4g} (truth {t[k]:.4g})" for k in r))
    if a.check:
        print("ok: every Dask fit equals its serial fit and recovers its truths" if not bad
              else f"{bad} failure(s)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
