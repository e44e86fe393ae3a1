"""The recorder's binding of runs to sessions: data held until its rig is bound, nodes gone, runs timed out.

:class:`daq.recorder.source_binding.SourceBinder` judges each sample (bound, pending or foreign). Around it, the
recorder needs a few timers and a waiting room, held here by :class:`TrustGate`:

- data of a rig that no node has bound yet is *held* (at most :data:`PENDING_MAX` messages) while the rig's
  run queryable is asked for its RunInfo (at most once a second); held data that no node claims within
  ``pending_timeout_s`` becomes foreign;
- a bound node whose liveliness token was dropped has *gone* once its session is no longer connected; its
  rig's held data is then judged again (a restarted node's RunInfo among it re-binds the rig);
- a run whose node has been gone for ``node_timeout_s`` without its ``run_end`` counts as ended (a crash).

The gate only decides; the dispatcher (:mod:`daq.recorder.dispatch`) records what it releases or refuses.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import zenoh

from daq import wire
from daq.recorder.files import RecorderOptions
from daq.recorder.intake import Received
from daq.recorder.source_binding import Binding, SourceBinder, Verdict

__all__ = ["PENDING_MAX", "TrustGate"]

PENDING_MAX = 20000
"""Most messages held for a rig that no node has bound yet."""


class TrustGate:
    """The bindings of one recording, the data held for unbound rigs and the timers around them.

    Parameters
    ----------
    session : zenoh.Session or None
        Where the run queryables are asked (None: offline, nothing is asked).
    options : RecorderOptions
        ``pending_timeout_s`` and ``node_timeout_s``.
    log : callable
        Receives one console line at a time.
    on_reply : callable
        Receives the run queryables' replies (:meth:`daq.recorder.intake.Intake.on_reply`).
    clock : callable
        Monotonic seconds (the recorder's clock).
    """

    def __init__(self, session: zenoh.Session | None, options: RecorderOptions, log: Callable[[str], None],
                 on_reply: Callable[[zenoh.Reply], None], clock: Callable[[], float] = time.monotonic) -> None:
        self.session, self.options, self.log, self.on_reply = session, options, log, on_reply
        self._clock = clock
        self.binder = SourceBinder()
        self.pending: dict[str, list[tuple[float, Received]]] = {}
        self._last_run_query: dict[str, float] = {}

    def judge(self, rig: str, item: Received, run_id: str, run_info_node: str | None) -> Verdict:
        """Whether ``item`` (of ``run_id`` on ``rig``) is the bound run's, pending or foreign."""
        return self.binder.judge(rig, item.source, run_id, run_info_node)

    def request_run_info(self, rig: str) -> None:
        """Ask the run queryable of ``rig`` for its RunInfo (at most once a second)."""
        if self.session is None:
            return
        now = self._clock()
        if now - self._last_run_query.get(rig, -1e9) < 1.0:
            return
        self._last_run_query[rig] = now
        try:
            self.session.get(wire.run_key(rig), self.on_reply, timeout=5.0)
        except Exception as exc:  # a closed session while stopping
            self.log(f"daq: cannot ask vwt/{rig}/run for its RunInfo: {exc}")

    def hold(self, rig: str, item: Received) -> str | None:
        """Hold ``item`` until ``rig`` is bound and ask for its RunInfo; returns why it is foreign instead when
        the waiting room is full, else None."""
        held = self.pending.setdefault(rig, [])
        if len(held) >= PENDING_MAX:
            return f"more than {PENDING_MAX} messages before any node bound rig {rig}"
        held.append((self._clock(), item))
        self.request_run_info(rig)
        return None

    def release(self, rig: str) -> list[Received]:
        """What was held for ``rig`` (now bound, or its node gone), to be judged again, oldest first."""
        return [item for _t, item in self.pending.pop(rig, [])]

    def token_dropped(self, rig: str, node: str) -> None:
        """The liveliness token of ``node`` on ``rig`` was dropped."""
        self.binder.token_dropped(rig, node)

    def confirm_gone(self, now: float) -> list[Received]:
        """Bound nodes whose token was dropped: gone once their session is disconnected. Returns the held data
        of their rigs, to be judged again (a restarted node's RunInfo among it re-binds the rig)."""
        if not any(b.token_gone and b.gone_since is None for b in self.binder.bindings.values()):
            return []
        released: list[Received] = []
        for rig, b in self.binder.confirm_gone(self._connected_zids(), now):
            self.log(f"daq: node {b.node!r} of rig {rig} (session {b.zid}) has gone; run {b.run_id} ends in "
                     f"{self.options.node_timeout_s:g} s unless a node resumes it")
            released += self.release(rig)
        return released

    def expired(self, now: float) -> list[tuple[Received, str]]:
        """Held data that no node claimed within ``pending_timeout_s``, with why it is foreign; removed."""
        out: list[tuple[Received, str]] = []
        for rig in list(self.pending):
            held = self.pending[rig]
            while held and now - held[0][0] >= self.options.pending_timeout_s:
                _t, item = held.pop(0)
                out.append((item, f"no node bound rig {rig} (no RunInfo published or served within "
                                  f"{self.options.pending_timeout_s:g} s)"))
            if not held:
                del self.pending[rig]
        return out

    def unclaimed(self) -> list[tuple[Received, str]]:
        """Everything still held when the recording stops, with why it is foreign; removed."""
        out: list[tuple[Received, str]] = []
        for rig in list(self.pending):
            out += [(item, f"no node bound rig {rig} before the recording stopped") for item in self.release(rig)]
        return out

    def gone_too_long(self, now: float) -> list[tuple[str, Binding]]:
        """(rig, binding) of every node gone for at least ``node_timeout_s``."""
        return [(rig, b) for rig, b in self.binder.bindings.items()
                if b.gone_since is not None and now - b.gone_since >= self.options.node_timeout_s]

    def _connected_zids(self) -> set[str] | None:
        if self.session is None:
            return None
        try:
            info: Any = self.session.info
            return {str(z) for z in info.peers_zid()} | {str(z) for z in info.routers_zid()}
        except Exception:
            return None
