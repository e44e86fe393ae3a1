"""Per-topic handlers: one decoded wire message of a run into Rerun columns (replay and live monitor alike).

:class:`RunLogger` holds one handler per wire topic (``sensor``, ``truth``, ``state``, ``event``, ``run``;
:attr:`RunLogger.handlers`), each turning one decoded message into columns buffered per entity and sent
with ``rr.send_columns`` (never one call per sample) on the timeline of :mod:`viewer.replay.layout`. The
replay (:mod:`viewer.replay.convert`) feeds it the messages of an MCAP file and flushes in large batches; the monitor
(:mod:`viewer.monitor.live`) feeds it what arrives over Zenoh and flushes a few times a second. The plate mesh,
which needs the structural model, is drawn by :mod:`viewer.replay.plate` from the truth blocks these handlers
return.

Only the node-DAQ contract is used here (:mod:`daq.wire`, numpy, rerun): no physics.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from daq import wire
from viewer.replay.layout import (EVENTS, PHYSICAL, SENSOR_PHYSICAL, SENSOR_VOLTS, TRUTH_TIP, TUNNEL_ROOT,
                              physical_entity, physical_series_label, sensor_entity, sensor_order,
                              sensor_series_label, time_column)
from daq.recording.validation import invalid_reason

__all__ = ["DEFAULT_EXAGGERATION", "ReplaySummary", "ScalarColumn", "ChannelRows", "TextColumn", "SeenSequences",
           "SeqTracker", "TruthBlock", "RunLogger", "physical_values", "PARTNER_WAIT_S"]

DEFAULT_EXAGGERATION = 5.0
"""Default factor on the out-of-plane deflection of the drawn plate (dimensionless)."""

_FLUSH_SAMPLES = 400_000  # per buffered column before it is sent (the replay's batches)
PARTNER_WAIT_S = 0.3
"""Simulated time a channel's samples wait for the other channels' samples of the same times before they are
sent without them (NaN in the shared row): a channel more than this behind the newest is taken as missing."""
_LEVEL_OF_KIND = {"alarm": "ERROR"}
_STATE_FIELDS = ("speed/set_mps", "speed/actual_mps", "alpha_deg", "run_state")


@dataclass
class ReplaySummary:
    """What was converted (counts are of what went into the Rerun recording)."""

    paths: list[Path]
    rig: str = ""
    run_id: str = ""
    sensor_samples: dict[str, int] = field(default_factory=dict)
    sensor_series: list[str] = field(default_factory=list)  # the series of /sensors/voltage_V, in order
    calibrated: list[str] = field(default_factory=list)
    physical_only: list[str] = field(default_factory=list)  # calibrated channels logged without their volts
    physical_series: list[str] = field(default_factory=list)  # the series of /sensors/physical, in order
    state_rows: int = 0
    events: int = 0
    alarms: int = 0
    truth_samples: int = 0
    truth_sample_period_s: float | None = None
    mesh_frames: int = 0
    mesh_stride: int = 0
    mesh_vertices: int = 0
    mesh_w_max_m: float = 0.0
    plate_bounds_m: tuple[float, float, float, float] | None = None  # x_min, x_max, y_min, y_max of the mesh
    exaggeration: float = DEFAULT_EXAGGERATION
    lattice_panels: int = 0
    gaps: list[str] = field(default_factory=list)
    duplicates: int = 0
    rejected: dict[str, int] = field(default_factory=dict)  # per key: blocks whose clock cannot be placed (skipped)
    other_runs: dict[str, int] = field(default_factory=dict)
    recovered: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    has_info: bool = False

    @property
    def has_mesh(self) -> bool:
        return self.mesh_frames > 0

    def as_dict(self) -> dict[str, Any]:
        return {"paths": [str(p) for p in self.paths], "rig": self.rig, "run_id": self.run_id,
                "sensor_samples": self.sensor_samples, "calibrated": self.calibrated, "state_rows": self.state_rows,
                "events": self.events, "alarms": self.alarms, "truth_samples": self.truth_samples,
                "mesh_frames": self.mesh_frames, "mesh_stride": self.mesh_stride,
                "mesh_rate_hz": (1.0 / (self.mesh_stride * self.truth_sample_period_s)
                                 if self.mesh_frames and self.truth_sample_period_s else None),
                "mesh_vertices": self.mesh_vertices, "exaggeration": self.exaggeration,
                "lattice_panels": self.lattice_panels, "gaps": self.gaps, "duplicates": self.duplicates,
                "rejected": self.rejected, "other_runs": self.other_runs, "recovered": self.recovered, "notes": self.notes}


class ScalarColumn:
    """Accumulates (time, value) arrays of one scalar entity and sends them in columns.

    Parameters
    ----------
    rec : rerun.RecordingStream
    entity : str
    flush_samples : int
        Buffered samples at which :meth:`add` sends by itself.
    """

    def __init__(self, rec, entity: str, flush_samples: int = _FLUSH_SAMPLES) -> None:
        self.rec, self.entity, self.flush_samples = rec, entity, flush_samples
        self.t: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.pending = 0
        self.total = 0

    def add(self, t_s: np.ndarray, values: np.ndarray) -> None:
        self.t.append(np.asarray(t_s, dtype=np.float64))
        self.v.append(np.asarray(values, dtype=np.float64))
        self.pending += self.t[-1].size
        if self.pending >= self.flush_samples:
            self.flush()

    def flush(self) -> None:
        import rerun as rr

        if not self.pending:
            return
        t = np.concatenate(self.t) if len(self.t) > 1 else self.t[0]
        v = np.concatenate(self.v) if len(self.v) > 1 else self.v[0]
        rr.send_columns(self.entity, indexes=[time_column(t)], columns=rr.Scalars.columns(scalars=v),
                        recording=self.rec)
        self.total += t.size
        self.t, self.v, self.pending = [], [], 0


class ChannelRows:
    """Accumulates the (time, value) blocks of several channels and sends them as the named series of ONE
    Scalars entity: one row per sample time, one value per channel.

    Rerun's cost is per row (a row id, a time and an offset: about 14 B compressed), so channels on one sample
    clock are cheaper in shared rows than on entities of their own (11.4 B per sample against 18.5 B,
    measured on a campaign's recording).

    The series are fixed at the first send: the channels buffered by then, in :func:`sensor_order`. A first
    send that is not final waits until every channel of :meth:`expect` (the RunInfo's instruments) has a
    block, or until the blocks buffered span :data:`PARTNER_WAIT_S`. A channel that
    appears after the first send is not one of the series (:meth:`accepts` says so; the caller gives it an
    entity of its own). A time at which a channel has no sample (a lost block) gets NaN for it. A row is
    sent once every channel has reached its time, or once a channel is more than :data:`PARTNER_WAIT_S`
    behind the newest (taken as missing); :meth:`flush` with ``final`` sends everything.

    Parameters
    ----------
    rec : rerun.RecordingStream
    entity : str
    label : callable
        ``label(name) -> str``: the series name of a channel (its legend entry).
    flush_samples : int
        Buffered samples (all channels) at which :meth:`add` sends by itself.
    """

    def __init__(self, rec, entity: str, label: Callable[[str], str], flush_samples: int = _FLUSH_SAMPLES) -> None:
        self.rec, self.entity, self.label, self.flush_samples = rec, entity, label, flush_samples
        self.names: list[str] | None = None
        self.expected: set[str] = set()
        self.t: dict[str, list[np.ndarray]] = {}
        self.v: dict[str, list[np.ndarray]] = {}
        self.pending = 0
        self.total: dict[str, int] = {}
        self.sent_until_s = -np.inf  # the latest time sent, s

    def expect(self, names) -> None:
        """The channels the run has (its RunInfo's instruments): the first send waits for all of them."""
        self.expected = set(names)

    def accepts(self, name: str) -> bool:
        """Whether ``name`` is (or can still become) one of the series."""
        return self.names is None or name in self.names

    def add(self, name: str, t_s: np.ndarray, values: np.ndarray) -> None:
        """Buffer one block of channel ``name``: times (n,) s and values (n,)."""
        if not self.accepts(name):
            raise ValueError(f"{self.entity}: channel {name!r} is not one of the series {self.names}")
        self.t.setdefault(name, []).append(np.asarray(t_s, dtype=np.float64))
        self.v.setdefault(name, []).append(np.asarray(values, dtype=np.float64))
        self.pending += self.t[name][-1].size
        if self.pending >= self.flush_samples:
            self.flush()

    def flush(self, final: bool = True) -> None:
        """Send the rows that are due (``final``: every buffered one)."""
        import rerun as rr

        if not self.pending:
            return
        final = final or self.pending >= 4 * self.flush_samples  # a channel that never comes holds no more
        if self.names is None:
            if not final and not self._series_known():
                return
            self.names = sorted(self.t, key=sensor_order)
            rr.log(self.entity, rr.SeriesLines(names=[self.label(n) for n in self.names]), static=True,
                   recording=self.rec)
        t_of = {n: np.concatenate(self.t[n]) for n in self.names if self.t.get(n)}
        v_of = {n: np.concatenate(self.v[n]) for n in t_of}
        cut = np.inf if final else self._cut(t_of)
        t_rows, values = _shared_rows(self.names, t_of, v_of, cut)
        self.t, self.v, self.pending = {}, {}, 0
        for n, t in t_of.items():  # what is not due stays
            later = t > cut
            if later.any():
                self.t[n], self.v[n] = [t[later]], [v_of[n][later]]
                self.pending += int(later.sum())
        if t_rows.size:
            rr.send_columns(self.entity, indexes=[time_column(t_rows)],
                            columns=rr.Scalars.columns(scalars=values), recording=self.rec)
            for i, n in enumerate(self.names):
                self.total[n] = self.total.get(n, 0) + int(np.count_nonzero(~np.isnan(values[:, i])))
            self.sent_until_s = max(self.sent_until_s, float(t_rows[-1]))

    def _series_known(self) -> bool:
        """Whether the channels buffered are all there will be: the expected ones, or a wait's worth (an
        expected channel that never comes holds nothing back for longer)."""
        if self.expected and self.expected <= set(self.t):
            return True
        blocks = [b for bs in self.t.values() for b in bs if b.size]
        return bool(blocks) and max(float(b.max()) for b in blocks) - min(float(b.min()) for b in blocks) >= PARTNER_WAIT_S

    def _cut(self, t_of: dict[str, np.ndarray]) -> float:
        """The last time that every channel not taken as missing has reached, s."""
        newest = {n: float(t.max()) for n, t in t_of.items()}
        t_all = max(newest.values())
        if self.names is not None and any(n not in newest for n in self.names):
            # a channel with nothing buffered is waited for while the others hold less than the wait
            if t_all - min(float(t.min()) for t in t_of.values()) < PARTNER_WAIT_S:
                return -np.inf
        return min(t for t in newest.values() if t >= t_all - PARTNER_WAIT_S)


def _shared_rows(names: list[str], t_of: dict[str, np.ndarray], v_of: dict[str, np.ndarray],
                 cut: float) -> tuple[np.ndarray, np.ndarray]:
    """Rows at or before ``cut``: times (r,) sorted and values (r, len(names)), NaN where a channel has no
    sample at that time. Every sample is in exactly one row: a time a channel repeats (overlapping blocks in
    a file) gets as many rows as its most repeating channel, the k-th occurrence in the k-th row."""
    due = {n: t <= cut for n, t in t_of.items()}
    t_due = {n: t_of[n][d] for n, d in due.items()}
    v_due = {n: v_of[n][d] for n, d in due.items()}
    first = next(iter(t_due.values()), np.zeros(0))
    if len(t_due) == len(names) and all(t.shape == first.shape and np.array_equal(t, first) for t in t_due.values()) \
            and (first.size < 2 or bool(np.all(first[1:] > first[:-1]))):
        return first, np.column_stack([v_due[n] for n in names])  # the usual case: one clock, in order
    keys, placed = [], []
    for i, n in enumerate(names):
        if n not in t_due or not t_due[n].size:
            continue
        order = np.argsort(t_due[n], kind="stable")
        t_sorted = t_due[n][order]
        rank = np.arange(t_sorted.size) - np.searchsorted(t_sorted, t_sorted, side="left")
        keys.append(np.column_stack([t_sorted, rank]))
        placed.append((i, v_due[n][order]))
    if not keys:
        return np.zeros(0), np.zeros((0, len(names)))
    rows, inverse = np.unique(np.concatenate(keys), axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    values = np.full((rows.shape[0], len(names)), np.nan)
    start = 0
    for i, v in placed:
        values[inverse[start:start + v.size], i] = v
        start += v.size
    return rows[:, 0].copy(), values


class TextColumn:
    """Accumulates (time, text, level) rows of a TextLog entity and sends them in columns."""

    def __init__(self, rec, entity: str) -> None:
        self.rec, self.entity = rec, entity
        self.rows: list[tuple[float, str, str]] = []

    def add(self, t_s: float, text: str, level: str) -> None:
        self.rows.append((float(t_s), text, level))

    def flush(self) -> None:
        import rerun as rr

        if not self.rows:
            return
        t, text, level = zip(*self.rows)
        rr.send_columns(self.entity, indexes=[time_column(np.array(t))],
                        columns=rr.TextLog.columns(text=list(text), level=list(level)), recording=self.rec)
        self.rows = []


class SeenSequences:
    """The sequence numbers seen on one topic, as sorted disjoint closed intervals ``[first, last]``.

    Exact membership (a duplicate anywhere in the run is recognised) in memory that grows with the number
    of gaps, not of messages: a run's sequence numbers are consecutive but for its gaps, so a day's run
    without a gap is one interval (a ``set`` of every number seen grew by about 60 B per message, some
    9 MiB per hour of a rig's 40 messages per second in a monitor left on).
    """

    __slots__ = ("starts", "ends")

    def __init__(self) -> None:
        self.starts: list[int] = []
        self.ends: list[int] = []

    def __len__(self) -> int:
        """Number of intervals held."""
        return len(self.starts)

    def add(self, seq: int) -> bool:
        """Add ``seq``; returns False if it had been seen already."""
        starts, ends = self.starts, self.ends
        if ends and seq == ends[-1] + 1:  # the usual case: the next one
            ends[-1] = seq
            return True
        i = bisect.bisect_right(starts, seq) - 1  # the interval starting at or before seq, if any
        if i >= 0 and seq <= ends[i]:
            return False
        joins_left = i >= 0 and ends[i] == seq - 1
        joins_right = i + 1 < len(starts) and starts[i + 1] == seq + 1
        if joins_left and joins_right:
            ends[i] = ends[i + 1]
            del starts[i + 1], ends[i + 1]
        elif joins_left:
            ends[i] = seq
        elif joins_right:
            starts[i + 1] = seq
        else:
            starts.insert(i + 1, seq)
            ends.insert(i + 1, seq)
        return True


class SeqTracker:
    """Per-topic sequence bookkeeping: duplicates (skipped) and gaps (reported)."""

    def __init__(self) -> None:
        self.seen: dict[str, SeenSequences] = {}
        self.last: dict[str, int] = {}

    def accept(self, topic: str, seq: int, t_s: float, summary: ReplaySummary, log: TextColumn) -> bool:
        """True for a new message; a duplicate is counted and refused, a jump in sequence logged as a gap."""
        seen = self.seen.get(topic)
        if seen is None:
            seen = self.seen[topic] = SeenSequences()
        if not seen.add(seq):
            summary.duplicates += 1
            return False
        last = self.last.get(topic)
        if last is not None and seq > last + 1:
            text = f"gap: {seq - last - 1} message(s) missing on {topic} (sequence {last + 1}..{seq - 1})"
            summary.gaps.append(text)
            log.add(t_s, text, "WARN")
        if last is None or seq > last:
            self.last[topic] = seq
        return True


def physical_values(name: str, values_v: np.ndarray, cal) -> np.ndarray:
    """A sensor channel in physical units from its volts and an ``analysis.calibration.factors.Calibration``.

    ``accelerometer``: V / sensitivity (m/s); ``strain``: factor * (V - baseline) (m).
    """
    if name == "accelerometer":
        return values_v / cal.accelerometer_sensitivity_v_per_mps
    return cal.strain_factor_m_per_v * (values_v - cal.strain_baseline_v)


@dataclass
class TruthBlock:
    """One decoded truth block: times (n,) s, modal coordinates (n, n_modes) m sqrt(kg), tip deflection (n,) m."""

    t_s: np.ndarray
    q_modal: np.ndarray
    tip_deflection_m: np.ndarray
    sample_period_s: float


class RunLogger:
    """The per-topic handlers of one run, logging into ``rec``; counts go into ``summary``.

    Parameters
    ----------
    rec : rerun.RecordingStream
    summary : ReplaySummary
        Filled as messages are handled (samples counted when sent, by :meth:`flush`).
    calibration : analysis.calibration.factors.Calibration or None
        Adds the channels in physical units.
    flush_samples : int
        Buffered samples per entity at which a column is sent without waiting for :meth:`flush`.
    error : callable
        Builds the exception raised for a malformed message (the replay's :class:`McapFileError`).
    volts : bool
        With a calibration, also log the calibrated channels in volts (default). False logs them in
        physical units only: the physical series are an exact affine function of the volts (the factors
        are in the recording's text), and logging both doubles the sensors' share of the ``.rrd``.
    """

    def __init__(self, rec, summary: ReplaySummary, calibration=None, flush_samples: int = _FLUSH_SAMPLES,
                 error: Callable[[str], Exception] = ValueError, volts: bool = True) -> None:
        self.rec, self.summary, self.cal, self.flush_samples, self.error = rec, summary, calibration, flush_samples, error
        self.keep_volts = volts or calibration is None
        self.events = TextColumn(rec, EVENTS)
        self.volts = ChannelRows(rec, SENSOR_VOLTS, sensor_series_label, flush_samples)
        self.physical_rows = ChannelRows(rec, SENSOR_PHYSICAL, physical_series_label, flush_samples)
        self.sensors: set[str] = set()
        self.late_volts: dict[str, ScalarColumn] = {}  # channels first seen after the shared rows had started
        self.late_physical: dict[str, ScalarColumn] = {}
        self.state_cols: dict[str, ScalarColumn] = {}
        self.tip: ScalarColumn | None = None
        self.seq = SeqTracker()
        self.info = None
        self.truth_modes: int | None = None
        self.truth_period_s: float | None = None
        self.handlers: dict[str, Callable[[str, str | None, Any], Any]] = {
            "sensor": self.sensor, "truth": self.truth, "state": self.state, "event": self.event, "run": self.run}

    # ---------------------------------------------------------------------------------------- handlers
    def handle(self, key: str, parsed: wire.ParsedKey, message) -> Any:
        """Dispatch one decoded message to the handler of its topic; returns what the handler returns."""
        return self.handlers[parsed.topic](key, parsed.name, message)

    def sensor(self, key: str, name: str | None, m) -> np.ndarray | None:
        """A sensor block: every sample in the rows of ``/sensors/voltage_V`` (and ``/sensors/physical``);
        returns the volts (float32, (n,)) or None for a duplicate."""
        why = invalid_reason("sensor", m, arrays=False)
        if why is not None:  # a clock that cannot be placed on the timeline: skipped, said once per key
            count = self.summary.rejected[key] = self.summary.rejected.get(key, 0) + 1
            if count == 1:
                self.events.add(0.0, f"skipped sensor block {m.sequence} on {key}: {why} (further ones are counted "
                                     "in the summary's 'rejected')", "WARN")
            return None
        if not self.seq.accept(key, int(m.sequence), m.t0_s, self.summary, self.events):
            return None
        name = str(name)
        values = np.array(m.values, dtype=np.float32)
        t = m.t0_s + np.arange(values.size) * m.sample_period_s
        calibrate = self.cal is not None and name in PHYSICAL
        log_volts = self.keep_volts or not calibrate
        if name not in self.sensors:
            self.sensors.add(name)
            if calibrate:
                self.summary.calibrated.append(name)
            if not log_volts:
                self.summary.physical_only.append(name)
            if log_volts and not self.volts.accepts(name):  # a channel that appeared late: an entity of its own
                self.late_volts[name] = ScalarColumn(self.rec, sensor_entity(name), self.flush_samples)
                _series_style(self.rec, sensor_entity(name), sensor_series_label(name))
            if calibrate and not self.physical_rows.accepts(name):
                entity = str(physical_entity(name))
                self.late_physical[name] = ScalarColumn(self.rec, entity, self.flush_samples)
                _series_style(self.rec, entity, physical_series_label(name))
        if not log_volts:
            pass
        elif name in self.late_volts:
            self.late_volts[name].add(t, values)
        else:
            self.volts.add(name, t, values)
        if calibrate:
            # rounded to float32 (24 bits, far finer than the 16-bit digitiser): float64 adds nothing but the
            # low mantissa bits' noise, which Rerun's compression cannot remove (the volts are float32 too)
            physical = physical_values(name, values.astype(np.float64), self.cal).astype(np.float32)
            if name in self.late_physical:
                self.late_physical[name].add(t, physical)
            else:
                self.physical_rows.add(name, t, physical)
        return values

    def truth(self, key: str, _name, m) -> TruthBlock | None:
        """A truth block: the tip deflection on ``/truth/tip_deflection_m``; returns the block (for the
        plate) or None for a duplicate."""
        if not self.seq.accept(key, int(m.sequence), m.t0_s, self.summary, self.events):
            return None
        n_modes = int(m.n_modes)
        tipv = np.array(m.tip_deflection_m, dtype=np.float64)
        q = np.array(m.q_modal, dtype=np.float64)
        if n_modes == 0 or q.size != tipv.size * n_modes:
            raise self.error(f"truth block {m.sequence}: q_modal has {q.size} values, expected "
                             f"{tipv.size} samples x {n_modes} modes")
        if self.truth_modes is None:
            self.truth_modes, self.truth_period_s = n_modes, float(m.sample_period_s)
            self.summary.truth_sample_period_s = self.truth_period_s
            _series_style(self.rec, TRUTH_TIP, "tip deflection (simulator truth), m")
            self.tip = ScalarColumn(self.rec, TRUTH_TIP, self.flush_samples)
        elif n_modes != self.truth_modes:
            raise self.error(f"truth block {m.sequence} has {n_modes} modes, earlier blocks {self.truth_modes}")
        t = m.t0_s + np.arange(tipv.size) * m.sample_period_s
        self.tip.add(t, tipv)
        self.summary.truth_samples += tipv.size
        return TruthBlock(t, q.reshape(tipv.size, n_modes), tipv, float(m.sample_period_s))

    def state(self, key: str, _name, m) -> bool:
        """A TunnelState: speed set and actual, angle of attack, run state (one row each)."""
        if not self.seq.accept(key, int(m.sequence), m.t_s, self.summary, self.events):
            return False
        if not self.state_cols:
            import rerun as rr

            for leaf, label in zip(_STATE_FIELDS, ("speed set point, m/s", "speed actual, m/s",
                                                   "angle of attack, deg", "run state (number)")):
                self.state_cols[leaf] = ScalarColumn(self.rec, f"{TUNNEL_ROOT}/{leaf}", self.flush_samples)
                _series_style(self.rec, f"{TUNNEL_ROOT}/{leaf}", label)
            legend = ", ".join(f"{n} = {wire.RunState.name(n)}" for n in
                               wire.RunState.numbers())
            rr.log(f"{TUNNEL_ROOT}/legend", rr.TextDocument(f"run_state: {legend}"), static=True, recording=self.rec)
        t = np.array([m.t_s])
        for leaf, value in zip(_STATE_FIELDS, (m.speed_set_mps, m.speed_mps, m.alpha_deg, float(m.run_state))):
            self.state_cols[leaf].add(t, [value])
        self.summary.state_rows += 1
        return True

    def event(self, key: str, _name, m) -> str | None:
        """An Event: a TextLog row (alarms at ERROR); returns its level, or None for a duplicate."""
        if not self.seq.accept(key, int(m.sequence), m.t_s, self.summary, self.events):
            return None
        kname = wire.EventKind.name(m.kind)
        text = f"[{kname}] {m.text}"
        if m.payload_json and m.payload_json != "{}":
            text += f"  {m.payload_json}"
        level = _LEVEL_OF_KIND.get(kname, "INFO")
        self.events.add(m.t_s, text, level)
        self.summary.events += 1
        self.summary.alarms += level == "ERROR"
        return level

    def run(self, _key: str, _name, m) -> bool:
        """The RunInfo: kept (the first one) for the plate and the recording's description."""
        if self.info is None:
            self.info = m
            self.summary.has_info = True
            names = [str(i.name) for i in m.instruments]
            self.volts.expect(n for n in names if self.keep_volts or self.cal is None or n not in PHYSICAL)
            if self.cal is not None:
                self.physical_rows.expect(n for n in names if n in PHYSICAL)
            return True
        return False

    # ---------------------------------------------------------------------------------------- sending
    def note(self, t_s: float, text: str) -> None:
        """A warning on the event log (sent with the next :meth:`flush`)."""
        self.events.add(t_s, text, "WARN")

    def flush(self, final: bool = True) -> None:
        """Send every buffered column (``final`` False: the sensor rows whose partners may still come wait);
        the summary's sample counts are of what was sent."""
        self.volts.flush(final)
        self.physical_rows.flush(final)
        for col in (*self.late_volts.values(), *self.late_physical.values()):
            col.flush()
        for name in sorted(self.sensors, key=sensor_order):
            late = self.late_volts.get(name)
            sent = late.total if late is not None else self.volts.total.get(name, 0)
            if not sent and not self.keep_volts:  # logged in physical units only
                late_phys = self.late_physical.get(name)
                sent = late_phys.total if late_phys is not None else self.physical_rows.total.get(name, 0)
            self.summary.sensor_samples[name] = sent
        self.summary.sensor_series = list(self.volts.names or [])
        self.summary.physical_series = list(self.physical_rows.names or [])
        for col in self.state_cols.values():
            col.flush()
        if self.tip is not None:
            self.tip.flush()
        self.events.flush()

    @property
    def sensors_sent_until_s(self) -> float:
        """Simulated time up to which every sensor sample handled has been sent, s (the shared rows may hold
        the newest back for their partners; a late channel's column is sent whole at every flush)."""
        return self.volts.sent_until_s if self.volts.pending else np.inf

    @property
    def has_data(self) -> bool:
        """Whether any message of the run was handled."""
        return bool(self.sensors or self.summary.state_rows or self.summary.events or self.info is not None
                    or self.truth_modes is not None)


def _series_style(rec, entity: str, name: str) -> None:
    import rerun as rr

    rr.log(entity, rr.SeriesLines(names=name), static=True, recording=rec)
