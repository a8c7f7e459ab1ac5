"""Type stubs of the compiled module (python/src/lib.rs)."""

from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np
import numpy.typing as npt

__all__ = ["__version__", "run", "simulate", "build_fmu", "model_info", "fmu_runtime_bytes", "main"]
__version__: str

def run(
    args: List[str],
    model: Optional[Tuple[str, str]] = None,
    progress: Optional[Callable[[str, Any], None]] = None,
) -> str: ...
def simulate(
    args: List[str], model: Optional[Tuple[str, str]] = None
) -> Tuple[List[str], npt.NDArray[np.float64], npt.NDArray[np.float64], List[str]]: ...
def build_fmu(
    file: str,
    out: str,
    subject: Optional[str] = None,
    experiment: Optional[str] = None,
    model: Optional[Tuple[str, str]] = None,
) -> Dict[str, Any]: ...
def model_info(file: str, subject: Optional[str] = None, model: Optional[Tuple[str, str]] = None) -> str: ...
def fmu_runtime_bytes() -> int: ...
def main(argv: List[str]) -> int: ...
