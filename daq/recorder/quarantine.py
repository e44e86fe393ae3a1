"""Samples kept apart from a run's channels: foreign and rejected ones, counted and recorded within a quota.

A sample from a session other than the run's node is *foreign* (:mod:`daq.recorder.source_binding`); one that fails
the checks (:mod:`daq.recording.validation`, or does not decode) is *rejected*. Either is counted per key expression,
warned about once per key, and written as a :data:`daq.wire.Quarantined` message on ``vwt/<rig>/foreign`` or
``vwt/<rig>/rejected`` (never into the run's channels) as long as the recording's byte quota
(:attr:`daq.recorder.files.RecorderOptions.quarantine_max_bytes`) lasts; past it they are only counted.
"""

from __future__ import annotations

from typing import Callable

from daq import wire
from daq.recorder.files import RecorderOptions, OpenSegment
from daq.recorder.intake import Received

__all__ = ["QUARANTINE_PAYLOAD_BYTES", "Quarantine"]

QUARANTINE_PAYLOAD_BYTES = 64 * 1024
"""Longest payload prefix kept of one foreign or rejected sample, bytes."""


class Quarantine:
    """Counts and records the foreign and rejected samples of one recording.

    Parameters
    ----------
    options : RecorderOptions
        The quota (``quarantine_max_bytes``) and the recorded rig (the rig of a key that names none).
    log : callable
        Receives one console line at a time.
    """

    def __init__(self, options: RecorderOptions, log: Callable[[str], None]) -> None:
        self.options, self.log = options, log
        self.rejected: dict[str, int] = {}
        self.foreign: dict[str, int] = {}
        self._bytes = 0
        self._full_logged = False

    def reject(self, seg: OpenSegment | None, item: Received, why: str) -> None:
        """``item`` failed validation: counted, and recorded on ``vwt/<rig>/rejected``."""
        self._keep(seg, item, "rejected", why, self.rejected,
                   f"rejected a message on {item.key}: {why} (further ones are counted)")

    def foreign_sample(self, seg: OpenSegment | None, item: Received, why: str) -> None:
        """``item`` is not from the run's node: counted, and recorded on ``vwt/<rig>/foreign``."""
        self._keep(seg, item, "foreign", why, self.foreign,
                   f"foreign message on {item.key}: {why}; recorded apart (further ones are counted)")

    def _keep(self, seg: OpenSegment | None, item: Received, kind: str, why: str, counts: dict[str, int],
              warning: str) -> None:
        """Count ``item`` in ``counts`` (warning at the first of its key) and record it on vwt/<rig>/<kind>."""
        if item.key not in counts:
            self.log(f"daq: WARNING {warning}")
        counts[item.key] = counts.get(item.key, 0) + 1
        self._record(seg, item, kind, why)

    def rig_of(self, key: str) -> str:
        """The rig a key expression names (``vwt/<rig>/...``); else the recorded rig, or ``_`` for every rig."""
        parts = key.split("/")
        if len(parts) > 1 and parts[0] == wire.KEY_ROOT:
            try:
                return wire.validate_name(parts[1])
            except wire.WireError:
                pass
        return self.options.rig or "_"

    def _record(self, seg: OpenSegment | None, item: Received, kind: str, why: str) -> None:
        """Record a foreign or rejected sample on vwt/<rig>/<kind> (within the quarantine byte quota)."""
        if seg is None:
            return
        kept = item.payload[:QUARANTINE_PAYLOAD_BYTES]
        if self._bytes + len(kept) > self.options.quarantine_max_bytes:
            if not self._full_logged:
                self._full_logged = True
                self.log(f"daq: WARNING {self.options.quarantine_max_bytes} bytes of foreign/rejected data recorded: "
                         f"further ones are only counted")
            return
        self._bytes += len(kept)
        rig = self.rig_of(item.key)
        key = wire.foreign_key(rig) if kind == "foreign" else wire.rejected_key(rig)
        msg = wire.Quarantined(key_expr=item.key[:1024], encoding=item.encoding[:1024], payload=kept,
                               payload_size=len(item.payload), source_zid=item.source or "", reason=why[:1024],
                               receive_wall_time_ns=item.receive_time_ns)
        cid = seg.quarantine_channel(key, rig, kind)
        seg.write(cid, key, 0, item.publish_ns, 0, msg.SerializeToString())
