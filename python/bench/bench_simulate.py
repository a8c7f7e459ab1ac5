"""Binding overhead: simulating 10 s of the elbow (P2, exp3, rtol 1e-8,
events located) through the Python API, as an `msk simulate` process, and
in the library (criterion's figure from `cargo bench --bench simulate`).

    cargo bench --bench simulate -- 'elbow_exp3|compile_elbow'   # the in-library figures
    python python/bench/bench_simulate.py [--msk target/release/msk]

Prints the median wall times and their ratios (a benchmark, not a test).
"""

import argparse
import json
import shutil
import statistics
import subprocess
import time
from pathlib import Path

import msk

REPO = Path(__file__).resolve().parents[2]
CRITERION = REPO / "target" / "criterion" / "simulate"


def median_seconds(f, n):
    f()  # warm-up
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def criterion_seconds(bench):
    est = CRITERION / bench / "new" / "estimates.json"
    if not est.is_file():
        return None
    return json.loads(est.read_text())["median"]["point_estimate"] * 1e-9


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--msk", default=shutil.which("msk") or str(REPO / "target/release/msk"))
    ap.add_argument("-n", type=int, default=30)
    a = ap.parse_args()
    model = str(REPO / "models/elbow.msk")
    m = msk.load(model, subject="P2")
    api = median_seconds(lambda: m.simulate(experiment="exp3", t_end=10, dt=0.005, rtol=1e-8), a.n)
    cmd = [a.msk, "simulate", model, "--subject", "P2", "--experiment", "exp3", "--t-end", "10",
           "--dt", "0.005", "--rtol", "1e-8", "-o", "/dev/null"]
    proc = median_seconds(lambda: subprocess.run(cmd, check=True), max(5, a.n // 3))
    sim = criterion_seconds("elbow_exp3_10s_rtol1e-8")
    comp = criterion_seconds("compile_elbow")
    print(f"Python API m.simulate (compile + simulate + sample 2001 rows): {api * 1e3:.2f} ms")
    print(f"msk simulate process (-o /dev/null):                          {proc * 1e3:.2f} ms"
          f"  ({proc / api:.1f}x the API)")
    if sim is None or comp is None:
        print("in-library figures missing: run `cargo bench --bench simulate` first")
        return
    lib = sim + comp
    print(f"in the library (criterion: simulate {sim * 1e3:.2f} ms + compile {comp * 1e3:.2f} ms): "
          f"{lib * 1e3:.2f} ms")
    print(f"API / library: {api / lib:.2f}x; binding overhead {max(api - lib, 0) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
