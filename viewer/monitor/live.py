"""The live monitor: a running rig's Zenoh channels streamed into Rerun as they arrive (``daq monitor``).

The same entity paths, timeline and blueprint as ``daq replay`` (:mod:`viewer.replay.layout`), the same
per-topic handlers (:class:`viewer.replay.log.RunLogger`) and the same drawn plate (:mod:`viewer.replay.plate`), so
a run looks the same live and afterwards; plus a live spectrum of the accelerometer over a sliding window
with its dominant frequency and LCO amplitude (:mod:`viewer.monitor.spectrum`: the analysis's own functions, on
the last ``spectrum_window_s`` of samples, a few times a second).

This module is the :class:`Monitor`: its subscriptions, the poll loop, the runs it joins, starts and finishes,
and its follow-up of each topic after the shared handler (latency, the spectrum's window, the plate's frames,
the end of the run). Its options and each run's state are :mod:`viewer.monitor.run_state`'s.

Never slows the node
--------------------
The monitor has its own Zenoh session and subscribes through ring buffers held by Zenoh itself
(``zenoh.handlers.RingChannel``: the receiving thread never waits for Python, and when the monitor falls
behind the OLDEST samples are overwritten), so the node's ``CongestionControl.BLOCK`` publishers, which make
a slow RECORDER slow the node down rather than lose data, are never held back by the monitor: a slow viewer
drops samples in the monitor, never in the recording. What the monitor missed shows as gaps in the
sequence numbers (on ``/events`` at WARN and in :attr:`MonitorRun.summary`), and plate frames more than
:attr:`MonitorOptions.max_frame_lag_s` late are skipped (counted) rather than drawn late.

Runs
----
A run already in progress is joined: the RunInfo comes from the node's queryable (as the recorder gets it),
and the first block of each topic starts its sequence. A new ``run_id`` on a rig (a node restart) is a new
run: a new Rerun recording (recording id ``<rig>/<run_id>``), in the same viewer, and with ``--save
FILE.rrd`` in the next numbered file (``FILE.001.rrd``, ...: :func:`daq.recording.segments.segment_path`). A run whose
sequences start again at 0 under the same ``run_id`` (a restart with a fixed ``--run-id``) is a new run too.

Latency: the time from the node's publication (the Zenoh timestamp of the sample) to the monitor's log call
of its samples, per sensor block; :attr:`MonitorRun.latency_s` keeps them.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable

import numpy as np
import zenoh
from google.protobuf.message import Message

from daq import wire
from viewer.monitor.run_state import LiveLayout, MonitorOptions, MonitorRun
from viewer.monitor.spectrum import LiveSpectrum, live_spectrum
from viewer.replay.layout import (APPLICATION_ID, LIVE_DOMINANT_HZ, LIVE_LCO_AMPLITUDE, LIVE_SPECTRUM, RECORDING_DOC,
                              TIMELINE, build_blueprint)
from viewer.replay.log import ReplaySummary, RunLogger
from viewer.replay.plate import (log_plate_static, max_deflection_m,
                             mesh_decimation_stride, plate_from_run_info, send_plate_frames)
from daq.recording.segments import segment_path
from daq.wire.session import timestamp_ns

__all__ = [
    "MonitorOptions",
    "MonitorRun",
    "Monitor",
    "live_spectrum",
    "LiveSpectrum",
    "warm_up",
    "compact_rrd",
]

_OTHER_RING = 4096    # state, events, RunInfo
_COMPACT_MAX_BYTES = 2_000_000_000  # a larger saved .rrd is left as written, to be optimised offline
_STATUS_INTERVAL_S = 2.0
_LAYOUT_WAIT_S = 3.0  # without a RunInfo, the layout is sent after this long of data (wall s)


class Monitor:
    """Follow a rig (or every rig) on a Zenoh session and stream each run into Rerun.

    Parameters
    ----------
    session : zenoh.Session
        The monitor's OWN session (never the node's).
    options : MonitorOptions
    sinks : callable
        ``sinks(index) -> list of rerun sinks`` for the ``index``-th run seen (0, 1, ...): every sink, the
        ``--save`` file and the viewers.
    save : path or None
        The ``--save`` file of run 0 (for the summary's file names; the sinks write it).
    log : callable
        Where status lines go (default: stderr).
    viewer_sinks : callable or None
        ``viewer_sinks(index) -> list of rerun sinks``: the viewers among ``sinks`` (None: none). They get the
        live spectrum every :attr:`MonitorOptions.spectrum_interval_s`, through a second recording stream of
        the same recording id; the file keeps one spectrum per ``spectrum_window_s`` of the run (each sample
        in one), so that the saved file holds what the replay's does plus a few scalars a second, whatever
        the pace of the run (in real time a spectrum every 0.25 s was a sixth of the file).
    """

    def __init__(self, session: zenoh.Session, options: MonitorOptions, sinks: Callable[[int], list],
                 save: str | Path | None = None, log: Callable[[str], None] | None = None,
                 viewer_sinks: Callable[[int], list] | None = None) -> None:
        self.session, self.options, self.sinks = session, options, sinks
        self.viewer_sinks = viewer_sinks
        self.save = Path(save) if save else None
        self.log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self.runs: list[MonitorRun] = []
        self.current: dict[str, MonitorRun] = {}
        self._closed: set[tuple[str, str]] = set()
        self._subs: list[Any] = []
        self._side: deque = deque()  # (kind, key, payload bytes, publish ns): RunInfo replies, liveliness
        self._stop = threading.Event()
        self._last_flush = 0.0
        self._compactions: list[threading.Thread] = []
        self._last_spectrum = 0.0
        self._last_status = 0.0
        self._follow_up: dict[str, Callable[..., None]] = {
            "sensor": self._after_sensor, "truth": self._after_truth, "state": self._after_state,
            "event": self._after_event, "run": self._after_run}

    # ------------------------------------------------------------------------------------------ set-up
    def start(self) -> None:
        """Load what the loop will need, then declare the ring-buffered subscribers and the liveliness watch
        and ask for the current RunInfo."""
        warm_up()
        rig = self.options.rig
        sensor, truth, state, event, run = wire.data_key_exprs(rig)
        ring = zenoh.handlers.RingChannel
        n = self.options.ring_messages
        for expr, cap in ((run, _OTHER_RING), (event, _OTHER_RING), (state, _OTHER_RING), (sensor, n),
                          (truth, max(2, n // 4))):
            self._subs.append(self.session.declare_subscriber(expr, ring(cap)))
        self._subs.append(self.session.liveliness().declare_subscriber(
            wire.alive_key_expr(rig), lambda s: self._side.append(
                ("alive" if s.kind == zenoh.SampleKind.PUT else "gone", str(s.key_expr), b"", None))))
        self.session.get(run, self._on_reply, timeout=5.0)
        self.log(f"daq monitor: watching rig {rig or '*'}")

    def _on_reply(self, reply: zenoh.Reply) -> None:
        sample = reply.ok
        if sample is not None:
            self._side.append(("sample", str(sample.key_expr), sample.payload.to_bytes(), timestamp_ns(sample.timestamp)))

    # ------------------------------------------------------------------------------------------ loop
    def request_stop(self) -> None:
        """Ask :meth:`run_until` to return (signal-handler safe)."""
        self._stop.set()

    def run_until(self, duration_s: float | None = None, stop_on_run_end: bool = False) -> None:
        """Poll until :meth:`request_stop`, ``duration_s`` wall seconds, or (``stop_on_run_end``) every run
        seen has ended: its ``run_end``, or its node gone for :attr:`MonitorOptions.node_timeout_s`."""
        t_end = None if duration_s is None else time.monotonic() + duration_s
        while not self._stop.is_set():
            n = self.poll()
            if t_end is not None and time.monotonic() >= t_end:
                break
            if stop_on_run_end:
                self._time_out_gone_nodes(time.monotonic())
                if self.runs and all(r.ended for r in self.runs):
                    break
            if n == 0:
                self._stop.wait(0.002)

    def poll(self, budget: int = 2000) -> int:
        """Handle what the rings hold (at most ``budget`` samples), send on the flush interval; returns the
        number of samples handled."""
        n = 0
        while self._side:
            kind, key, payload, pub_ns = self._side.popleft()
            if kind == "sample":
                self._handle(key, payload, pub_ns)
            else:
                self._liveliness(kind, key)
            n += 1
        progress = True
        while progress and n < budget:
            progress = False
            for sub in self._subs[:5]:
                sample = sub.try_recv()
                if sample is None:
                    continue
                progress = True
                n += 1
                if sample.kind == zenoh.SampleKind.PUT:
                    self._handle(str(sample.key_expr), sample.payload.to_bytes(), timestamp_ns(sample.timestamp))
        self._on_intervals(time.monotonic())
        return n

    def _on_intervals(self, now: float) -> None:
        """What runs on a wall-clock interval: the sends, the live spectra, the status lines."""
        if now - self._last_flush >= self.options.flush_interval_s:
            self._last_flush = now
            for r in self.current.values():
                self._flush(r)
        if now - self._last_spectrum >= self.options.spectrum_interval_s:
            self._last_spectrum = now
            for r in self.current.values():
                self._spectrum(r)
        if now - self._last_status >= _STATUS_INTERVAL_S:
            self._last_status = now
            for line in filter(None, (r.status_line() for r in self.current.values())):
                self.log(line)

    # ------------------------------------------------------------------------------------------ messages
    def _handle(self, key: str, payload: bytes, publish_ns: int | None) -> None:
        """One sample: decoded, given to its run's per-topic handler (:class:`viewer.replay.log.RunLogger`), then to
        the monitor's own follow-up of that topic (:attr:`_follow_up`)."""
        try:
            parsed = wire.parse_key(key)
            m = wire.decode(parsed.message_class, payload)
        except wire.WireError:
            return  # not a data message of this schema (the recorder reports those)
        if not m.run_id:
            return
        run = self._run_for(parsed, m)
        if run is None:
            return
        n_gaps = len(run.summary.gaps)
        try:
            out = run.logger.handle(key, parsed, m)
        except ValueError as exc:  # a malformed block (e.g. truth sizes that do not agree): shown, skipped
            self.log(f"daq monitor: {run.rig}/{run.run_id}: skipped a message on {key}: {exc}")
            return
        for gap in run.summary.gaps[n_gaps:]:
            self.log(f"daq monitor: {run.rig}/{run.run_id}: {gap} (not shown live; the recording is the recorder's)")
        self._follow_up[parsed.topic](run, parsed, m, out, publish_ns)
        if run.joined_at_s is None and parsed.topic in ("sensor", "truth", "state"):
            run.joined_at_s = float(m.t0_s if parsed.topic != "state" else m.t_s)

    # the monitor's follow-up of each topic, after the run logger's handler (which returned ``out``)
    def _after_sensor(self, run: MonitorRun, parsed: wire.ParsedKey, m: Message, volts: np.ndarray | None,
                      publish_ns: int | None) -> None:
        """A new sensor block: its latency is measured at the next send; the accelerometer's feeds the spectrum."""
        if volts is None:
            return  # a duplicate
        if publish_ns is not None:
            run.pending_publish_ns.append((m.t0_s + (volts.size - 1) * float(m.sample_period_s), publish_ns))
        if parsed.name == "accelerometer":
            run.accel_rate_hz = 1.0 / float(m.sample_period_s)
            run.accel_t_end_s = max(run.accel_t_end_s, m.t0_s + (volts.size - 1) * float(m.sample_period_s))
            run.accel.append(volts)
            keep = int(self.options.spectrum_window_s * run.accel_rate_hz)
            while run.accel and sum(a.size for a in run.accel) - run.accel[0].size >= keep:
                run.accel.popleft()

    def _after_truth(self, run: MonitorRun, _parsed: wire.ParsedKey, _m: Message, block: Any,
                     publish_ns: int | None) -> None:
        """A new truth block: its plate frames."""
        if block is not None:
            self._plate_frames(run, block, publish_ns)

    def _after_state(self, run: MonitorRun, _parsed: wire.ParsedKey, _m: Message, _new: bool,
                     _publish_ns: int | None) -> None:
        """A tunnel state: nothing beyond its columns."""

    def _after_event(self, run: MonitorRun, _parsed: wire.ParsedKey, m: Message, level: str | None,
                     _publish_ns: int | None) -> None:
        """A new event: ``run_end`` ends the run."""
        if level is not None and wire.EventKind.name(m.kind) == "run_end":
            run.ended, run.end_reason = True, "run_end"
            self.log(f"daq monitor: run {run.rig}/{run.run_id} ended at t = {m.t_s:.2f} s")

    def _after_run(self, run: MonitorRun, _parsed: wire.ParsedKey, _m: Message, first: bool,
                   _publish_ns: int | None) -> None:
        """The run's first RunInfo: the plate can be rebuilt."""
        if first:
            self._try_plate(run)

    def _run_for(self, parsed: wire.ParsedKey, m) -> MonitorRun | None:
        rig, run_id = parsed.rig, m.run_id
        cur = self.current.get(rig)
        if cur is not None and cur.run_id == run_id:
            if parsed.topic != "run":
                seq = int(m.sequence)
                key = f"{parsed.topic}/{parsed.name}"
                last = cur.last_seq.get(key)
                if seq == 0 and last is not None and last > 0:  # the same run_id counting from 0 again
                    self.log(f"daq monitor: rig {rig}: run {run_id} restarted (sequence 0 again) -> new run")
                    self._finish(cur)
                    cur = self._new_run(rig, run_id)
                    cur.last_seq[key] = seq
                    return cur
                cur.last_seq[key] = seq if last is None else max(seq, last)
            return cur
        if (rig, run_id) in self._closed:
            if cur is not None:
                cur.late_messages += 1
            return None
        if cur is not None:
            self.log(f"daq monitor: rig {rig}: new run {run_id} (previous run {cur.run_id}) -> new recording")
            self._finish(cur)
        run = self._new_run(rig, run_id)
        if parsed.topic != "run":
            run.last_seq[f"{parsed.topic}/{parsed.name}"] = int(m.sequence)
        return run

    def _new_run(self, rig: str, run_id: str) -> MonitorRun:
        import rerun as rr

        index = len(self.runs)
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{rig}/{run_id}")
        rec.set_sinks(*self.sinks(index))
        rec.send_recording_name(f"{rig}/{run_id} (live)")
        view_rec = None
        viewers = self.viewer_sinks(index) if self.viewer_sinks is not None else []
        if viewers:  # the same recording in the viewer: what only the viewer gets (the 4 Hz spectrum)
            view_rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{rig}/{run_id}", send_properties=False)
            view_rec.set_sinks(*viewers)
        summary = ReplaySummary(paths=[], rig=rig, run_id=run_id, exaggeration=float(self.options.exaggeration))
        logger = RunLogger(rec, summary, calibration=self.options.calibration, flush_samples=1 << 30)
        run = MonitorRun(rig=rig, run_id=run_id, index=index, rec=rec, logger=logger, summary=summary,
                         path=segment_path(self.save, index) if self.save else None, view_rec=view_rec)
        self.runs.append(run)
        self.current[rig] = run
        self.log(f"daq monitor: run {rig}/{run_id}" + (f" -> {run.path}" if run.path else ""))
        # a run joined in progress: its RunInfo from the node's queryable
        self.session.get(wire.run_key(rig), self._on_reply, timeout=5.0)
        return run

    def _liveliness(self, kind: str, key: str) -> None:
        rig = key.split("/")[1] if key.count("/") >= 3 else ""
        node = key.rsplit("/", 1)[-1]
        self.log(f"daq monitor: node {node} of rig {rig} {'is alive' if kind == 'alive' else 'is gone'}")
        run = self.current.get(rig)
        if run is not None and kind == "gone" and not run.ended:
            run.logger.note(run.accel_t_end_s, f"node {node} is gone (liveliness token dropped) before the run ended")
            run.node_gone_monotonic = time.monotonic()
        elif run is not None and kind == "alive":
            run.node_gone_monotonic = None

    def _time_out_gone_nodes(self, now: float) -> None:
        """Runs whose node has been gone for ``node_timeout_s`` without ``run_end`` count as ended."""
        limit = self.options.node_timeout_s
        for run in self.current.values():
            gone = run.node_gone_monotonic
            if not run.ended and gone is not None and now - gone >= limit:
                run.ended = True
                run.end_reason = f"node gone without run_end for {limit:g} s"
                self.log(f"daq monitor: run {run.rig}/{run.run_id} counts as ended: its node has been gone for "
                         f"{limit:g} s without run_end")

    # ------------------------------------------------------------------------------------------ plate
    def _try_plate(self, run: MonitorRun) -> None:
        """Rebuild the drawn plate from the RunInfo in a background thread (the structural model takes a
        second or two to load: the loop goes on handling samples meanwhile); log its static parts once ready."""
        info = run.logger.info
        if run.plate_tried or info is None:
            if run.plate_thread is not None and not run.plate_thread.is_alive() and run.plate is None:
                self._plate_ready(run)
            return
        run.plate_tried = True
        modes = run.logger.truth_modes or (int(info.n_modes) if info.n_modes else None)

        def build() -> None:
            try:
                run.plate_result = plate_from_run_info(info, modes, run.plate_notes, cache_dir=self.options.cache_dir,
                                                       mesh_divisions=self.options.mesh_divisions)
            except Exception as exc:  # a broken cache or configuration: no plate, the rest goes on
                run.plate_notes.append(f"the plate could not be rebuilt ({type(exc).__name__}: {exc})")

        run.plate_thread = threading.Thread(target=build, name="daq-monitor-plate", daemon=True)
        run.plate_thread.start()

    def _plate_ready(self, run: MonitorRun) -> None:
        run.plate = run.plate_result
        run.plate_thread = None
        for note in run.plate_notes:
            run.summary.notes.append(note)
            run.logger.note(0.0, note)
        if run.plate is not None:
            log_plate_static(run.rec, run.plate)
            run.summary.mesh_vertices = run.plate.n_vertices
            run.summary.plate_bounds_m = run.plate.bounds_m
        self._recording_doc(run)

    def _plate_frames(self, run: MonitorRun, block, publish_ns: int | None) -> None:
        if run.stride is None:
            run.stride = mesh_decimation_stride(block.sample_period_s, self.options.mesh_rate_hz)
            run.summary.mesh_stride = run.stride
        self._try_plate(run)
        k = np.rint(block.t_s / block.sample_period_s).astype(np.int64)
        keep = (k % run.stride) == 0
        if run.plate is None:
            if run.plate_thread is not None:
                run.frames_waiting += int(keep.sum())  # the plate is still being rebuilt
            return
        if not keep.any():
            return
        if publish_ns is not None and (time.time_ns() - publish_ns) * 1e-9 > self.options.max_frame_lag_s:
            run.frames_skipped += int(keep.sum())  # behind: drop the frames, not the samples
            return
        q = block.q_modal[keep]
        # the colour scale is the largest deflection seen so far in the run (it only grows)
        run.w_scale_m = max(run.w_scale_m, max_deflection_m(run.plate, q))
        run.summary.mesh_w_max_m = run.w_scale_m
        # sent with the next flush, with the other frames since the last one: one Rerun chunk per flush, not per
        # block (each chunk costs the file sink memory until the file is closed, and the file its schema)
        run.pending_frames.append((block.t_s[keep], q))
        run.summary.mesh_frames += int(keep.sum())

    # ------------------------------------------------------------------------------------------ sending
    def _flush(self, run: MonitorRun, final: bool = False) -> None:
        run.logger.flush(final)
        if run.pending_frames and run.plate is not None:
            t = np.concatenate([f[0] for f in run.pending_frames])
            q = np.concatenate([f[1] for f in run.pending_frames])
            run.pending_frames.clear()
            send_plate_frames(run.rec, run.plate, t, q, self.options.exaggeration, run.w_scale_m)
        if run.pending_publish_ns:  # the blocks whose samples were sent now (a block may wait for its partners)
            now, sent_s = time.time_ns(), run.logger.sensors_sent_until_s
            new = [(now - p) * 1e-9 for t, p in run.pending_publish_ns if t <= sent_s]
            if new:
                run.latency_s.extend(new)
                run.latency_max_s = max(max(new), run.latency_max_s or 0.0)
            run.pending_publish_ns[:] = [(t, p) for t, p in run.pending_publish_ns if t > sent_s]
        self._try_plate(run)
        s = run.summary
        key = (tuple(sorted(s.sensor_samples)), tuple(s.sensor_series), tuple(s.calibrated), tuple(s.physical_series),
               bool(s.state_rows), bool(s.truth_samples), run.plate is not None)
        if key != run.blueprint_key and s.sensor_samples and self._layout_known(run):
            run.blueprint_key = key
            run.rec.send_blueprint(build_blueprint(LiveLayout(s, run.plate is not None), live=True))

    def _layout_known(self, run: MonitorRun) -> bool:
        """Whether the run's layout is complete (so that a saved file holds one blueprint): the RunInfo is
        in, the plate is drawn or known not to be, and every instrument it lists has sent a block; or, without
        a RunInfo, data have flowed for :data:`_LAYOUT_WAIT_S` (a later change still sends a new layout)."""
        info = run.logger.info
        if info is None:
            return time.monotonic() - run.created_monotonic >= _LAYOUT_WAIT_S
        plate_settled = run.plate is not None or (run.plate_tried and run.plate_thread is None)
        return plate_settled and all(i.name in run.summary.sensor_samples for i in info.instruments)

    def _spectrum(self, run: MonitorRun, final: bool = False) -> None:
        """The live spectrum of the accelerometer's last window: to the viewers every time; to every sink
        (the saved file too) once per window of simulated time, and at the run's end (``final``)."""
        import rerun as rr

        from analysis.inputs.recording import AnalysisInputError

        fs = run.accel_rate_hz
        if fs is None or not run.accel:
            return
        x = np.concatenate(list(run.accel))
        n = int(self.options.spectrum_window_s * fs)
        if x.size < n:
            return
        x = x[-n:]
        try:
            sp = live_spectrum(x, fs)
        except AnalysisInputError:
            return
        # on the timeline at the last sample of the window
        t_ns = np.timedelta64(int(round(run.accel_t_end_s * 1e9)), "ns")
        saved = final or run.accel_t_end_s - run.spectrum_saved_t_s >= self.options.spectrum_window_s * (1 - 1e-9)
        target = run.rec if saved else run.view_rec
        if saved:
            run.spectrum_saved_t_s = run.accel_t_end_s
            run.spectra_saved += 1
        run.rec.set_time(TIMELINE, duration=t_ns)
        if target is not None:
            target.set_time(TIMELINE, duration=t_ns)
            # float32 (the analysis' spectrum of 16-bit samples): 8 B per bin, not 16, in the viewer and the .rrd
            rr.log(LIVE_SPECTRUM, rr.BarChart(sp.amplitude_v.astype(np.float32),
                                              abscissa=sp.frequencies_hz.astype(np.float32)), recording=target)
        rr.log(LIVE_DOMINANT_HZ, rr.Scalars(sp.dominant_hz), recording=run.rec)
        if sp.lco_amplitude_v is not None:
            rr.log(LIVE_LCO_AMPLITUDE, rr.Scalars(sp.lco_amplitude_v), recording=run.rec)
        run.spectra += 1
        run.last_spectrum = sp

    def _recording_doc(self, run: MonitorRun) -> None:
        import rerun as rr

        rr.log(RECORDING_DOC, rr.TextDocument(run.recording_text(self.options), media_type="text/markdown"),
               static=True, recording=run.rec)

    def _finish(self, run: MonitorRun) -> None:
        self._spectrum(run, final=True)  # the last window's spectrum, however short the run was in wall time
        self._flush(run, final=True)
        self._recording_doc(run)
        run.rec.flush()
        run.rec.disconnect()
        if run.view_rec is not None:
            run.view_rec.flush()
            run.view_rec.disconnect()
        if run.path is not None and self.options.compact_saved:  # beside the loop: the next run is not held up
            def compact(r: MonitorRun = run) -> None:
                r.compacted = compact_rrd(r.path) if r.path is not None else None

            t = threading.Thread(target=compact, name=f"compact {run.path.name}")
            t.start()
            self._compactions.append(t)
        self._closed.add((run.rig, run.run_id))
        if self.current.get(run.rig) is run:
            del self.current[run.rig]
        run.release()

    def stop(self) -> list[MonitorRun]:
        """Handle what is left, finish every run (flush, close its sinks), undeclare; returns the runs."""
        self.poll(budget=100_000)  # what is already buffered (bounded: a publisher may still be going)
        for run in list(self.current.values()):
            self._finish(run)
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # a session already closed
                pass
        self._subs = []
        for t in self._compactions:  # the saved files are complete when stop returns
            t.join()
        return self.runs


def compact_rrd(path: Path, timeout_s: float = 600.0) -> dict[str, Any]:
    """Rewrite a finished live ``.rrd`` with its chunks compacted (``rerun rrd optimize``), in place.

    Live, every send is a small Rerun chunk (a block of each channel every 0.1 s, for the latency), and each
    chunk carries its schema: about 900 B of overhead, most of the live file (a 3-minute soak: 16,551
    chunks, 38.9 MB; compacted 15.9 MB). The viewer compacts in memory; the file is compacted once the run
    has ended. The original is kept if the ``rerun`` executable is missing or the optimisation fails.

    The monitor writes its files without Rerun's footer (the manifest of every chunk, which the file sink
    would hold in memory for the whole run: ``FileSink(write_footer=False)``, :mod:`viewer.cli.monitor`);
    the compacted file has one again. A file left uncompacted is still a valid ``.rrd`` (read from the start).

    Returns
    -------
    dict
        ``{"bytes_before", "bytes_after", "status"}``.
    """
    import os
    import shutil
    import subprocess

    before = path.stat().st_size if path.exists() else 0
    if before > _COMPACT_MAX_BYTES:
        return {"bytes_before": before, "bytes_after": before,
                "status": f"not compacted (over {_COMPACT_MAX_BYTES / 1e9:g} GB: rerun rrd optimize it offline)"}
    exe = shutil.which("rerun", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if exe is None or before == 0:
        return {"bytes_before": before, "bytes_after": before, "status": "not compacted (no rerun executable)"}
    tmp = path.with_name(path.name + ".compacting")
    try:
        proc = subprocess.run([exe, "rrd", "optimize", str(path), "-o", str(tmp)], capture_output=True, text=True,
                              timeout=timeout_s)
        if proc.returncode != 0 or not tmp.exists() or tmp.stat().st_size == 0:
            raise RuntimeError((proc.stderr.strip().splitlines() or ["no output"])[-1][:200])
        after = tmp.stat().st_size
        os.replace(tmp, path)
    except (OSError, RuntimeError, subprocess.TimeoutExpired) as exc:
        tmp.unlink(missing_ok=True)
        return {"bytes_before": before, "bytes_after": before, "status": f"not compacted ({exc})"}
    return {"bytes_before": before, "bytes_after": after, "status": "compacted"}


def warm_up() -> None:
    """Import (and run once) what the loop needs before the first sample arrives: Rerun, the analysis
    (scipy) and the structural model's modules take seconds to load, which would otherwise stall the loop
    on the first run, the first plate or the first spectrum."""
    import rerun  # noqa: F401
    import tunnel_sim.config  # noqa: F401
    import tunnel_sim.structure  # noqa: F401

    t = np.arange(2000) / 1000.0
    live_spectrum(np.sin(2 * np.pi * 25.0 * t), 1000.0)
    dummy = ReplaySummary(paths=[], sensor_samples={"accelerometer": 1}, sensor_series=["accelerometer"],
                          calibrated=["accelerometer"], physical_series=["accelerometer"], state_rows=1,
                          truth_samples=1, mesh_frames=1, plate_bounds_m=(0.0, 1.0, 0.0, 1.0))
    build_blueprint(dummy, live=True)  # the first one imports rerun.blueprint's modules (~1 s)
