"""FMI interoperability checks of msk's FMUs with independent clients.

Run by fmu/tests/python.rs (so `cargo test` runs it) as
    python interop.py CHECK DIR
where DIR holds the FMUs (<model>.fmu) and the references written by msk's
own simulator (<model>.ref.csv: time, then one column per output). CHECK is
one of: validate, calls, simulate, fmutool, fmisim. Exit status 0 on
success; every failure is printed.
"""
import csv
import os
import subprocess
import sys

import numpy as np

MODELS = ["pendulum", "double_pendulum", "elbow", "hill_modified", "hill_classical"]
TOL = 1e-6  # rad, the acceptance bound

# The elbow's input signal: F_ce1 steps to 30 N at 0.3 s and back to 0 at 1.2 s.
ELBOW_INPUT = [(0.0, 0.0), (0.3, 0.0), (0.3, 30.0), (1.2, 30.0), (1.2, 0.0), (2.0, 0.0)]


def read_ref(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    names = rows[0]
    data = np.array(rows[1:], dtype=float)
    return names, data


def compare(label, times, values, ref_names, ref, name):
    """Max difference of a result column against the reference at equal times."""
    col = ref_names.index(name)
    idx = np.searchsorted(ref[:, 0], times - 1e-9)
    if np.any(idx >= len(ref)) or np.max(np.abs(ref[idx, 0] - times)) > 1e-9:
        raise AssertionError(f"{label}: time grids differ")
    return float(np.max(np.abs(values - ref[idx, col])))


def check_validate(d):
    from fmpy.validation import validate_fmu

    bad = 0
    for m in MODELS:
        problems = validate_fmu(os.path.join(d, m + ".fmu"))
        print(f"validate {m}: {len(problems)} problem(s)")
        for p in problems:
            print("   ", p)
        bad += len(problems)
    return bad == 0


def check_calls(d):
    """Every FMI call fmpy makes in a run of each model returns fmi2OK, the
    FMU logs nothing above OK, and writing every parameter's declared start
    value back (fmpy's start_values) gives the same run bit for bit."""
    import fmpy

    ok = True
    for m in MODELS:
        path = os.path.join(d, m + ".fmu")
        calls, logs = [], []

        def log(env, name, status, category, message):
            logs.append((status, category, message))

        r = fmpy.simulate_fmu(path, stop_time=1.0, fmi_call_logger=calls.append, debug_logging=True, logger=log)
        # A status must be OK; a pointer (fmi2Instantiate) is 0x...
        results = [(c, c.rsplit(" -> ", 1)[1]) for c in calls if " -> " in c]
        bad = [c for c, res in results if res != "OK" and not res.startswith("0x")]
        problems = [l for l in logs if l[0] != 0]
        md = fmpy.read_model_description(path)
        starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.start is not None}
        back = fmpy.simulate_fmu(path, stop_time=1.0, start_values=starts)
        same = all(np.array_equal(r[n], back[n]) for n in r.dtype.names)
        print(f"calls {m}: {len(calls)} FMI calls, {len(bad)} not OK, {len(problems)} log messages above OK; {len(starts)} start values written back: same run {same}")
        for c in bad[:5] + problems[:5]:
            print("   ", c)
        ok &= not bad and not problems and same
    return ok


def elbow_input():
    return np.array(ELBOW_INPUT, dtype=[("time", np.float64), ("F_ce1", np.float64)])


def check_simulate(d):
    import fmpy

    ok = True
    for m, names in [("pendulum", ["theta"]), ("double_pendulum", ["theta_a", "theta_b"]), ("elbow", ["theta"])]:
        ref_names, ref = read_ref(os.path.join(d, m + ".ref.csv"))
        kw = {"input": elbow_input()} if m == "elbow" else {}
        # No output interval: fmpy takes DefaultExperiment@stepSize (5 ms).
        r = fmpy.simulate_fmu(os.path.join(d, m + ".fmu"), stop_time=ref[-1, 0], **kw)
        steps = np.diff(r["time"])
        for n in names:
            err = compare(m, r["time"], r[n], ref_names, ref, n)
            status = "ok" if err <= TOL else "FAIL"
            print(f"simulate {m} {n}: max |fmpy - msk| = {err:.3e} rad over {len(r)} points (step {np.median(steps):g} s) {status}")
            ok &= err <= TOL
    return ok


def check_fmutool(d):
    exe = os.path.join(os.path.dirname(sys.executable), "fmutool")
    ok = True
    for m in MODELS:
        p = subprocess.run([exe, "-input", os.path.join(d, m + ".fmu"), "-check"], capture_output=True, text=True)
        out = p.stdout + p.stderr
        # Log lines are "LEVEL | text"; an error is logged at ERROR or CRITICAL.
        errors = [l for l in out.splitlines() if l.split("|")[0].strip().upper() in ("ERROR", "CRITICAL", "FATAL")]
        verdicts = ["compliant with FMI-2.0" in out, "No semantic error" in out]
        print(f"fmutool -check {m}: exit {p.returncode}, {len(errors)} error line(s), conformity {verdicts[0]}, semantics {verdicts[1]}")
        if p.returncode != 0 or errors or not all(verdicts):
            print(out)
            ok = False
    return ok


def run_fmisim(exe, d, out, input_file=None):
    cmd = [exe, "--model", os.path.join(d, "elbow.fmu"), "--output-file", out]
    if input_file:
        cmd += ["--input-file", input_file]
    cmd += ["co-simulation", "--step", "0.005", "-f", "2.0", "-n", "0"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    print(" ".join(cmd), "->", p.returncode)
    if p.returncode != 0:
        print(p.stdout, p.stderr)
        return None
    names, data = read_ref(out)
    return [n.strip().strip('"') for n in names], data


def check_fmisim(d):
    """The elbow with fmi-sim: the free swing (inputs at their start
    values) against `msk simulate`, and a ramp of F_ce1 in an input file
    against msk's simulator with the ramp sampled at each communication
    point and held. (A step in the input file is not compared: fmi-sim
    applies a jump at a duplicated time one step late, a convention of the
    master, not of the FMU.)"""
    exe = os.environ.get("MSK_FMI_SIM")
    if not exe:
        print("fmi-sim: MSK_FMI_SIM not set")
        return False
    ok = True
    r = run_fmisim(exe, d, os.path.join(d, "elbow_fmisim.csv"))
    if r is None:
        return False
    names, data = r
    ref_names, ref = read_ref(os.path.join(d, "elbow_free.ref.csv"))
    for n in ["theta", "theta_dot"]:
        err = compare("fmi-sim", data[:, 0], data[:, names.index(n)], ref_names, ref, n)
        print(f"fmi-sim elbow free swing {n}: max |fmi-sim - msk simulate| = {err:.3e} over {len(data)} points")
        ok &= err <= (TOL if n == "theta" else 1e-5)
    ramp = os.path.join(d, "elbow_ramp_input.csv")
    with open(ramp, "w") as f:
        f.write("time,F_ce1\n0.0,0.0\n1.0,40.0\n2.0,0.0\n")
    r = run_fmisim(exe, d, os.path.join(d, "elbow_fmisim_ramp.csv"), ramp)
    if r is None:
        return False
    names, data = r
    ref_names, ref = read_ref(os.path.join(d, "elbow_ramp.ref.csv"))
    err = compare("fmi-sim", data[:, 0], data[:, names.index("theta")], ref_names, ref, "theta")
    print(f"fmi-sim elbow F_ce1 ramp theta: max |fmi-sim - msk| = {err:.3e} over {len(data)} points")
    return ok and err <= TOL


if __name__ == "__main__":
    check, d = sys.argv[1], sys.argv[2]
    ok = {"validate": check_validate, "calls": check_calls, "simulate": check_simulate, "fmutool": check_fmutool, "fmisim": check_fmisim}[check](d)
    sys.exit(0 if ok else 1)
