"""Progress of long calls (``fit``, ``diagnose``): the library's own
progress updates (cost so far, simulations run) drawn by tqdm on stderr,
which renders in a terminal and in a Jupyter notebook alike."""

from __future__ import annotations

import sys
from typing import Any, Callable, Optional, TypeVar

T = TypeVar("T")
#: What the compiled code calls with each update: (kind, value).
Receiver = Callable[[str, Any], None]


def interactive() -> bool:
    """True in a terminal and in Jupyter (whose stderr is no terminal)."""
    if "ipykernel" in sys.modules:
        return True
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty())


def run(label: str, work: Callable[[Optional[Receiver]], T], quiet: bool) -> T:
    """Runs ``work(receiver)``; unless ``quiet`` or stderr is neither a
    terminal nor a notebook, the receiver draws ``msk LABEL`` with the
    updates the computation sends (its message and count)."""
    if quiet or not interactive():
        return work(None)
    from tqdm import tqdm

    bar = tqdm(total=None, desc=f"msk {label}", file=sys.stderr, leave=False,
               bar_format="{desc} [{elapsed}]")

    def receive(kind: str, value: Any) -> None:
        if kind == "message":
            bar.set_description_str(f"msk {value}", refresh=False)
            bar.update(0)
        elif kind == "position":
            bar.update(max(int(value) - bar.n, 0))
        elif kind == "inc":
            bar.update(int(value))

    try:
        return work(receive)
    finally:
        bar.close()
