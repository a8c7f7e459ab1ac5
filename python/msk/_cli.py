"""The ``msk`` command of the wheel: the same program as the Rust binary."""

from __future__ import annotations

import os
import signal
import sys


def main() -> None:
    from . import _msk

    # Ctrl-C stops the program as it stops the Rust binary.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    # `msk demo` runs its FMU in fmpy with this interpreter when it has fmpy.
    os.environ.setdefault("MSK_PYTHON", sys.executable)
    sys.exit(_msk.main(["msk", *sys.argv[1:]]))
