"""A text stream that says it is a terminal (``isatty()`` True), keeping every character written to it."""

from __future__ import annotations

import io

__all__ = ["Terminal"]


class Terminal(io.StringIO):
    """What a terminal would have received, ``\\r`` included (``getvalue()``)."""

    def isatty(self) -> bool:
        return True
