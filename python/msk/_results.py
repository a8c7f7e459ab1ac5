"""Result objects: the JSON the ``msk`` command prints with ``--json``, with
its fields as attributes, and numpy/pandas views where those are the
convention."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any, Dict, Iterator, KeysView, List, Optional, Type, TypeVar

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    import pandas


R = TypeVar("R", bound="Result")


class Result:
    """The object a command prints with ``--json``.

    Every top-level field is an attribute (``r.rmse``) and an item
    (``r["rmse"]``); ``r.to_dict()`` is the whole object, equal to
    ``json.loads`` of the command's output.
    """

    _data: Dict[str, Any]

    def __init__(self, data: Dict[str, Any]):
        object.__setattr__(self, "_data", data)

    @classmethod
    def from_json(cls: Type[R], text: str) -> R:
        return cls(json.loads(text))

    def to_dict(self) -> Dict[str, Any]:
        return self._data

    def keys(self) -> KeysView[str]:
        return self._data.keys()

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __contains__(self, key: object) -> bool:
        return key in self._data

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __getattr__(self, name: str) -> Any:
        try:
            return self._data[name]
        except KeyError:
            raise AttributeError(
                f"{type(self).__name__} has no field {name!r} (fields: {', '.join(self._data)})"
            ) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is read-only")

    def __dir__(self) -> List[str]:
        return sorted(set(super().__dir__()) | {k for k in self._data if k.isidentifier()})

    def __repr__(self) -> str:
        fields = ", ".join(self._data)
        return f"{type(self).__name__}({fields})"


class CheckResult(Result):
    """``msk check``: ``summary`` is the command's ``ok: ...`` line; the other
    fields name what was checked (``model``, ``subjects``, ``experiments``,
    ``states``, ``params``, ``outputs``, ``inputs``, ``switches``,
    ``warnings``)."""

    summary: str
    model: str
    subjects: List[str]
    experiments: List[str]
    states: List[str]
    params: List[str]
    outputs: List[str]
    inputs: int
    switches: int
    warnings: List[str]


class OdeResult(Result):
    """``msk ode --json``: the compiled IR; ``text`` is ``msk ode``'s listing."""

    text: str


class IdentResult(Result):
    """``msk ident --json``."""

    parameters: Dict[str, Dict[str, Any]]

    @property
    def verdicts(self) -> Dict[str, str]:
        """Parameter name -> ``global`` | ``local`` | ``unidentifiable``."""
        return {k: v["verdict"] for k, v in self._data["parameters"].items()}


def _params_frame(params: Dict[str, Dict[str, Any]]) -> "pandas.DataFrame":
    import pandas as pd

    rows: List[Dict[str, Any]] = []
    for name, p in params.items():
        row: Dict[str, Any] = {"parameter": name}
        for k, v in p.items():
            if k == "ci95" and isinstance(v, list) and len(v) == 2:
                row["ci95_lo"], row["ci95_hi"] = v
            elif not isinstance(v, (dict, list)):
                row[k] = v
        rows.append(row)
    return pd.DataFrame(rows).set_index("parameter")


class FitResult(Result):
    """``msk fit --json``: ``parameters`` (value, ci95, ...), ``rmse``,
    ``mae`` and the rest of the command's fields."""

    parameters: Dict[str, Dict[str, Any]]
    rmse: float
    mae: float

    @property
    def values(self) -> Dict[str, float]:
        """Parameter name -> fitted value (SI; radians for angles)."""
        return {k: v["value"] for k, v in self._data["parameters"].items()}

    def parameters_frame(self) -> "pandas.DataFrame":
        """The parameters as a pandas DataFrame (one row each; needs pandas)."""
        return _params_frame(self._data["parameters"])


class DiagnoseResult(Result):
    """``msk diagnose --json``: ``effect``, ``effects``, ``parameters``,
    ``before``, ``after``, ``candidates``; ``augmented`` is the augmented
    model's text when an output file was asked for."""

    effect: Optional[str]
    effects: List[str]
    parameters: Dict[str, Dict[str, Any]]
    before: Dict[str, float]
    after: Dict[str, float]
    candidates: List[Dict[str, Any]]

    @property
    def values(self) -> Dict[str, float]:
        return {k: v["value"] for k, v in self._data["parameters"].items()}

    def parameters_frame(self) -> "pandas.DataFrame":
        return _params_frame(self._data["parameters"])


class FmuResult(Result):
    """``msk build``: ``path``, ``guid``, ``model_identifier``,
    ``n_variables``, ``bytes`` (the archive's size), ``warnings``."""

    path: str
    guid: str
    model_identifier: str
    n_variables: int
    bytes: int
    warnings: List[str]


class Simulation:
    """A simulation sampled on its output grid (SI units; angles in rad).

    Attributes:
        t: times (s), shape (n,).
        names: the output columns, in order.
        values: shape (n, len(names)); row i at time t[i].
        warnings: what the command prints as ``warning:`` lines.
    """

    def __init__(self, names: List[str], t: npt.NDArray[np.float64], values: npt.NDArray[np.float64],
                 warnings: List[str]):
        self.names = list(names)
        self.t = t
        self.values = values
        self.warnings = list(warnings)

    def __getitem__(self, name: str) -> npt.NDArray[np.float64]:
        """One output column: ``sim["theta"]``; ``sim["time"]`` is ``t``."""
        if name == "time":
            return self.t
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"no output {name!r} (outputs: {', '.join(self.names)})") from None

    def __len__(self) -> int:
        return len(self.t)

    def to_pandas(self) -> "pandas.DataFrame":
        """A DataFrame indexed by ``time`` with one column per output (needs pandas)."""
        import pandas as pd

        df = pd.DataFrame(self.values, columns=self.names)
        df.insert(0, "time", self.t)
        return df.set_index("time")

    def to_csv(self, path: str) -> None:
        """Writes the CSV ``msk simulate -o`` writes (``time`` first, SI)."""
        with open(path, "w", encoding="utf-8") as f:
            f.write(",".join(["time", *self.names]) + "\n")
            for t, row in zip(self.t, self.values):
                f.write(",".join(repr(float(x)) for x in (t, *row)) + "\n")

    def __repr__(self) -> str:
        return f"Simulation({len(self.t)} times, outputs {self.names})"


