"""What the recorder receives: each Zenoh sample or liveliness change, copied off Zenoh's threads into one queue.

The Zenoh callbacks run concurrently on Zenoh's threads; they only copy a sample's key, exact payload bytes,
encoding, timestamp and publishing session (:func:`daq.recorder.source_binding.sample_source`) into a :class:`Received`
and put it on a bounded queue, which the recorder's single writer thread empties. A full queue blocks the
callback (back-pressure, never a silent drop); the node publishes with ``CongestionControl.DROP``, so a recorder
that falls far behind loses messages itself (sequence gaps) and never slows the rig.
"""

from __future__ import annotations

import queue
import time
from typing import Any, NamedTuple

import zenoh

from daq.wire.session import timestamp_ns
from daq.recorder.source_binding import sample_source

__all__ = ["Received", "Intake"]


class Received(NamedTuple):
    """One thing received: a data sample (``kind`` "sample") or a liveliness token's change ("alive", "gone")."""

    kind: str  # "sample", "alive", "gone"
    key: str
    payload: bytes
    encoding: str
    publish_time_ns: int | None
    receive_time_ns: int
    source: str | None = None  # publishing session id (daq.recorder.source_binding.sample_source)
    source_problem: str = ""  # non-empty: the sample's source ids disagree
    via_reply: bool = False  # a reply of the run queryable

    @property
    def publish_ns(self) -> int:
        """The Zenoh publication time, ns since the epoch; the receive time when the sample carried none."""
        return self.publish_time_ns if self.publish_time_ns is not None else self.receive_time_ns


class Intake:
    """The bounded queue between Zenoh's callbacks (any thread) and the writer thread.

    Parameters
    ----------
    capacity : int
        Bound of the queue, items; a callback that finds it full waits.

    ``None`` on the queue (:meth:`close`) tells the writer thread to end. After :meth:`refuse`, callbacks drop
    what they receive (the recorder has stopped and no writer reads any more).
    """

    def __init__(self, capacity: int) -> None:
        self.queue: queue.Queue[Received | None] = queue.Queue(maxsize=capacity)
        self.high_watermark = 0
        self._refusing = False

    def put(self, item: Received) -> None:
        """Queue one item (blocks while the queue is full); dropped once :meth:`refuse` was called."""
        if self._refusing:
            return
        self.queue.put(item)  # blocks when full: back-pressure, never a silent drop
        size = self.queue.qsize()
        if size > self.high_watermark:
            self.high_watermark = size

    def refuse(self) -> None:
        """From now on, drop what the callbacks receive."""
        self._refusing = True

    def close(self) -> None:
        """Tell the writer thread to end once it has written what is queued."""
        self.queue.put(None)

    # ---------------------------------------------------------------- zenoh callbacks (any thread)
    def on_sample(self, sample: zenoh.Sample) -> None:
        """Subscriber callback: a put on a data key (deletes are not data)."""
        if sample.kind == zenoh.SampleKind.PUT:
            self._on_put(sample, None)

    def on_reply(self, reply: zenoh.Reply) -> None:
        """Query callback: the run queryable's reply (the current RunInfo)."""
        sample = reply.ok
        if sample is not None and sample.kind == zenoh.SampleKind.PUT:
            self._on_put(sample, reply.replier_id)

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        """Liveliness subscriber callback: a node's token appeared or was dropped."""
        kind = "alive" if sample.kind == zenoh.SampleKind.PUT else "gone"
        self.put(Received(kind, str(sample.key_expr), b"", "", None, time.time_ns()))

    def _on_put(self, sample: zenoh.Sample, replier_id: Any) -> None:
        source, problem = sample_source(sample.timestamp, sample.source_info, replier_id)
        self.put(Received("sample", str(sample.key_expr), sample.payload.to_bytes(), str(sample.encoding),
                          timestamp_ns(sample.timestamp), time.time_ns(), source, problem, replier_id is not None))
