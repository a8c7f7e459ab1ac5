"""Each API function against the msk command's output on the bundled
models: the same numbers, the same fields, the same errors."""

import json
import pickle

import numpy as np
import pytest

import msk
from conftest import DATA, REPO, cli, cli_json

BUNDLED = ["pendulum", "double_pendulum", "elbow", "hill_modified", "hill_classical"]


def untimed(x):
    """The JSON without its wall-clock fields (`seconds`), which differ run to run."""
    if isinstance(x, dict):
        return {k: untimed(v) for k, v in x.items() if k != "seconds"}
    if isinstance(x, list):
        return [untimed(v) for v in x]
    return x


def read_csv(text):
    lines = text.strip().splitlines()
    names = lines[0].split(",")
    rows = np.array([[float(x) for x in l.split(",")] for l in lines[1:]])
    return names, rows


@pytest.mark.parametrize("name", BUNDLED)
def test_check_is_the_commands(name):
    path = f"models/{name}.msk"
    r = msk.load(path).check()
    assert r.summary == cli("check", path).stdout.strip()
    assert r.summary.startswith("ok: model")
    assert r.model in r.summary


def test_check_names_subjects_and_experiments():
    r = msk.load("models/elbow.msk", subject="P2").check()
    assert {"P1", "P2", "P3", "P4"} <= set(r.subjects)
    assert {"exp1", "exp2", "exp3"} <= set(r.experiments)
    assert "theta" in r.outputs and "k_m1" in r.params


@pytest.mark.parametrize("name,subject,experiment", [
    ("elbow", "P2", "exp3"), ("pendulum", None, None), ("double_pendulum", None, None)])
def test_ode_is_the_commands_json(name, subject, experiment):
    args = [f"models/{name}.msk"] + (["--subject", subject] if subject else [])
    args += ["--experiment", experiment] if experiment else []
    r = msk.load(f"models/{name}.msk", subject=subject).ode(experiment=experiment)
    d = dict(r.to_dict())
    assert d.pop("text") == cli("ode", *args).stdout
    assert d == cli_json("ode", *args)


def test_simulate_is_the_commands_csv():
    m = msk.load("models/elbow.msk", subject="P2")
    sim = m.simulate(experiment="exp3", t_end=2, dt=0.005, set={"m_load": "1 kg"})
    names, rows = read_csv(cli("simulate", "models/elbow.msk", "--subject", "P2", "--experiment", "exp3",
                               "--t-end", "2", "--dt", "0.005", "--set", "m_load=1 kg").stdout)
    assert ["time", *sim.names] == names
    assert sim.values.shape == (401, len(sim.names))
    # Rust prints shortest round-trip decimals: equal to the last bit.
    assert np.array_equal(sim.t, rows[:, 0])
    assert np.array_equal(sim.values, rows[:, 1:])
    assert np.array_equal(sim["theta"], rows[:, names.index("theta")])
    df = sim.to_pandas()
    assert df.index.name == "time" and list(df.columns) == sim.names


def test_simulate_numbers_are_si_and_options_pass_through():
    m = msk.load("models/pendulum.msk")
    a = m.simulate(t_end="500 ms", dt="10 ms", set={"theta": "30 deg"}, method="rk4", step="1 ms")
    names, rows = read_csv(cli("simulate", "models/pendulum.msk", "--t-end", "500ms", "--dt", "10ms",
                               "--set", "theta=30deg", "--method", "rk4", "--step", "1ms").stdout)
    assert np.array_equal(a.values, rows[:, 1:])
    assert a["theta"][0] == pytest.approx(np.radians(30), abs=1e-15)
    b = m.simulate(t_end=0.5, dt=0.01, set={"theta": float(np.radians(30))}, method="rk4", step=0.001)
    assert np.array_equal(a.values, b.values)


def test_ident_is_the_commands_json():
    m = msk.load("models/elbow.msk", subject="P2")
    r = m.ident(["exp2", "exp3"])
    assert untimed(r.to_dict()) == untimed(cli_json("ident", "models/elbow.msk", "--subject", "P2",
                                    "--experiment", "exp2", "--experiment", "exp3"))
    assert set(r.verdicts.values()) <= {"global", "local", "unidentifiable"}
    assert r.verdicts.keys() == r.parameters.keys()


FIT_DATA = [(DATA / "elbow_P2_exp2.csv", "exp2"), (DATA / "elbow_P2_exp3.csv", "exp3")]
FIT_ARGS = ["--subject", "P2", "--estimate", "k_m1,b_m1,k_m2"]


def test_fit_is_the_commands_json():
    m = msk.load("models/elbow.msk", subject="P2")
    r = m.fit(data=FIT_DATA, estimate=["k_m1", "b_m1", "k_m2"], quiet=True)
    args = [a for d, e in FIT_DATA for a in ("--data", f"{d}@{e}")]
    want = cli_json("fit", "models/elbow.msk", *FIT_ARGS, *args)
    assert untimed(r.to_dict()) == untimed(want)
    assert r.rmse == want["rmse"] and r.values["k_m1"] == want["parameters"]["k_m1"]["value"]
    frame = r.parameters_frame()
    assert list(frame.index) == list(want["parameters"])
    assert frame.loc["k_m1", "value"] == want["parameters"]["k_m1"]["value"]


def test_diagnose_is_the_commands_json(tmp_path):
    m = msk.load("models/elbow.msk", subject="P2")
    data = [(DATA / "elbow_P2_exp3_dry_friction.csv", "exp3")]
    out = tmp_path / "augmented.msk"
    r = m.diagnose(data=data, estimate=["k_m1", "b_m1"], max_effects=1, out=out, quiet=True)
    want = cli_json("diagnose", "models/elbow.msk", "--subject", "P2", "--estimate", "k_m1,b_m1",
                    "--max-effects", "1", "--data", f"{data[0][0]}@exp3",
                    "-o", tmp_path / "cli.msk")
    d = dict(r.to_dict())
    assert d.pop("augmented") == out.read_text() == (tmp_path / "cli.msk").read_text()
    assert untimed(d) == untimed(want)
    assert r.effect == want["effect"]


def test_a_unit_error_raises_with_its_location(tmp_path):
    text = (REPO / "models/pendulum.msk").read_text()
    bad = text.replace("kg", "s", 1)
    assert bad != text
    path = tmp_path / "bad_unit.msk"
    path.write_text(bad)
    with pytest.raises(msk.MskError) as e:
        msk.load(path).check()
    err = e.value
    assert err.location and err.location.startswith(f"{path}:")
    line, col = map(int, err.location.split(":")[1:])
    assert str(err).startswith(f"error: {err.location}: ")
    assert "^" in str(err) or "\u2500" in str(err)  # miette's caret under the text
    assert bad.splitlines()[line - 1].strip() in str(err)
    # The command prints the same diagnostic.
    p = cli("check", path, check=False)
    assert p.returncode == 1
    assert p.stderr.strip() == str(err)


def test_other_errors_raise_msk_error():
    m = msk.load("models/elbow.msk")
    with pytest.raises(msk.MskError, match="nope"):
        m.simulate(experiment="nope")
    with pytest.raises(msk.MskError, match="cannot read"):
        msk.load("models/no_such_model.msk")
    with pytest.raises(msk.MskError) as e:
        m.fit(data=[("models/data/no_such.csv", "exp2")], quiet=True)
    assert "no_such.csv" in str(e.value)
    with pytest.raises(msk.MskError):
        m.simulate(t_end="2 kg")


def test_a_model_is_its_text():
    m = msk.load("models/pendulum.msk")
    m2 = pickle.loads(pickle.dumps(m))
    assert m2.text == m.text and m2.name == m.name
    # The text is what counts, not the file: a copy under a name that does not exist.
    far = msk.Model(m.text, name="elsewhere/pendulum.msk")
    assert np.array_equal(far.simulate(t_end=1).values, m.simulate(t_end=1).values)
    assert len(pickle.dumps(m)) < 2 * len(m.text.encode()) + 500


def test_progress_only_when_interactive_and_not_quiet(monkeypatch, capfd):
    m = msk.load("models/elbow.msk", subject="P2")
    kw = dict(data=FIT_DATA[:1], estimate=["k_m1"])
    quiet = m.fit(quiet=True, **kw)
    assert capfd.readouterr().err == ""
    from msk import _progress

    monkeypatch.setattr(_progress, "interactive", lambda: True)
    # tqdm draws at most every 0.1 s; this fit may be over sooner, so every
    # update is drawn here to see which ones arrive.
    import functools

    import tqdm

    monkeypatch.setattr(tqdm, "tqdm", functools.partial(tqdm.tqdm, mininterval=0))
    m.fit(quiet=True, **kw)
    assert capfd.readouterr().err == ""
    shown = m.fit(quiet=False, **kw)
    err = capfd.readouterr().err
    # The library's own updates: the cost so far and the simulations run.
    assert "msk fit: cost" in err and "simulations" in err, err
    assert untimed(shown.to_dict()) == untimed(quiet.to_dict())
    m.diagnose(data=[(DATA / "elbow_P2_exp3_dry_friction.csv", "exp3")], estimate=["k_m1"],
               max_effects=1, quiet=False)
    err = capfd.readouterr().err
    assert "msk diagnose: stage 1:" in err and "candidates" in err, err


def test_the_wheels_msk_command(tmp_path):
    import shutil
    import subprocess

    exe = shutil.which("msk")
    assert exe, "the wheel installs an msk command"
    p = subprocess.run([exe, "check", "models/pendulum.msk"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout == cli("check", "models/pendulum.msk").stdout
    p = subprocess.run([exe, "build", "models/elbow.msk", "-o", tmp_path / "e.fmu"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "MB" in p.stderr or "kB" in p.stderr
    p = subprocess.run([exe, "check", "nope.msk"], capture_output=True, text=True)
    assert p.returncode == 1 and "nope.msk" in p.stderr
