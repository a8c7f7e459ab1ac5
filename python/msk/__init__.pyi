"""Type stubs of the msk Python API."""

import os
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, os.PathLike[str]]
Trial = Union[PathLike, Tuple[PathLike, Optional[str]]]
Value = Union[str, float, int]

class MskError(Exception):
    diagnostic: str
    location: Optional[str]
    def __init__(self, diagnostic: str, location: Optional[str] = None) -> None: ...

class Result:
    def __init__(self, data: Dict[str, Any]) -> None: ...
    @classmethod
    def from_json(cls, text: str) -> "Result": ...
    def to_dict(self) -> Dict[str, Any]: ...
    def keys(self) -> Any: ...
    def __getitem__(self, key: str) -> Any: ...
    def __contains__(self, key: object) -> bool: ...
    def __iter__(self) -> Iterator[str]: ...
    def __getattr__(self, name: str) -> Any: ...

class CheckResult(Result):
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
    text: str

class IdentResult(Result):
    parameters: Dict[str, Dict[str, Any]]
    @property
    def verdicts(self) -> Dict[str, str]: ...

class FitResult(Result):
    parameters: Dict[str, Dict[str, Any]]
    rmse: float
    mae: float
    @property
    def values(self) -> Dict[str, float]: ...
    def parameters_frame(self) -> Any: ...

class DiagnoseResult(Result):
    effect: Optional[str]
    effects: List[str]
    parameters: Dict[str, Dict[str, Any]]
    before: Dict[str, float]
    after: Dict[str, float]
    candidates: List[Dict[str, Any]]
    @property
    def values(self) -> Dict[str, float]: ...
    def parameters_frame(self) -> Any: ...

class FmuResult(Result):
    path: str
    guid: str
    model_identifier: str
    n_variables: int
    bytes: int
    warnings: List[str]

class Simulation:
    names: List[str]
    t: npt.NDArray[np.float64]
    values: npt.NDArray[np.float64]
    warnings: List[str]
    def __getitem__(self, name: str) -> npt.NDArray[np.float64]: ...
    def __len__(self) -> int: ...
    def to_pandas(self) -> Any: ...
    def to_csv(self, path: str) -> None: ...

class Model:
    text: str
    name: str
    subject: Optional[str]
    def __init__(self, text: str, name: str = "model.msk", subject: Optional[str] = None) -> None: ...
    def with_subject(self, subject: Optional[str]) -> "Model": ...
    def check(self) -> CheckResult: ...
    def ode(self, experiment: Optional[str] = None) -> OdeResult: ...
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
    ) -> Simulation: ...
    def ident(
        self,
        experiments: Optional[Sequence[str]] = None,
        outputs: Optional[Sequence[str]] = None,
        estimate: Optional[Sequence[str]] = None,
        rest: Optional[Mapping[str, Value]] = None,
        set: Optional[Mapping[str, Value]] = None,
        seed: Optional[int] = None,
    ) -> IdentResult: ...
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
    ) -> FitResult: ...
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
    ) -> DiagnoseResult: ...
    def build_fmu(self, path: PathLike, experiment: Optional[str] = None) -> FmuResult: ...

def load(path: PathLike, subject: Optional[str] = None) -> Model: ...
def fmu_runtime_bytes() -> int: ...
