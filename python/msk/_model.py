"""``msk.load`` and the ``Model`` methods. Each method runs the library code
of the matching ``msk`` command on the model's text, so it returns the same
numbers as the command line and raises ``MskError`` with the same
diagnostic. A ``Model`` holds only text (file name, model text, subject):
it pickles small and rebuilds on any machine, which is what a Dask worker
is sent."""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from . import _msk, _progress
from ._results import (
    CheckResult,
    DiagnoseResult,
    FitResult,
    FmuResult,
    IdentResult,
    OdeResult,
    Simulation,
)

PathLike = Union[str, "os.PathLike[str]"]
#: A trial: a data file, or (data file, experiment).
Trial = Union[PathLike, Tuple[PathLike, Optional[str]]]
Value = Union[str, float, int]


def load(path: PathLike, subject: Optional[str] = None) -> "Model":
    """Reads a ``.msk`` file. Nothing is compiled until a method is called;
    ``check()`` reports every error at once.

    >>> m = msk.load("models/elbow.msk", subject="P2")
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        from ._errors import MskError

        raise MskError(f"error: {path}: cannot read: {e.strerror}") from None
    return Model(text, name=path, subject=subject)


def _quantity(v: Value) -> str:
    """A value for the command line: strings keep their unit (``"1 kg"``),
    numbers are SI and written so they parse back to the same float."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"expected a number (SI) or a string with a unit, got {v!r}")
    return str(v) if isinstance(v, int) else repr(float(v))


def _sets(values: Optional[Mapping[str, Value]]) -> List[str]:
    out: List[str] = []
    for name, v in (values or {}).items():
        out += ["--set", f"{name}={_quantity(v)}"]
    return out


def _names(flag: str, names: Optional[Iterable[str]]) -> List[str]:
    names = [names] if isinstance(names, str) else list(names or [])
    return [flag, ",".join(names)] if names else []


def _opt(flag: str, value: Any) -> List[str]:
    if value is None:
        return []
    if isinstance(value, os.PathLike):
        return [flag, os.fspath(value)]
    return [flag, _quantity(value) if isinstance(value, (int, float)) else str(value)]


def _data(data: Optional[Sequence[Trial]]) -> List[str]:
    out: List[str] = []
    for d in data or []:
        if isinstance(d, tuple):
            f, exp = d
            arg = os.fspath(f) if exp is None else f"{os.fspath(f)}@{exp}"
        else:
            arg = os.fspath(d)
        out += ["--data", arg]
    return out


class Model:
    """A ``.msk`` model (its text) with a subject.

    Args:
        text: the model source.
        name: the file name used in diagnostics (``name:line:column``).
        subject: the subject parameter set (default: the model's default).
    """

    def __init__(self, text: str, name: str = "model.msk", subject: Optional[str] = None):
        self.text = text
        self.name = name
        self.subject = subject

    def __repr__(self) -> str:
        s = f", subject={self.subject!r}" if self.subject else ""
        return f"msk.Model({self.name!r}{s})"

    def with_subject(self, subject: Optional[str]) -> "Model":
        """The same model text with another subject."""
        return Model(self.text, self.name, subject)

    # -- plumbing ---------------------------------------------------------

    def _model(self) -> Tuple[str, str]:
        return (self.name, self.text)

    def _subject(self) -> List[str]:
        return ["--subject", self.subject] if self.subject else []

    def _run(self, args: List[str], progress: Optional[_progress.Receiver] = None) -> str:
        return _msk.run(args, self._model(), progress)

    # -- the commands -----------------------------------------------------

    def check(self) -> CheckResult:
        """``msk check``: names, units and physical sanity of every subject
        (or of this model's subject) and experiment. Raises ``MskError`` on
        the first error; warnings are in ``warnings``."""
        summary = self._run(["check", self.name, *self._subject()]).strip()
        info = json.loads(_msk.model_info(self.name, self.subject, self._model()))
        info["summary"] = summary
        return CheckResult(info)

    def ode(self, experiment: Optional[str] = None) -> OdeResult:
        """``msk ode --json``: the compiled state-space model (the IR) as a
        result object; its ``text`` field is ``msk ode``'s readable listing."""
        exp = _opt("--experiment", experiment)
        data = json.loads(self._run(["ode", self.name, *self._subject(), *exp, "--json"]))
        data["text"] = self._run(["ode", self.name, *self._subject(), *exp])
        return OdeResult(data)

    def simulate(
        self,
        experiment: Optional[str] = None,
        t_end: Optional[Value] = None,
        dt: Optional[Value] = None,
        set: Optional[Mapping[str, Value]] = None,
        rtol: Optional[float] = None,
        atol: Optional[float] = None,
        method: Optional[str] = None,
        step: Optional[Value] = None,
        outputs: Optional[Sequence[str]] = None,
    ) -> Simulation:
        """``msk simulate``: outputs on the grid 0, dt, ..., t_end.

        Times are seconds when numbers, or strings with a unit
        (``"500 ms"``); ``set`` overrides parameters and start states
        (``{"m_load": "1 kg", "theta": "100 deg"}``; numbers are SI).
        """
        args = [self.name, *self._subject(), *_opt("--experiment", experiment), *_sets(set)]
        args += _opt("--t-end", t_end) + _opt("--dt", dt) + _opt("--rtol", rtol) + _opt("--atol", atol)
        args += _opt("--method", method) + _opt("--step", step) + _names("--outputs", outputs)
        names, t, values, warnings = _msk.simulate(args, self._model())
        return Simulation(names, t, values, warnings)

    def ident(
        self,
        experiments: Optional[Sequence[str]] = None,
        outputs: Optional[Sequence[str]] = None,
        estimate: Optional[Sequence[str]] = None,
        rest: Optional[Mapping[str, Value]] = None,
        set: Optional[Mapping[str, Value]] = None,
        seed: Optional[int] = None,
    ) -> IdentResult:
        """``msk ident --json``: structural identifiability of the estimated
        parameters from the experiments analysed together."""
        exps = [experiments] if isinstance(experiments, str) else list(experiments or [])
        args = ["ident", self.name, *self._subject()]
        for e in exps:
            args += ["--experiment", e]
        args += _names("--outputs", outputs) + _names("--estimate", estimate) + _sets(set)
        for k, v in (rest or {}).items():
            args += ["--rest", f"{k}={_quantity(v)}"]
        args += _opt("--seed", seed) + ["--json"]
        return IdentResult.from_json(self._run(args))

    def _fit_args(self, data: Optional[Sequence[Trial]], trials: Optional[PathLike],
                  experiment: Optional[str], set: Optional[Mapping[str, Value]],
                  estimate: Optional[Sequence[str]], per_trial: Optional[Sequence[str]],
                  window: Optional[str], objective: Optional[str], method: Optional[str],
                  seeds: Optional[Union[str, int]], sync: bool, rtol: Optional[float],
                  plot: Optional[PathLike]) -> List[str]:
        args = [self.name, *self._subject(), *_data(data), *_opt("--trials", trials)]
        args += _opt("--experiment", experiment) + _sets(set) + _names("--estimate", estimate)
        args += _names("--per-trial", per_trial) + _opt("--window", window)
        args += _opt("--objective", objective) + _opt("--method", method)
        args += _opt("--seeds", seeds) + (["--sync"] if sync else [])
        args += _opt("--rtol", rtol) + _opt("--plot", plot) + ["--json"]
        return args

    def fit(
        self,
        data: Optional[Sequence[Trial]] = None,
        trials: Optional[PathLike] = None,
        experiment: Optional[str] = None,
        set: Optional[Mapping[str, Value]] = None,
        estimate: Optional[Sequence[str]] = None,
        per_trial: Optional[Sequence[str]] = None,
        window: Optional[str] = None,
        objective: Optional[str] = None,
        method: Optional[str] = None,
        seeds: Optional[Union[str, int]] = None,
        sync: bool = False,
        rtol: Optional[float] = None,
        plot: Optional[PathLike] = None,
        quiet: bool = False,
    ) -> FitResult:
        """``msk fit --json``: fits the estimated parameters to measured
        trials. ``data`` lists files or ``(file, experiment)`` pairs; the
        other arguments are the command's options. Shows the fit's progress
        (cost, simulations run) on stderr in a terminal or notebook unless
        ``quiet``."""
        args = ["fit", *self._fit_args(data, trials, experiment, set, estimate, per_trial,
                                       window, objective, method, seeds, sync, rtol, plot)]
        return FitResult.from_json(_progress.run("fit", lambda p: self._run(args, p), quiet))

    def diagnose(
        self,
        data: Optional[Sequence[Trial]] = None,
        trials: Optional[PathLike] = None,
        experiment: Optional[str] = None,
        set: Optional[Mapping[str, Value]] = None,
        estimate: Optional[Sequence[str]] = None,
        per_trial: Optional[Sequence[str]] = None,
        window: Optional[str] = None,
        objective: Optional[str] = None,
        method: Optional[str] = None,
        seeds: Optional[Union[str, int]] = None,
        sync: bool = False,
        rtol: Optional[float] = None,
        plot: Optional[PathLike] = None,
        out: Optional[PathLike] = None,
        max_effects: Optional[int] = None,
        quiet: bool = False,
    ) -> DiagnoseResult:
        """``msk diagnose --json``: fits, tries the effect library on the
        residual and keeps what explains it; ``out`` writes the augmented
        model (its text is then also the result's ``augmented`` field)."""
        args = ["diagnose", *self._fit_args(data, trials, experiment, set, estimate, per_trial,
                                            window, objective, method, seeds, sync, rtol, plot)]
        args += _opt("-o", out) + _opt("--max-effects", max_effects)
        result = json.loads(_progress.run("diagnose", lambda p: self._run(args, p), quiet))
        if out is not None:
            with open(out, encoding="utf-8") as f:
                result["augmented"] = f.read()
        return DiagnoseResult(result)

    def build_fmu(self, path: PathLike, experiment: Optional[str] = None) -> FmuResult:
        """``msk build``: writes an FMI 2.0 Co-Simulation FMU (the runtime is
        inside this package: no compiler or source tree needed)."""
        d = _msk.build_fmu(self.name, os.fspath(path), self.subject, experiment, self._model())
        d["path"] = os.fspath(d["path"])
        return FmuResult(d)
