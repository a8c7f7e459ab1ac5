"""Shared helpers of the msk Python API tests.

The API is compared with the ``msk`` command: $MSK_BIN (CI points it at the
Rust binary built by cargo), else the ``msk`` script installed with the
wheel. Models and data are the repository's (``$MSK_REPO``, default: two
folders up from here).
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(os.environ.get("MSK_REPO", Path(__file__).resolve().parents[2]))
MODELS = REPO / "models"
DATA = MODELS / "data"


def msk_bin() -> str:
    exe = os.environ.get("MSK_BIN") or shutil.which("msk")
    if not exe:
        raise RuntimeError("no msk command: set MSK_BIN or install the wheel")
    return exe


def cli(*args, check=True) -> subprocess.CompletedProcess:
    """Runs the msk command from the repository root (the models' relative
    paths then read the same in both)."""
    p = subprocess.run([msk_bin(), *map(str, args)], cwd=REPO, capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"msk {' '.join(map(str, args))} failed:\n{p.stderr}")
    return p


def cli_json(*args):
    return json.loads(cli(*args, "--json").stdout)


@pytest.fixture(autouse=True)
def in_repo(monkeypatch):
    """Every test runs in the repository root, as the command above does."""
    monkeypatch.chdir(REPO)
