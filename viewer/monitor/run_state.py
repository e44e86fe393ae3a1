"""What the live monitor follows: its options, and one run's state (its Rerun recording, handlers, what was seen).

:class:`MonitorRun` holds a run followed live: its :class:`viewer.replay.log.RunLogger` (the replay's per-topic
handlers), the plate being rebuilt or drawn, the accelerometer window of the live spectrum, the latencies
measured, and the lines it contributes to the console and the recording's description.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from daq import wire
from viewer.monitor.spectrum import LiveSpectrum
from viewer.replay.log import DEFAULT_EXAGGERATION, ReplaySummary, RunLogger
from viewer.replay.plate import DEFAULT_MESH_RATE_HZ, PlateView

__all__ = ["SENSOR_RING", "MonitorOptions", "MonitorRun", "LiveLayout", "LATENCY_KEPT"]

SENSOR_RING = 8192
"""Default capacity of the Zenoh ring of the sensor blocks, messages (0.1 s blocks: 400 s of one channel)."""


LATENCY_KEPT = 20_000
"""Sensor blocks whose latency a run keeps (the latest; about 17 min of a rig's two 10 Hz channels): the
median and 95th percentile are over them, the maximum over the whole run. A day's run keeps no more."""

@dataclass
class MonitorOptions:
    """How to monitor.

    Attributes
    ----------
    rig : str or None
        The rig to follow (None: every rig).
    calibration : analysis.calibration.factors.Calibration or None
        Adds the channels in physical units.
    exaggeration, mesh_rate_hz, mesh_divisions
        The drawn plate, as for ``daq replay``.
    spectrum_window_s : float
        Length of the accelerometer record the live spectrum is taken over, s of simulation time.
    spectrum_interval_s : float
        Wall-clock time between two live spectra, s.
    flush_interval_s : float
        Wall-clock time between two sends of the buffered columns, s (the latency floor).
    max_frame_lag_s : float
        Plate frames that reach the monitor later than this after their publication are skipped, s.
    cache_dir : path or None
        Structural-model cache.
    compact_saved : bool
        Compact each saved ``.rrd`` once its run has ended (:func:`viewer.monitor.live.compact_rrd`).
    ring_messages : int
        Capacity of the Zenoh ring buffer of the sensor blocks (all channels), messages; the truth's is a
        quarter of it. Beyond it, the oldest are overwritten (a gap in the monitor, never a wait in the node).
    node_timeout_s : float
        A run whose node's liveliness token has gone without its ``run_end`` counts as ended after this many
        wall-clock seconds (the node died), s.
    """

    rig: str | None = "default"
    calibration: Any | None = None
    exaggeration: float = DEFAULT_EXAGGERATION
    mesh_rate_hz: float = DEFAULT_MESH_RATE_HZ
    mesh_divisions: int | None = None
    spectrum_window_s: float = 4.0
    spectrum_interval_s: float = 0.25
    flush_interval_s: float = 0.02
    compact_saved: bool = True
    max_frame_lag_s: float = 0.5
    cache_dir: str | Path | None = None
    ring_messages: int = SENSOR_RING
    node_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        for name in ("exaggeration", "mesh_rate_hz", "spectrum_window_s", "spectrum_interval_s", "flush_interval_s",
                     "max_frame_lag_s", "node_timeout_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"monitor option {name} must be a positive finite number, got {value!r}")
        if self.rig is not None:
            wire.validate_name(self.rig)
        if isinstance(self.ring_messages, bool) or not isinstance(self.ring_messages, int) or self.ring_messages < 4:
            raise ValueError(f"monitor option ring_messages must be an integer >= 4, got {self.ring_messages!r}")


@dataclass
class MonitorRun:
    """One run followed live: its Rerun recording, handlers and what was seen."""

    rig: str
    run_id: str
    index: int
    rec: Any
    logger: RunLogger
    summary: ReplaySummary
    joined_at_s: float | None = None
    plate: PlateView | None = None
    plate_tried: bool = False
    plate_thread: threading.Thread | None = None
    plate_result: PlateView | None = None
    plate_notes: list[str] = field(default_factory=list)
    stride: int | None = None
    w_scale_m: float = 0.0
    frames_skipped: int = 0
    frames_waiting: int = 0
    ended: bool = False
    end_reason: str = ""
    node_gone_monotonic: float | None = None
    late_messages: int = 0
    latency_s: deque = field(default_factory=lambda: deque(maxlen=LATENCY_KEPT))  # the latest blocks' latencies
    latency_max_s: float | None = None  # over the whole run
    pending_frames: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # plate frames to send
    pending_publish_ns: list[tuple[float, int]] = field(default_factory=list)  # (block's last sample s, publish ns)
    accel: deque = field(default_factory=deque)
    accel_rate_hz: float | None = None
    accel_t_end_s: float = 0.0
    spectra: int = 0
    spectra_saved: int = 0  # of which sent to every sink (the saved file): one per window of simulated time
    spectrum_saved_t_s: float = -np.inf  # the last of those, s of simulated time
    view_rec: Any = None  # the viewers' own stream of the recording (what the file does not keep), or None
    compacted: dict | None = None  # the saved file's compaction (bytes before, after, status)
    last_spectrum: LiveSpectrum | None = None
    blueprint_key: tuple = ()
    status_seen: tuple = (0, 0, 0)
    last_seq: dict[str, int] = field(default_factory=dict)
    path: Path | None = None
    created_monotonic: float = field(default_factory=time.monotonic)

    final_latency: dict[str, float | None] | None = None  # the finished run's latency_stats (its latencies released)

    def release(self) -> None:
        """A finished run keeps its summary, not its buffers: the latencies (their statistics kept), the
        spectrum's window, the plate, what was waiting to be sent. A monitor left on for a day of runs (each
        node restart is one) then holds a few kilobytes per run, not the ~1 MB of its buffers."""
        self.final_latency = self.latency_stats()
        self.latency_s = deque(maxlen=1)
        self.accel.clear()
        self.plate = self.plate_result = None
        self.pending_frames.clear()
        self.pending_publish_ns.clear()

    def latency_stats(self) -> dict[str, float | None]:
        """Median, 95th percentile and maximum latency (publication -> log call) of the sensor blocks, s."""
        if self.final_latency is not None:
            return self.final_latency
        if not self.latency_s:
            return {"median_s": None, "p95_s": None, "max_s": None}
        a = np.asarray(self.latency_s)
        top = float(a.max()) if self.latency_max_s is None else max(self.latency_max_s, float(a.max()))
        return {"median_s": float(np.median(a)), "p95_s": float(np.percentile(a, 95)), "max_s": top}

    def as_dict(self) -> dict[str, Any]:
        d = self.summary.as_dict()
        d.update({"index": self.index, "file": str(self.path) if self.path else None, "joined_at_s": self.joined_at_s,
                  "ended": self.ended, "end_reason": self.end_reason, "mesh_frames_skipped": self.frames_skipped,
                  "mesh_frames_before_plate": self.frames_waiting, "late_messages": self.late_messages,
                  "latency": self.latency_stats(), "spectra": self.spectra, "spectra_saved": self.spectra_saved,
                  "compacted": self.compacted,
                  "dominant_hz": self.last_spectrum.dominant_hz if self.last_spectrum else None,
                  "lco_amplitude_v": self.last_spectrum.lco_amplitude_v if self.last_spectrum else None})
        return d

    def status_line(self) -> str | None:
        """One console line of what is new since the last one (samples, latency, spectrum, gaps), or None."""
        s = self.summary
        seen = (sum(s.sensor_samples.values()), len(s.gaps), self.frames_skipped)
        if seen == self.status_seen:
            return None  # nothing new since the last line
        self.status_seen = seen
        lat = self.latency_stats()
        sp = self.last_spectrum
        return (f"daq monitor: {self.rig}/{self.run_id}: "
                + ", ".join(f"{k} {v}" for k, v in s.sensor_samples.items())
                + (f"; latency median {1e3 * lat['median_s']:.0f} ms, max {1e3 * lat['max_s']:.0f} ms"
                   if lat["median_s"] is not None else "")
                + (f"; dominant {sp.dominant_hz:.2f} Hz" if sp else "")
                + (f", {sp.oscillation}" if sp else "")
                + (f"; {len(s.gaps)} gap(s)" if s.gaps else "")
                + (f"; {self.frames_skipped} plate frames skipped (behind)" if self.frames_skipped else ""))

    def recording_text(self, options: MonitorOptions) -> str:
        """The run's description (markdown) for the Rerun recording."""
        s, info = self.summary, self.logger.info
        lines = [f"# Run {self.rig}/{self.run_id} (live: daq monitor)", ""]
        if info is not None:
            lines.append(f"- node: {info.node} ({info.description}); seed {info.seed}; fast mode {info.fast_mode}")
            if len(info.frequencies_hz):
                lines.append("- in-vacuo frequencies, Hz: " + ", ".join(f"{f:.2f}" for f in info.frequencies_hz))
        if self.joined_at_s:
            lines.append(f"- joined the run in progress at t = {self.joined_at_s:.2f} s")
        if self.plate is not None:
            lines.append(f"- plate: out-of-plane deflection drawn x{options.exaggeration:g}; colour: true w, "
                         "blue down / red up, saturating at the largest deflection seen so far")
        lines.append(f"- live spectrum: the accelerometer's last {options.spectrum_window_s:g} s, every "
                     f"{options.spectrum_interval_s:g} s of wall time")
        if s.gaps or self.frames_skipped:
            lines.append(f"- gaps seen: {len(s.gaps)}; plate frames skipped (monitor behind): {self.frames_skipped}")
        for note in s.notes:
            lines.append(f"- NOTE: {note}")
        return "\n".join(lines) + "\n"


class LiveLayout:
    """The blueprint's facts of a live run (the plate is shown as soon as it can be drawn)."""

    def __init__(self, summary: ReplaySummary, has_plate: bool) -> None:
        self.sensor_samples, self.calibrated = summary.sensor_samples, summary.calibrated
        self.sensor_series, self.physical_series = summary.sensor_series, summary.physical_series
        self.state_rows, self.truth_samples = summary.state_rows, summary.truth_samples
        self.exaggeration, self.plate_bounds_m = summary.exaggeration, summary.plate_bounds_m
        self._has_plate = has_plate

    @property
    def has_mesh(self) -> bool:
        return self._has_plate
