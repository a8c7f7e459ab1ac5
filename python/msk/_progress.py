"""Progress for long calls: an elapsed-time indicator on stderr while the
compiled code runs (with the GIL released) in a worker thread."""

from __future__ import annotations

import sys
import threading
from typing import Callable, TypeVar

T = TypeVar("T")

#: Seconds between updates of the indicator.
TICK = 0.1


def interactive() -> bool:
    """True in a terminal and in Jupyter (whose stderr is no terminal)."""
    if "ipykernel" in sys.modules:
        return True
    isatty = getattr(sys.stderr, "isatty", None)
    return bool(isatty and isatty())


def run(label: str, work: Callable[[], T], quiet: bool) -> T:
    """Runs ``work()``; unless ``quiet``, shows ``label`` and the elapsed
    time on stderr until it returns (tqdm renders it in both a terminal and
    a notebook)."""
    if quiet or not interactive():
        return work()
    from tqdm import tqdm

    box: dict = {}

    def target() -> None:
        try:
            box["value"] = work()
        except BaseException as e:  # re-raised in the caller's thread
            box["error"] = e

    worker = threading.Thread(target=target, daemon=True)
    bar = tqdm(total=None, desc=f"msk {label}", file=sys.stderr, leave=False,
               bar_format="{desc}: {elapsed}")
    worker.start()
    try:
        while worker.is_alive():
            worker.join(TICK)
            bar.update(0)
            bar.refresh()
    finally:
        bar.close()
    if "error" in box:
        raise box["error"]
    return box["value"]
