"""The recorder: a tunnel node's Zenoh channels -> an indexed, chunked, zstd-compressed MCAP file.

Data path: Zenoh callbacks (concurrent) copy each sample's key, exact payload bytes, encoding and
timestamp into a bounded queue (a full queue blocks the callback; the node publishes its data with
``CongestionControl.DROP`` and a deep queue, :data:`daq.wire.session.PUBLISHING_QUEUE`, so a recorder that falls
far behind loses messages itself, flagged as sequence gaps, and never slows the rig); ONE writer thread owns
the MCAP writer and does everything else:

- one MCAP channel per key expression (topic = the key, e.g. ``vwt/default/sensor/strain``), one schema per
  message type (encoding ``protobuf``, data = :data:`daq.wire.FILE_DESCRIPTOR_SET`);
- message log time = the block's simulation time (``t0_s`` or ``t_s``) in ns; publish time = the Zenoh
  timestamp in ns since the Unix epoch (the receive time when the sample carries none); MCAP sequence =
  the wire sequence (mod 2**32);
- gap detection from the wire sequence numbers, per key expression and run: reported on the console
  and written at once as a ``gap`` metadata record (and summarised at the end);
- metadata: ``recording`` (recorder facts, at each segment start), ``run`` (the node's RunInfo: description,
  config TOML, frequencies, instruments; also attached as ``<rig>/<run_id>/config.toml``), ``calibration``
  and ``alarm`` (from events), ``run_end``, ``gap``, ``node_alive``/``node_gone`` (liveliness) and
  ``recording_summary`` (at the end of each segment);
- the chunk in progress is closed and written out at least every ``flush_interval_s`` (0.5 s by
  default), so a crash loses at most that much;
- segments: a new file is started when the current one exceeds ``rotate_size_bytes`` or
  ``rotate_duration_s``, or when a rig starts a new run (a new ``run_id``: a tunnel restart). Segment k>0
  of ``out.mcap`` is ``out.<k:03d>.mcap``; each segment is a complete MCAP file that repeats the RunInfo
  of the runs it holds;
- the recording ends (files finalised with their summary and indexes) on :meth:`Recorder.stop`
  (SIGINT/SIGTERM in ``daq record``), after ``duration_s``, or when every run seen has ended
  (a ``run_end`` event, or its node gone for ``node_timeout_s`` without one) if ``stop_on_run_end``;
- trust: each run is bound to the Zenoh session of its node (:mod:`daq.recorder.source_binding`); samples of any other
  session go to ``vwt/<rig>/foreign`` and samples that fail validation (:mod:`daq.recording.validation`: finite,
  bounded, ordered) to ``vwt/<rig>/rejected`` (:data:`daq.wire.Quarantined`, with the reason), never into the
  run's channels; neither can start, rotate or end a run;
- each output file is locked (``flock``) while it is written: a second recorder on the same file is refused.

This module is the recorder's lifecycle (start, wait, stop, ``daq record``) and its writer thread; the rest
has a room each: :mod:`daq.recorder.intake` (Zenoh callbacks -> the bounded queue), :mod:`daq.recorder.dispatch`
(each message, on the writer thread, into the open segment), :mod:`daq.recorder.trust` (runs bound to
sessions, held data, nodes gone), :mod:`daq.recorder.quarantine` (foreign and rejected samples) and
:mod:`daq.recorder.files` (options, the locked segment, the summaries).
"""

from __future__ import annotations

import queue
import signal
import sys
import threading
import time
from typing import Any, Callable

import zenoh

from daq import wire
from daq.recorder.dispatch import Dispatcher
from daq.recorder.files import RecorderError, RecorderOptions, RecordingSummary, SegmentSummary, refuse_if_locked
from daq.recorder.intake import Intake, Received
from daq.recording.segments import existing_segments, segment_path
from daq.recording.sequence import Gap, SequenceTracker
from daq.wire.session import open_session

__all__ = [
    "RecorderOptions",
    "Gap",
    "SequenceTracker",
    "SegmentSummary",
    "RecordingSummary",
    "Recorder",
    "segment_path",
    "existing_segments",
    "record",
    "RecorderError",
]


class Recorder:
    """Records one rig's (or every rig's) DAQ-bound channels from a Zenoh session.

    Parameters
    ----------
    session : zenoh.Session or None
        An open session (see :mod:`daq.wire.session`); the recorder does not close it. None: offline
        recorder fed by :meth:`write_sample`.
    options : RecorderOptions
    log : callable, optional
        Receives one console line at a time (default: print to stderr).

    Use :meth:`start`, then :meth:`wait` until :attr:`done` (run ended, duration reached, error), then
    :meth:`stop`, which finalises the file(s) and returns a :class:`RecordingSummary`.

    The Zenoh callbacks feed :class:`daq.recorder.intake.Intake`; the writer thread (:meth:`_writer_loop`)
    hands each item to :class:`daq.recorder.dispatch.Dispatcher`, which owns the open segment.
    """

    def __init__(self, session: zenoh.Session | None, options: RecorderOptions,
                 log: Callable[[str], None] | None = None) -> None:
        self.session = session
        self.options = options
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.done = threading.Event()
        self._intake = Intake(options.queue_capacity)
        self._subscribers: list[Any] = []
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._end_reason = ""
        self._error: BaseException | None = None
        self._started_monotonic = 0.0
        self._lock = threading.Lock()
        # writer-thread state
        self._dispatch = Dispatcher(session, options, self.log, self._intake.on_reply, self._finish_with,
                                    lambda: self._intake.high_watermark, self._monotonic)

    @staticmethod
    def _monotonic() -> float:
        """The recorder's clock, monotonic s: one for its flushes, rotations and trust timers."""
        return time.monotonic()

    # ---------------------------------------------------------------- lifecycle
    def preflight(self) -> None:
        """Refuse to start if output files exist (unless ``force``); create the output directory."""
        out = self.options.out
        existing = existing_segments(out)
        if existing and not self.options.force:
            names = ", ".join(str(p) for p in existing[:3]) + (" ..." if len(existing) > 3 else "")
            raise RecorderError(f"refusing to overwrite existing recording file(s) {names} (use --force)")
        for path in existing:
            refuse_if_locked(path)
        if existing and self.options.force and len(existing) > 1:
            self.log(f"daq: --force: {len(existing)} existing files of {out} will be overwritten as segments "
                     f"are written; older extra segments stay until then")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecorderError(f"cannot create the output directory {str(out.parent)!r}: {exc.strerror}") from exc

    def start(self) -> None:
        """Open the first segment, declare the subscribers, fetch the current RunInfo, start the writer."""
        self.preflight()
        self._dispatch.open_first()
        self._started_monotonic = time.monotonic()
        if self.session is None:  # offline: write_sample() feeds the writer directly
            return
        self._thread = threading.Thread(target=self._writer_loop, name="daq-mcap-writer", daemon=True)
        self._thread.start()
        # one subscription for every topic: they all start matching at the same instant
        self._subscribers.append(self.session.declare_subscriber(wire.rig_key_expr(self.options.rig),
                                                                   self._intake.on_sample))
        self._subscribers.append(self.session.liveliness().declare_subscriber(
            wire.alive_key_expr(self.options.rig), self._intake.on_liveliness, history=True))
        # A recorder started after the node: ask the RunInfo queryable for the current run.
        run_expr = wire.data_key_exprs(self.options.rig)[-1]
        self.session.get(run_expr, self._intake.on_reply, timeout=5.0)
        rig = self.options.rig or "*"
        self.log(f"daq: recording rig {rig} to {self.options.out}")

    def write_sample(self, key: str, payload: bytes, encoding: str | None = None,
                     publish_time_ns: int | None = None) -> None:
        """Offline use (``session=None``): record one sample synchronously, through the same path as a
        received Zenoh sample (decode, run/gap bookkeeping, channel, metadata, rotation).

        For tools and benchmarks that produce a recording without Zenoh; ``encoding`` defaults to the
        schema's encoding of ``key``, ``publish_time_ns`` to the current wall time.
        """
        if self.session is not None:
            raise RecorderError("write_sample() is for an offline recorder (session=None)")
        if self._dispatch.segment is None:
            raise RecorderError("call start() before write_sample()")
        if encoding is None:
            encoding = wire.encoding_for(wire.message_class_for_key(key))
        now = time.time_ns()
        self._dispatch.handle(Received("sample", key, bytes(payload), encoding, publish_time_ns, now))
        self._dispatch.maybe_flush()
        self._dispatch.maybe_rotate_by_limits()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the recording is done or ``timeout`` s pass (also enforces ``duration_s``)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.done.is_set():
            if self.options.duration_s is not None:
                left = self._started_monotonic + self.options.duration_s - time.monotonic()
                if left <= 0:
                    self._finish_with("duration reached")
                    break
            else:
                left = 0.2
            step = min(0.2, max(left, 0.0))
            if deadline is not None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                step = min(step, remaining)
            self.done.wait(step)
        return self.done.is_set()

    def stop(self, reason: str | None = None) -> RecordingSummary:
        """Stop receiving, write what is queued, finalise the file(s); returns the summary."""
        if reason:
            self._finish_with(reason)
        self._finish_with("stopped")
        self._stopping = True
        for sub in self._subscribers:
            try:
                sub.undeclare()
            except Exception:
                pass
        self._subscribers.clear()
        if self._thread is not None:
            self._intake.close()
            self._thread.join()
            self._thread = None
        self._intake.refuse()
        if self._dispatch.segment is not None:
            try:
                self._dispatch.close(self._end_reason)
            except Exception as exc:  # e.g. the disk is full: the file can still be rebuilt by daq recover
                self._dispatch.segment = None
                if self._error is None:
                    self._error = exc
        if self._error is not None:
            raise RecorderError(f"recording failed: {self._error} (what was flushed can be rebuilt with "
                                f"daq recover)") from self._error
        return self.summary()

    def summary(self) -> RecordingSummary:
        """The recording so far (all of it once :meth:`stop` has returned)."""
        return self._dispatch.summary(self._end_reason)

    def _finish_with(self, reason: str) -> None:
        with self._lock:
            if not self._end_reason:
                self._end_reason = reason
        self.done.set()

    # ---------------------------------------------------------------- writer thread
    def _writer_loop(self) -> None:
        dispatch, items = self._dispatch, self._intake.queue
        try:
            while True:
                timeout = max(0.005, dispatch.last_flush + self.options.flush_interval_s - time.monotonic())
                try:
                    item: Received | None | bool = items.get(timeout=timeout)
                except queue.Empty:
                    item = False
                if item is None:
                    break
                if item:
                    dispatch.handle(item)
                dispatch.tick()
                dispatch.maybe_flush()
                dispatch.maybe_rotate_by_limits()
        except BaseException as exc:  # disk full, ... : stop cleanly and report
            self._error = exc
            self.log(f"daq: writer error: {exc!r}")
            self._finish_with(f"error: {exc}")
            # keep draining so Zenoh callbacks blocked on the queue are released
            while True:
                try:
                    if items.get(timeout=0.5) is None:
                        break
                except queue.Empty:
                    if self._stopping:
                        break


def record(options: RecorderOptions, config: zenoh.Config, log: Callable[[str], None] | None = None,
           install_signal_handlers: bool = True) -> RecordingSummary:
    """Open a session, record until done (or SIGINT/SIGTERM), finalise; the body of ``daq record``."""
    Recorder(None, options, log=log).preflight()  # refuse to overwrite before opening any session
    session = open_session(config)
    recorder = Recorder(session, options, log=log)
    previous: dict[int, Any] = {}
    try:
        recorder.start()
        if install_signal_handlers:
            def on_signal(signum: int, _frame: Any) -> None:
                recorder._finish_with(f"signal {signal.Signals(signum).name}")
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, on_signal)
        recorder.wait()
        return recorder.stop()
    finally:
        if recorder._thread is not None:  # start() failed half-way or stop() raised
            try:
                recorder.stop()
            except Exception:
                pass
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        session.close()
