"""The exception every msk failure raises."""

from __future__ import annotations

from typing import Optional


class MskError(Exception):
    """An msk error: bad model text, unknown names, unit errors, bad data.

    ``str(err)`` is the rendered diagnostic exactly as the ``msk`` command
    prints it: a ``error: FILE:LINE:COLUMN: message`` headline, then the
    source line with a caret under the offending text and a hint.

    Attributes:
        diagnostic: the rendered diagnostic (same as ``str(err)``).
        location: ``"FILE:LINE:COLUMN"`` of the first error in a model file,
            or None when the error is not about a place in a ``.msk`` file
            (a CSV error names its file and row in the message instead).
    """

    def __init__(self, diagnostic: str, location: Optional[str] = None):
        super().__init__(diagnostic)
        self.diagnostic = diagnostic
        self.location = location
