"""A fleet's progress: one status line that updates in place on a terminal, plain lines otherwise; and the
estimate of the time left.

:class:`ProgressLine` writes to one text stream (the fleet command's stderr). On a terminal
(``stream.isatty()``) :meth:`~ProgressLine.update` rewrites the same line (``\\r``, then the line padded over
the previous one) and :meth:`~ProgressLine.message` first moves past it, so that the fleet's other messages
stay readable above the status; :meth:`~ProgressLine.close` ends the line. Elsewhere (a log file, a pipe, CI)
an update is a plain line, written when what it says changes and at most every ``min_interval_s`` -- at once
when a member finishes or fails (``urgent``) -- so that a log holds a line per event, not one per look.
"""

from __future__ import annotations

import math
import time
from typing import TextIO

__all__ = ["ProgressLine", "time_left_s", "format_duration"]


def time_left_s(mean_member_s: float | None, running_elapsed_s: list[float], queued: int, slots: int) -> float:
    """Estimated wall time until every member is done, s.

    Parameters
    ----------
    mean_member_s : float or None
        Mean wall time of the members completed so far, s; None (none yet): the estimate is unknown.
    running_elapsed_s : list of float
        For each running member, the wall time since it started, s.
    queued : int
        Members waiting for a worker.
    slots : int
        Worker threads of the cluster (>= 1).

    Returns
    -------
    float
        ``(sum over running of max(mean - elapsed, 0) + queued * mean) / slots``, s; NaN when unknown, 0 when
        nothing is left.
    """
    if not running_elapsed_s and queued == 0:
        return 0.0
    if mean_member_s is None or not math.isfinite(mean_member_s):
        return math.nan
    work = sum(max(mean_member_s - e, 0.0) for e in running_elapsed_s) + queued * mean_member_s
    return work / max(1, slots)


def format_duration(s: float) -> str:
    """``"4 min 05 s"``, ``"12 s"``, or ``"?"`` for an unknown (NaN, inf) duration."""
    if not math.isfinite(s):
        return "?"
    s = max(0.0, s)
    return f"{s // 60:.0f} min {s % 60:02.0f} s" if s >= 60 else f"{s:.0f} s"


class ProgressLine:
    """One status line on ``stream`` (see the module docstring).

    Parameters
    ----------
    stream : text stream
        Where to write (``sys.stderr``).
    min_interval_s : float
        Off a terminal: the least time between two plain status lines that are not urgent, s.
    """

    def __init__(self, stream: TextIO, min_interval_s: float = 5.0) -> None:
        self.stream = stream
        self.min_interval_s = float(min_interval_s)
        try:
            self.tty = bool(stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self._shown = ""  # the status line on the terminal now ("" when none)
        self._last = ""
        self._last_t = -math.inf

    def update(self, text: str, urgent: bool = False) -> None:
        """Show ``text`` as the status (on a terminal in place; elsewhere as a line, see the class)."""
        if self.tty:
            if text != self._shown:
                pad = " " * max(0, len(self._shown) - len(text))
                self.stream.write("\r" + text + pad)
                self.stream.flush()
                self._shown = text
            return
        now = time.monotonic()
        if text != self._last and (urgent or now - self._last_t >= self.min_interval_s):
            self.stream.write(text + "\n")
            self.stream.flush()
            self._last, self._last_t = text, now

    def message(self, text: str) -> None:
        """A line of its own above the status (which the next :meth:`update` draws again)."""
        if self.tty and self._shown:
            self.stream.write("\r" + " " * len(self._shown) + "\r")
            self._shown = ""
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the status line on a terminal (the last status stays on screen)."""
        if self.tty and self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = ""
