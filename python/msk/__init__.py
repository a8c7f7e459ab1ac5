"""msk from Python: subject-specific musculoskeletal models.

>>> import msk
>>> m = msk.load("models/elbow.msk", subject="P2")
>>> sim = m.simulate(experiment="exp3", t_end=2, dt=0.005, set={"m_load": "1 kg"})
>>> sim["theta"][:3]             # numpy, radians
>>> fit = m.fit(data=[("exp2.csv", "exp2"), ("exp3.csv", "exp3")])
>>> fit.values["k_m1"], fit.rmse  # the fields of `msk fit --json`

Every method runs the library code of the ``msk`` command of the same name,
so numbers and error messages are those of the command line.
"""

from ._errors import MskError
from ._model import Model, load
from ._msk import __version__
from ._results import (
    CheckResult,
    DiagnoseResult,
    FitResult,
    FmuResult,
    IdentResult,
    OdeResult,
    Result,
    Simulation,
)


def fmu_runtime_bytes() -> int:
    """Size of the FMU runtime this installation puts in FMUs (0: none found)."""
    from . import _msk

    return _msk.fmu_runtime_bytes()


__all__ = [
    "CheckResult",
    "DiagnoseResult",
    "FitResult",
    "FmuResult",
    "IdentResult",
    "Model",
    "MskError",
    "OdeResult",
    "Result",
    "Simulation",
    "__version__",
    "fmu_runtime_bytes",
    "load",
]
