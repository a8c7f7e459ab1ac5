"""The package's types as a user's type checker sees them: the stub of the
compiled module (_msk.pyi) matches the module, the inline annotations pass
mypy --strict, and a user's mistake is caught."""

import subprocess
import sys

from conftest import REPO

GOOD = '''
import msk
m = msk.load("models/elbow.msk", subject="P2")
sim = m.simulate(experiment="exp3", t_end=2, dt=0.005, set={"m_load": "1 kg"})
theta = sim["theta"] * 2.0
fit = m.fit(data=[("a.csv", "exp2")], estimate=["k_m1"], quiet=True)
rmse: float = fit.rmse
k: float = fit.values["k_m1"]
names: list[str] = m.check().subjects
size: int = m.build_fmu("e.fmu").bytes
verdicts: dict[str, str] = m.ident(["exp2"]).verdicts
'''

BAD = '''
import msk
m = msk.load("models/elbow.msk")
m.simulate(t_end=[2])
n: int = m.fit(data=["a.csv"]).rmse
'''


def mypy(*args):
    return subprocess.run([sys.executable, "-m", "mypy", *args], capture_output=True, text=True,
                          cwd=REPO)


def test_the_compiled_modules_stub_matches_it():
    p = subprocess.run([sys.executable, "-m", "mypy.stubtest", "msk._msk"], capture_output=True,
                       text=True)
    assert p.returncode == 0, p.stdout + p.stderr


def test_user_code_type_checks_and_mistakes_are_caught(tmp_path):
    good, bad = tmp_path / "good.py", tmp_path / "bad.py"
    good.write_text(GOOD)
    bad.write_text(BAD)
    flags = ["--strict", "--no-incremental", "--cache-dir", str(tmp_path / "cache")]
    p = mypy(*flags, good)
    assert p.returncode == 0, p.stdout
    p = mypy(*flags, bad)
    assert p.returncode == 1, p.stdout
    assert f"{bad}:4:" in p.stdout and "t_end" in p.stdout, p.stdout
    assert f"{bad}:5:" in p.stdout and "float" in p.stdout, p.stdout
