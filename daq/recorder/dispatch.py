"""The recorder's handling of each received message, on its writer thread: checked, judged, written.

:meth:`Dispatcher.handle` takes one :class:`daq.recorder.intake.Received` through the same steps, in order:

1. decode: a data key of the wire schema (:func:`daq.wire.parse_key`; puts on the command and liveliness keys
   are not data and are ignored), its encoding, its bytes, a non-empty ``run_id``; else *rejected*;
2. trust (live recording only): the run's session (:mod:`daq.recorder.trust`); else *held* or *foreign*;
3. validation (:func:`daq.recording.validation.invalid_reason`: finite, bounded); else *rejected*;
4. the run: a new ``run_id`` on a rig is a new run (a tunnel restart) and starts a new segment;
5. a RunInfo is written once per segment (and repeated at each rotation); any other message: a restart under
   the same run id (its sequence 0 again) starts a new segment, the time order is checked
   (:class:`daq.recording.validation.OrderValidator`), a sequence gap is logged and written as ``gap`` metadata, the
   message is written on its channel, and an event may end the run.

Rejected and foreign samples go to :class:`daq.recorder.quarantine.Quarantine`, never into a run's channels.
The dispatcher owns the open segment: rotation (new run, size or age limit), flushing, and the segment's
``recording`` and ``recording_summary`` metadata.
"""

from __future__ import annotations

import socket
import time
from typing import Any, Callable

import zenoh
from google.protobuf.message import Message

from daq import wire

from daq.wire import strict_json
from daq.recorder.files import LIBRARY, RecorderOptions, RecordingSummary, SegmentSummary, OpenSegment
from daq.recorder.intake import Received
from daq.recorder.quarantine import Quarantine
from daq.recorder.trust import TrustGate
from daq.recording.segments import segment_path
from daq.recording.sequence import SequenceTracker
from daq.recording.validation import OrderValidator, invalid_reason

__all__ = ["Dispatcher"]


def _log_time_ns(t_s: float) -> int:
    if not (t_s == t_s) or t_s < 0:  # NaN or negative: clamp, the message keeps its own time
        return 0
    return int(round(t_s * 1e9))


def _message_times(topic: str, msg: Message) -> tuple[int | None, float]:
    """(sequence, simulation time s) of a wire message; RunInfo has no sequence and time 0."""
    if topic in ("sensor", "truth"):
        return msg.sequence, msg.t0_s
    if topic in ("state", "event"):
        return msg.sequence, msg.t_s
    return None, 0.0


def _run_info_metadata(info: Message) -> dict[str, Any]:
    return {
        "rig": info.rig,
        "run_id": info.run_id,
        "node": info.node,
        "description": info.description,
        "config_toml": info.config_toml,
        "frequencies_hz": list(info.frequencies_hz),
        "n_modes": str(info.n_modes),
        "instruments": [
            {"name": i.name, "kind": i.kind, "x_m": i.x_m, "y_m": i.y_m, "unit": i.unit,
             "sample_rate_hz": i.sample_rate_hz, "description": i.description}
            for i in info.instruments
        ],
        "seed": str(info.seed),
        "fast_mode": strict_json.dumps(bool(info.fast_mode)),
        "schema_version": str(info.schema_version),
        "start_wall_time_ns": str(info.start_wall_time_ns),
        "model_summary_json": info.model_summary_json,
    }


class Dispatcher:
    """Every received message of one recording into its segment (see the module docstring).

    Parameters
    ----------
    session : zenoh.Session or None
        The recorder's session; None: offline, the caller's own data, trusted as it comes.
    options : RecorderOptions
    log : callable
        Receives one console line at a time.
    on_reply : callable
        Receives the run queryables' replies (:meth:`daq.recorder.intake.Intake.on_reply`).
    finish : callable
        Called with the end reason when every run seen has ended (``options.stop_on_run_end``).
    queue_high_watermark : callable
        The intake queue's high watermark, for the summaries.
    clock : callable
        Monotonic seconds: the recorder's clock (flushes, rotation by age, the trust gate's timers).
    """

    def __init__(self, session: zenoh.Session | None, options: RecorderOptions, log: Callable[[str], None],
                 on_reply: Callable[[zenoh.Reply], None], finish: Callable[[str], None],
                 queue_high_watermark: Callable[[], int], clock: Callable[[], float] = time.monotonic) -> None:
        self.options, self.log, self._finish, self._queue_high = options, log, finish, queue_high_watermark
        self._clock = clock
        self.trusted = session is None  # offline: write_sample() is the caller's own data
        self.gate = TrustGate(session, options, log, on_reply, clock)
        self.quarantine = Quarantine(options, log)
        self.segment: OpenSegment | None = None
        self.segments: list[SegmentSummary] = []
        self.tracker = SequenceTracker()
        self._order = OrderValidator()
        self.messages: dict[str, int] = {}
        self.late_previous_run = 0
        self._current_run: dict[str, str] = {}
        self._closed_runs: dict[str, set[str]] = {}
        self._ended_runs: set[tuple[str, str]] = set()
        self._run_info: dict[str, tuple[bytes, str, int, Message]] = {}  # rig -> (bytes, encoding, pub ns, msg)
        self.last_flush = 0.0

    # ---------------------------------------------------------------- one message
    def handle(self, item: Received) -> None:
        """Take one received sample or liveliness change through the steps of the module docstring."""
        if item.kind != "sample":
            self._liveliness(item)
            return
        decoded = self._decode(item)
        if decoded is None:
            return
        parsed, msg = decoded
        bound_now = False
        if not self.trusted:
            admitted = self._admit(item, parsed, msg)
            if admitted is None:
                return
            bound_now = admitted
        why = invalid_reason(parsed.topic, msg)
        if why is not None:
            self._reject(item, why)
            return
        self._follow_run(item, parsed, msg.run_id)
        if parsed.topic == "run":
            self._record_run_info(item, parsed.rig, msg)
            if bound_now:
                self._judge_again(self.gate.release(parsed.rig))
            return
        self._record_data(item, parsed, msg)

    def _liveliness(self, item: Received) -> None:
        node = item.key.rsplit("/", 1)[-1]
        self.log(f"daq: node {node} {'is alive' if item.kind == 'alive' else 'is gone'} ({item.key})")
        if self.segment is not None:
            self.segment.metadata(f"node_{item.kind}", {"key_expr": item.key, "wall_time_ns": str(item.receive_time_ns)})
        if item.kind == "gone":
            self.gate.token_dropped(self.quarantine.rig_of(item.key), node)

    def _decode(self, item: Received) -> tuple[wire.ParsedKey, Message] | None:
        """The sample's key and message, or None (rejected, or not data)."""
        try:
            parsed = wire.parse_key(item.key)
        except wire.WireError as exc:
            if item.key.split("/")[2:3] not in (["cmd"], ["alive"]):  # a put on the command or liveliness key
                self._reject(item, str(exc))  # is not data: nothing to record
            return None
        cls = parsed.message_class
        if item.encoding != wire.encoding_for(cls):
            self._reject(item, f"encoding {item.encoding!r}, expected {wire.encoding_for(cls)!r}")
            return None
        try:
            msg = wire.decode(cls, item.payload)
        except wire.WireError as exc:
            self._reject(item, str(exc))
            return None
        if not msg.run_id:
            self._reject(item, "empty run_id")
            return None
        return parsed, msg

    def _admit(self, item: Received, parsed: wire.ParsedKey, msg: Message) -> bool | None:
        """Whether the sample is the bound run's (True: it bound the rig just now), or None: held or foreign."""
        if item.source_problem:
            self._foreign(item, item.source_problem)
            return None
        self._judge_again(self.gate.confirm_gone(self._clock()))
        verdict = self.gate.judge(parsed.rig, item, msg.run_id, msg.node if parsed.topic == "run" else None)
        if verdict.kind == "pending":
            overflow = self.gate.hold(parsed.rig, item)
            if overflow is not None:
                self._foreign(item, overflow)
            return None
        if verdict.kind == "foreign":
            self._foreign(item, verdict.reason)
            return None
        return verdict.bound

    def _judge_again(self, items: list[Received]) -> None:
        for held in items:
            self.handle(held)

    def _follow_run(self, item: Received, parsed: wire.ParsedKey, run_id: str) -> None:
        """A new ``run_id`` on a rig is a new run (a tunnel restart): a new segment."""
        rig = parsed.rig
        current = self._current_run.get(rig)
        if current is None:
            self._current_run[rig] = run_id
            self.log(f"daq: run {run_id} of rig {rig}")
            if not self.trusted and parsed.topic == "run" and not item.via_reply:
                self.tracker.expect_from_start(run_id)  # published at its start: the recorder was listening
        elif run_id != current:
            if run_id in self._closed_runs.get(rig, set()):
                self.late_previous_run += 1
                return
            self.log(f"daq: rig {rig}: new run {run_id} (previous run {current}) -> new segment")
            self._closed_runs.setdefault(rig, set()).add(current)
            self._current_run[rig] = run_id
            self._run_info.pop(rig, None)
            if not self.trusted:
                self.tracker.expect_from_start(run_id)  # began while the recorder listened
            self._rotate(f"new run {run_id} on rig {rig}")

    def _record_run_info(self, item: Received, rig: str, msg: Message) -> None:
        seg = self.segment
        assert seg is not None
        if (rig, msg.run_id) in seg.run_infos_written:  # the same RunInfo from the queryable and the publication
            return
        if msg.run_id == self._current_run.get(rig):
            self._run_info[rig] = (item.payload, item.encoding, item.publish_ns, msg)
        self._write_run_info(seg, item.key, item.payload, item.encoding, item.publish_ns, msg)

    def _record_data(self, item: Received, parsed: wire.ParsedKey, msg: Message) -> None:
        """A sensor block, truth block, tunnel state or event on its channel (after the order and gap checks)."""
        rig, run_id = parsed.rig, msg.run_id
        if not self.trusted and self._run_info.get(rig, (b"", "", 0, None))[3] is None:
            self.gate.request_run_info(rig)  # its RunInfo was not received (published before the recorder matched)
        sequence, t_s = _message_times(parsed.topic, msg)
        expected = self.tracker.next_expected.get((item.key, run_id))
        if sequence == 0 and expected is not None and expected > 0:
            # the same run_id counting from 0 again: a node restarted with a fixed --run-id
            self.log(f"daq: WARNING rig {rig}: run {run_id} restarted (sequence 0 again on {item.key}) "
                     f"-> new segment")
            self.tracker.forget_run(run_id)
            self._order.forget_run(run_id)
            self._rotate(f"restart of run {run_id} on rig {rig}")
            self.segment.metadata("run_restart", {"rig": rig, "run_id": run_id, "topic": item.key})
        why = self._order.check(item.key, parsed.topic, msg)
        if why is not None:
            self._reject(item, why)
            return
        seg = self.segment
        gap = self.tracker.observe(item.key, run_id, int(sequence), float(t_s))
        if gap is not None:
            self.log(f"daq: GAP on {gap.topic} run {gap.run_id}: {gap.missing} message(s) missing "
                     f"(sequence {gap.expected_sequence}..{gap.received_sequence - 1}, t = {gap.t_s:.3f} s)")
            seg.metadata("gap", {k: str(v) for k, v in gap.as_dict().items()})
        cid = seg.channel(item.key, parsed.message_class, item.encoding)
        seg.write(cid, item.key, _log_time_ns(float(t_s)), item.publish_ns, int(sequence), item.payload)
        self.messages[item.key] = self.messages.get(item.key, 0) + 1
        if run_id not in seg.summary.runs:
            seg.summary.runs.append(run_id)
        if parsed.topic == "event":
            self._handle_event(seg, rig, msg)

    def _write_run_info(self, seg: OpenSegment, key: str, payload: bytes, encoding: str, publish_ns: int,
                        msg: Message) -> None:
        cid = seg.channel(key, wire.RunInfo, encoding)
        seg.write(cid, key, 0, publish_ns, 0, payload)
        self.messages[key] = self.messages.get(key, 0) + 1
        seg.run_infos_written.add((msg.rig or wire.parse_key(key).rig, msg.run_id))
        if msg.run_id not in seg.summary.runs:
            seg.summary.runs.append(msg.run_id)
        seg.metadata("run", _run_info_metadata(msg))
        if msg.config_toml:
            seg.writer.add_attachment(create_time=time.time_ns(), log_time=0,
                                      name=f"{wire.parse_key(key).rig}/{msg.run_id}/config.toml",
                                      media_type="application/toml", data=msg.config_toml.encode("utf-8"))
        self.log(f"daq: run info of {msg.run_id}: node {msg.node!r}, {msg.n_modes} modes")

    def _handle_event(self, seg: OpenSegment, rig: str, msg: Message) -> None:
        kind = wire.EventKind.name(msg.kind)
        if kind in ("calibration", "alarm", "run_start", "run_end"):
            seg.metadata(kind, {"rig": rig, "run_id": msg.run_id, "t_s": repr(msg.t_s), "sequence": str(msg.sequence),
                                "text": msg.text, "payload_json": msg.payload_json})
        if kind == "alarm":
            self.log(f"daq: ALARM from rig {rig} at t = {msg.t_s:.3f} s: {msg.text}")
        if kind == "run_end":
            self.log(f"daq: run {msg.run_id} of rig {rig} ended at t = {msg.t_s:.3f} s")
            self._end_run(rig, msg.run_id, "")

    def _end_run(self, rig: str, run_id: str, timed_out: str) -> None:
        """``run_id`` of ``rig`` has ended (its run_end, or ``timed_out``: why it counts as ended without one)."""
        self._ended_runs.add((rig, run_id))
        if timed_out and self.segment is not None:
            self.log(f"daq: WARNING run {run_id} of rig {rig} ends here: {timed_out}")
            self.segment.metadata("run_timeout", {"rig": rig, "run_id": run_id, "reason": timed_out,
                                                  "node_timeout_s": repr(self.options.node_timeout_s)})
        if self.options.stop_on_run_end and all(
            (r, run) in self._ended_runs for r, run in self._current_run.items()
        ):
            self._finish(f"run ended ({timed_out})" if timed_out else "run ended")

    def _reject(self, item: Received, why: str) -> None:
        self.quarantine.reject(self.segment, item, why)

    def _foreign(self, item: Received, why: str) -> None:
        self.quarantine.foreign_sample(self.segment, item, why)

    # ---------------------------------------------------------------- timers (writer thread)
    def tick(self) -> None:
        """Pending data that no node claimed, nodes gone, runs that timed out."""
        now = self._clock()
        for item, why in self.gate.expired(now):
            self._foreign(item, why)
        self._judge_again(self.gate.confirm_gone(now))
        for rig, b in self.gate.gone_too_long(now):
            if (rig, b.run_id) not in self._ended_runs and self._current_run.get(rig) == b.run_id:
                self._end_run(rig, b.run_id, f"node {b.node!r} gone without run_end for "
                                             f"{self.options.node_timeout_s:g} s")

    def maybe_flush(self) -> None:
        """Write the chunk in progress once ``flush_interval_s`` has passed since the last flush."""
        now = self._clock()
        if now - self.last_flush >= self.options.flush_interval_s:
            if self.segment is not None and self.segment.unflushed:
                self.segment.flush()
            self.last_flush = now

    def maybe_rotate_by_limits(self) -> None:
        """Start a new segment when the current one exceeds the size or age limit."""
        seg = self.segment
        if seg is None or not seg.summary.messages:
            return
        o = self.options
        if o.rotate_size_bytes is not None and seg.size_bytes() >= o.rotate_size_bytes:
            self._rotate(f"size limit {o.rotate_size_bytes} bytes")
        elif o.rotate_duration_s is not None and self._clock() - seg.opened_monotonic >= o.rotate_duration_s:
            self._rotate(f"duration limit {o.rotate_duration_s} s")

    # ---------------------------------------------------------------- segments
    def open_first(self) -> None:
        """Open the first segment (the flush clock starts now)."""
        self.segment = self._open_segment(0)
        self.last_flush = self._clock()

    def close(self, reason: str) -> None:
        """Record apart what no node claimed, then finalise the open segment."""
        for item, why in self.gate.unclaimed():  # held data no node claimed: recorded apart, not dropped
            self._foreign(item, why)
        self._close_segment(reason)

    def summary(self, end_reason: str) -> RecordingSummary:
        """The recording so far, over its closed segments."""
        first: dict[str, dict[str, int]] = {}
        for (topic, run_id), seq in self.tracker.first_sequence.items():
            first.setdefault(run_id, {})[topic] = seq
        return RecordingSummary(
            segments=list(self.segments), messages=dict(self.messages), gaps=list(self.tracker.gaps),
            first_sequence=first, out_of_order=self.tracker.out_of_order, rejected=dict(self.quarantine.rejected),
            late_previous_run=self.late_previous_run, queue_high_watermark=self._queue_high(),
            end_reason=end_reason, foreign=dict(self.quarantine.foreign),
        )

    def _open_segment(self, index: int) -> OpenSegment:
        seg = OpenSegment(segment_path(self.options.out, index), index, self.options)
        seg.opened_monotonic = self._clock()  # the rotation clock is the recorder's
        seg.metadata("recording", {
            "recorder": LIBRARY,
            "schema_version": str(wire.SCHEMA_VERSION),
            "rig": self.options.rig or "*",
            "segment_index": str(index),
            "first_segment": str(self.options.out),
            "host": socket.gethostname(),
            "start_wall_time_ns": str(time.time_ns()),
            "flush_interval_s": repr(self.options.flush_interval_s),
        })
        return seg

    def _close_segment(self, reason: str) -> None:
        seg = self.segment
        assert seg is not None
        s = self.summary(reason)
        seg.metadata("recording_summary", {
            "end_reason": reason,
            "messages": seg.summary.messages,
            "runs": seg.summary.runs,
            "gaps": [g.as_dict() for g in s.gaps],
            "first_sequence": s.first_sequence,
            "out_of_order": str(s.out_of_order),
            "rejected": s.rejected,
            "foreign": s.foreign,
            "late_previous_run": str(s.late_previous_run),
            "queue_high_watermark": str(s.queue_high_watermark),
        })
        self.segments.append(seg.close(reason))
        self.segment = None
        n = sum(seg.summary.messages.values())
        self.log(f"daq: closed {seg.path} ({n} messages, {seg.summary.bytes} bytes): {reason}")

    def _rotate(self, reason: str) -> None:
        seg = self.segment
        assert seg is not None
        index = seg.index + 1
        self._close_segment(f"rotated: {reason}")
        self.segment = self._open_segment(index)
        self.last_flush = self._clock()
        # each segment is self-contained: repeat the RunInfo of the current runs
        for rig, (payload, encoding, publish_ns, msg) in self._run_info.items():
            if msg.run_id == self._current_run.get(rig):
                self._write_run_info(self.segment, wire.run_key(rig), payload, encoding, publish_ns, msg)
