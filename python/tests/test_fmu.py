"""build_fmu: the FMU passes fmpy's validation, equals m.simulate, is small,
and its binary (like the wheel's extension) needs no glibc newer than the
manylinux floor."""

import os
import re
import zipfile

import numpy as np
import pytest

import msk

#: The wheel's manylinux floor (python/build-wheel.sh).
GLIBC_FLOOR = (2, 17)


def glibc_versions(path):
    """The GLIBC_x.y symbol versions an ELF file requires (its .gnu.version_r)."""
    from elftools.elf.elffile import ELFFile
    from elftools.elf.gnuversions import GNUVerNeedSection

    found = set()
    with open(path, "rb") as f:
        for sec in ELFFile(f).iter_sections():
            if isinstance(sec, GNUVerNeedSection):
                for _, aux in sec.iter_versions():
                    for a in aux:
                        m = re.fullmatch(r"GLIBC_(\d+)\.(\d+)(?:\.(\d+))?", a.name)
                        if m:
                            found.add((int(m[1]), int(m[2])))
    return found


@pytest.fixture(scope="module")
def elbow_fmu(tmp_path_factory):
    m = msk.load("models/elbow.msk", subject="P2")
    path = tmp_path_factory.mktemp("fmu") / "elbow.fmu"
    return m, m.build_fmu(path, experiment="exp3")


def test_build_fmu_reports_what_it_wrote(elbow_fmu):
    _, r = elbow_fmu
    assert r.bytes == os.path.getsize(r.path)
    assert r.bytes < 2_000_000, f"elbow FMU is {r.bytes} bytes"
    assert r.model_identifier and r.n_variables > 5 and len(r.guid) > 8


def test_build_fmu_passes_fmpy_validation(elbow_fmu):
    from fmpy.validation import validate_fmu

    _, r = elbow_fmu
    assert validate_fmu(r.path) == []


def test_build_fmu_equals_simulate(elbow_fmu):
    import fmpy

    m, r = elbow_fmu
    sim = m.simulate(experiment="exp3", t_end=2, dt=0.005)
    res = fmpy.simulate_fmu(r.path, stop_time=2.0, output_interval=0.005, output=["theta"])
    assert len(res) == len(sim)
    assert np.allclose(res["time"], sim.t, atol=1e-12)
    worst = float(np.max(np.abs(res["theta"] - sim["theta"])))
    assert worst < 1e-6, f"FMU vs simulate: {worst} rad"


@pytest.mark.wheel
def test_fmu_binary_needs_only_old_glibc(elbow_fmu, tmp_path):
    _, r = elbow_fmu
    with zipfile.ZipFile(r.path) as z:
        (so,) = [n for n in z.namelist() if n.startswith("binaries/linux64/")]
        z.extract(so, tmp_path)
    versions = glibc_versions(tmp_path / so)
    assert versions, "the runtime links glibc: its symbol versions must be found"
    assert max(versions) <= GLIBC_FLOOR, f"needs GLIBC_{max(versions)}"
    # No debug info: a stripped runtime (the size test's reason).
    from elftools.elf.elffile import ELFFile

    with open(tmp_path / so, "rb") as f:
        debug = [s.name for s in ELFFile(f).iter_sections() if s.name.startswith(".debug")]
    assert debug == [], f"debug sections left: {debug}"


@pytest.mark.wheel
def test_extension_needs_only_old_glibc():
    from msk import _msk

    versions = glibc_versions(_msk.__file__)
    assert versions and max(versions) <= GLIBC_FLOOR, f"needs GLIBC_{max(versions)}"


@pytest.mark.wheel
def test_wheel_is_manylinux_per_auditwheel():
    import subprocess
    import sys

    wheel = os.environ.get("MSK_WHEEL")
    assert wheel, "MSK_WHEEL names the wheel under test (.ci/python sets it)"
    p = subprocess.run([sys.executable, "-m", "auditwheel", "show", wheel],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    text = " ".join(p.stdout.split())
    assert 'consistent with the following platform tag: "manylinux_2_17_x86_64"' in text, p.stdout


@pytest.mark.wheel
def test_no_build_machine_paths_in_the_binaries(elbow_fmu, tmp_path):
    from conftest import REPO
    from msk import _msk

    _, r = elbow_fmu
    with zipfile.ZipFile(r.path) as z:
        runtime = z.read([n for n in z.namelist() if n.startswith("binaries/")][0])
    with open(_msk.__file__, "rb") as f:
        ext = f.read()
    cargo_home = os.environ.get("CARGO_HOME", os.path.expanduser("~/.cargo"))
    for label, blob in [("FMU runtime", runtime), ("extension", ext)]:
        for path in (str(REPO), cargo_home):
            assert path.encode() not in blob, f"{label} contains {path}"
