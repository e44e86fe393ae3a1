"""The fleet client's heartbeat, and a member's watch on it: a member ends itself once its fleet is gone.

Dask cannot stop a running task, and when the ``tunnel-sim fleet`` client dies (SIGKILL, a lost machine) while it
submits to an external scheduler, the scheduler merely *releases* its tasks: a running member would fly on to the
end of its campaign with nobody to read the result. So the client keeps a heartbeat:
:class:`Heartbeat` sets a :class:`distributed.Variable` named after the fleet run to a counter that rises every
``period_s``; every member's :class:`HeartbeatWatch` reads it (and the fleet's cancel
:class:`distributed.Event`) from a thread of its own, and the member ends its whole process group when the
counter has not been seen to change for ``timeout_s`` of the member's own clock (the two machines' clocks are
never compared), or when the event is set. An unreadable variable (the scheduler is gone too) counts as not
changing. The reads run on their own thread because a call to a scheduler that has vanished may block for the
connection timeout; the member's loop only compares the watch's clock readings.

Both halves use the public API of ``distributed`` (``Variable.set``/``get(timeout=)``, ``Event.is_set``).
"""

from __future__ import annotations

import threading
import time
from typing import Any

__all__ = ["Heartbeat", "HeartbeatWatch", "PERIOD_S", "TIMEOUT_S", "worker_client_or_none"]

PERIOD_S = 1.0
"""How often the client raises its heartbeat, and how often a member reads it, s."""

TIMEOUT_S = 6.0
"""A member ends itself when its client's heartbeat has not changed for this long, s."""


def worker_client_or_none() -> Any:
    """The client of the Dask worker running this task (on the task's thread), or None outside a worker."""
    try:
        from distributed import get_client, get_worker

        get_worker()
        return get_client()
    except Exception:
        return None


class Heartbeat:
    """The client half: a daemon thread that raises ``Variable(name)`` every ``period_s`` until :meth:`stop`.

    Parameters
    ----------
    client : distributed.Client
    name : str
        The variable's name (one per fleet run).
    period_s : float
        Interval between beats, s.
    """

    def __init__(self, client: Any, name: str, period_s: float = PERIOD_S) -> None:
        from distributed import Variable

        self.name = name
        self.period_s = float(period_s)
        self._variable = Variable(name, client=client)
        self._stop = threading.Event()
        self._count = 0
        self._beat()  # set before any member can look for it
        self._thread = threading.Thread(target=self._run, name=f"fleet-heartbeat-{name}", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        self._count += 1
        try:
            self._variable.set(self._count, timeout=max(1.0, self.period_s))
        except Exception:  # the scheduler is unreachable for now: the members will see a stale beat
            pass

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self._beat()

    def stop(self) -> None:
        """Stop beating and delete the variable (the members are over by then)."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        try:
            self._variable.delete()
        except Exception:
            pass


class HeartbeatWatch:
    """The member half: a daemon thread reading the client's heartbeat and the fleet's cancel event.

    Parameters
    ----------
    client : distributed.Client or None
        The worker's client (:func:`worker_client_or_none`, taken on the task's own thread: a new thread does
        not see the task's worker); None: nothing is watched.
    heartbeat : str or None
        Name of the client's heartbeat variable; None: no heartbeat is watched (a member run outside a fleet).
    cancel_event : str or None
        Name of the fleet's cancel event, or None.
    period_s, timeout_s : float
        How often to read, s; how long a heartbeat may stay unchanged before the member is orphaned, s.
    """

    def __init__(self, client: Any, heartbeat: str | None, cancel_event: str | None, period_s: float = PERIOD_S,
                 timeout_s: float = TIMEOUT_S) -> None:
        if client is None:
            heartbeat = cancel_event = None
        self.client, self.heartbeat, self.cancel_event = client, heartbeat, cancel_event
        self.period_s, self.timeout_s = float(period_s), float(timeout_s)
        self._last_value: Any = None
        self._last_change = time.monotonic()
        self._cancelled = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if heartbeat or cancel_event:
            self._thread = threading.Thread(target=self._run, name="fleet-member-watch", daemon=True)
            self._thread.start()

    def _read(self) -> None:
        from distributed import Event, Variable

        if self.cancel_event:
            try:
                if Event(self.cancel_event, client=self.client).is_set():
                    self._cancelled = True
            except Exception:  # no scheduler, or not on a worker: nobody asks us to stop this way
                pass
        if self.heartbeat:
            try:
                value = Variable(self.heartbeat, client=self.client).get(timeout=max(1.0, self.period_s))
            except Exception:  # unreadable: the beat does not change
                return
            if value != self._last_value:
                self._last_value, self._last_change = value, time.monotonic()

    def _run(self) -> None:
        while not self._stop.is_set():
            self._read()
            self._stop.wait(self.period_s)

    def cancelled(self) -> bool:
        """The fleet's cancel event was seen set."""
        return self._cancelled

    def orphaned(self) -> bool:
        """The client's heartbeat has not been seen to change for ``timeout_s``."""
        return bool(self.heartbeat) and time.monotonic() - self._last_change > self.timeout_s

    def stop(self) -> None:
        self._stop.set()
