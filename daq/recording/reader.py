"""Loading a recording into numpy arrays, per run and per channel: the decoding layer.

Users open recordings with :func:`analysis.open_recording` (one object: runs, channels, dwells, events, the
recorded configuration, ``to_pandas()`` / ``to_xarray()``), which is built on this module; the DAQ's own tools
(``daq info``, ``daq replay``) and whoever needs the raw blocks or the simulator's truth use it directly.

``load_recording(path)`` reads a recording (the file and, by default, its numbered segments
``<stem>.001<suffix>``...), decodes every message with the project's schema classes (:mod:`daq.wire`) and
returns a :class:`McapRecording`: one :class:`Run` per ``run_id``, holding

- ``sensors[name]`` (:class:`SensorChannel`): every block of the channel concatenated in sequence order,
  ``t_s`` (simulation time of each sample, s) and ``values_v`` (volts as digitised, float32, exact);
- ``truth`` (:class:`TruthChannel`): ``t_s``, ``q_modal`` (n, n_modes), ``tip_deflection_m``, ``speed_mps``;
- ``state`` (:class:`StateChannel`): one row per TunnelState message;
- ``events`` (list of :class:`EventRecord`), ``info`` (the RunInfo message, when recorded);
- ``gaps``: missing sequence numbers per channel (a recording that joined late starts at its first
  sequence, which is not a gap).

A message that does not decode or fails :func:`daq.recording.validation.invalid_reason` (not finite, out of bounds,
deeply nested JSON), and a block that goes back in time, is skipped with a :class:`SkippedMessageWarning`
instead of refusing the file. The recorder's ``vwt/<rig>/foreign`` and ``vwt/<rig>/rejected`` channels are
not data keys of the schema and are ignored like any channel this reader does not know.

A sensor block whose length is not the run's declared block size (the RunInfo configuration's
``instruments.daq.block_samples``, else the most common length of the run's blocks) is kept out of
``t_s``/``values_v`` and listed in the channel's ``malformed_*`` arrays: it was received (no gap), but its
samples cannot be trusted to be where its ``t0_s`` and period put them.

Per-sample times are rebuilt from each block's ``t0_s`` and ``sample_period_s``:
``t = t0_s + k * sample_period_s``, k = 0..n-1 within the block.

Every file is read through :func:`iter_messages`, which checks each chunk (sizes, decompression, CRC) and the
summary (its CRC): a damaged chunk or stretch is skipped and listed in ``McapRecording.damage``
(:class:`daq.recording.mcapfile.Damage`), never decoded and never skipped silently.
"""

from __future__ import annotations

import mmap
import warnings
from array import array
from collections import OrderedDict
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from daq import wire
from daq.wire import strict_json
from daq.recording.mcapfile import Damage, McapFileError, check_mcap_file
from daq.recording.schema_compat import check_supported, schema_support
from daq.recording.segments import existing_segments
from daq.recording.sequence import declared_block_samples, gaps_in, malformed_blocks
from daq.recording.validation import invalid_reason, nonfinite_reason
from daq.recording.message_stream import (ALL_KINDS, iter_chunk_messages, iter_messages, iter_raw_messages,
                                          open_recording_file)
from daq.recording.types import (STATE_FIELDS, EventRecord, McapRecording, Run, SensorChannel, StateChannel,
                                 TruthChannel)

__all__ = [
    "SensorChannel",
    "TruthChannel",
    "StateChannel",
    "EventRecord",
    "Run",
    "McapRecording",
    "load_recording",
    "iter_messages",
    "iter_raw_messages",
    "SkippedMessageWarning",
    "open_recording_file",
    "ALL_KINDS",
    "Damage",
    "SensorWindowReader",
    "SampleSpill",
    "SpilledWindowReader",
    "window_reader_for",
]


class SkippedMessageWarning(UserWarning):
    """A message of a recording was skipped (does not decode, invalid, or going back in time)."""


_MAX_WARNINGS_PER_FILE = 20


class _Skips:
    """Warns about the messages of one file that are skipped (the first few by name, then a count)."""

    def __init__(self, path: Path) -> None:
        self.path, self.count = path, 0

    def __call__(self, topic: str, why: str) -> None:
        self.count += 1
        if self.count <= _MAX_WARNINGS_PER_FILE:
            warnings.warn(f"{str(self.path)!r}: skipped a message on {topic}: {why}", SkippedMessageWarning,
                          stacklevel=3)

    def close(self) -> None:
        if self.count > _MAX_WARNINGS_PER_FILE:
            warnings.warn(f"{str(self.path)!r}: skipped {self.count} invalid messages in all (only the first "
                          f"{_MAX_WARNINGS_PER_FILE} named)", SkippedMessageWarning, stacklevel=3)


def _topic_of(parsed: wire.ParsedKey) -> str:
    """The key expression a parsed key came from (for the messages of the warnings)."""
    return "/".join(x for x in ("vwt", parsed.rig, parsed.topic, parsed.name) if x)


def _valid(parsed: wire.ParsedKey, m: Any, skip: _Skips) -> bool:
    """Whether a decoded message passes :func:`daq.recording.validation.invalid_reason`; warns and skips it if not."""
    why = invalid_reason(parsed.topic, m, arrays=False)  # the arrays: checked as the accumulators make them
    if why is not None:
        skip(_topic_of(parsed), why)
        return False
    return True


def _forward_only(t0_s: np.ndarray, strict: bool, topic: str) -> np.ndarray:
    """Indices of the messages (in sequence order) that do not go back in time; warns about the others."""
    if t0_s.size < 2:
        return np.arange(t0_s.size)
    before = np.maximum.accumulate(t0_s)[:-1]
    keep = np.concatenate(([True], t0_s[1:] > before if strict else t0_s[1:] >= before))
    if not keep.all():
        k = int(np.flatnonzero(~keep)[0])
        warnings.warn(f"{topic}: skipped {int((~keep).sum())} message(s) going back in time (the first at "
                      f"t = {float(t0_s[k])!r} s; time runs backwards)", SkippedMessageWarning, stacklevel=4)
    return np.flatnonzero(keep)


def _order(sequence: list[int]) -> np.ndarray:
    """Indices sorting blocks by sequence, dropping duplicates (first kept)."""
    seq = np.asarray(sequence, dtype=np.int64)
    _, first = np.unique(seq, return_index=True)  # sorted unique sequences
    return first


def _sample_times(t0_s: np.ndarray, period_s: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Every sample's time, s: block ``b``'s ``k``-th sample at ``t0_s[b] + k * period_s[b]``.

    Parameters
    ----------
    t0_s, period_s, counts : ndarray, shape (n_blocks,)
        Each block's first sample time (s), sample period (s) and number of samples.

    Returns
    -------
    ndarray, shape (counts.sum(),)
        The same IEEE operations per sample whichever path: blocks of one length and one period (a run's
        usual blocks) are one broadcast, without the sample-length index arrays the general path repeats
        (on the paper campaign's 6.8 million samples a channel, those cost most of the recording's load).
    """
    t0_s = np.asarray(t0_s, dtype=np.float64)
    period_s = np.asarray(period_s, dtype=np.float64)
    counts = np.asarray(counts, dtype=np.int64)
    if counts.size and np.all(counts == counts[0]) and np.all(period_s == period_s[0]):
        offsets = np.arange(int(counts[0]), dtype=np.int64) * period_s[0]
        return (t0_s[:, None] + offsets[None, :]).reshape(-1)
    total = int(counts.sum())
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    k = np.arange(total) - np.repeat(starts, counts)
    return np.repeat(t0_s, counts) + k * np.repeat(period_s, counts)


def _spill_error(exc: OSError) -> OSError:
    import tempfile

    return OSError(exc.errno, f"cannot write the samples' temporary file in {tempfile.gettempdir()} "
                              f"({exc.strerror or exc}): set TMPDIR to a directory with room")


class SampleSpill:
    """One channel's sensor samples written aside as they are decoded: an anonymous temporary file of float32.

    :func:`load_recording` without the samples in memory (``sensor_values=False``) appends each
    block's samples to its channel's spill (they are decoded anyway, to check that they are finite) and records where; a window
    is then read back with one ``pread`` (:class:`SpilledWindowReader`) instead of decompressing and decoding
    the file's chunks a second time. On disk: 4 B a sample (an hour of two 2 kHz channels: 58 MB); in
    memory: nothing but the page cache the kernel may reclaim. The file has no name (``tempfile.TemporaryFile``):
    it goes when it is closed or the process ends, however it ends.
    """

    def __init__(self, directory: str | Path | None = None) -> None:
        import tempfile

        try:
            self._file = tempfile.TemporaryFile(dir=directory)
        except OSError as exc:
            raise _spill_error(exc) from None
        self._fd = self._file.fileno()
        self.samples = 0

    def append(self, values: np.ndarray) -> int:
        """Write ``values`` (float32, (n,)); returns their offset, samples from the start."""
        import os

        offset = self.samples
        data = np.ascontiguousarray(values, dtype=np.float32).tobytes()
        try:
            if os.pwrite(self._fd, data, 4 * offset) != len(data):
                raise OSError(28, "short write")
        except OSError as exc:  # a full disk
            raise _spill_error(exc) from None
        self.samples += len(data) // 4
        return offset

    def read(self, offset: int, count: int) -> np.ndarray:
        """``count`` samples from ``offset`` (samples), float32 (count,)."""
        import os

        data = os.pread(self._fd, 4 * int(count), 4 * int(offset))
        if len(data) != 4 * int(count):
            raise OSError(f"sample spill: {len(data) // 4} of {count} samples at {offset}")
        return np.frombuffer(data, dtype=np.float32)

    def close(self) -> None:
        self._file.close()

    def __del__(self) -> None:
        try:
            self._file.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


class _SensorAcc:
    """One channel's blocks as read: their samples (or, with a ``spill``, where they were written in it)."""

    def __init__(self, keep_values: bool = True, spills: list[SampleSpill] | None = None) -> None:
        self.keep_values = keep_values
        self.spill = None
        if not keep_values and spills is not None:  # the channel's own: a window is then one read
            self.spill = SampleSpill()
            spills.append(self.spill)
        self.values: list[np.ndarray] = []
        # typed arrays, not lists of Python numbers: 8 B a block each, not 32 (an hour's 72,000 blocks)
        self.sizes = array("q")
        self.offsets = array("q")
        self.t0 = array("d")
        self.dt = array("d")
        self.seq = array("q")
        self.last = None

    def add(self, m) -> None:
        values = np.array(m.values, dtype=np.float32)
        why = nonfinite_reason("values", values)
        if why is not None:
            raise McapFileError(why)
        if self.keep_values:
            self.values.append(values)
        elif self.spill is not None:  # decoded once: the windows are read back from the spill, not the file
            self.offsets.append(self.spill.append(values))
        self.sizes.append(values.size)
        self.t0.append(m.t0_s)
        self.dt.append(m.sample_period_s)
        self.seq.append(m.sequence)
        self.last = m

    def lengths(self) -> np.ndarray:
        """Sample count of every block received, shape (n_blocks,)."""
        return np.array(self.sizes, dtype=np.int64)

    def build(self, name: str, topic: str, run_id: str, declared: int | None = None) -> SensorChannel:
        idx = _order(self.seq)
        idx = idx[_forward_only(np.asarray(self.t0)[idx], True, topic)]
        all_seq = np.asarray(self.seq, dtype=np.int64)[idx]
        all_t0 = np.asarray(self.t0)[idx]
        sizes = self.lengths()
        bad = malformed_blocks(sizes[idx].tolist(), declared)
        gaps = gaps_in(topic, run_id, all_seq, all_t0)  # a malformed block was received: not a gap
        bad_idx, idx = idx[bad], idx[~bad]
        values = [self.values[i] for i in idx] if self.keep_values else []
        counts = sizes[idx]
        t0 = np.asarray(self.t0)[idx]
        dt = np.asarray(self.dt)[idx] if idx.size else np.asarray(self.dt)[bad_idx][:1]
        seq = np.asarray(self.seq, dtype=np.int64)[idx]
        m = self.last
        return SensorChannel(
            name=name, t_s=_sample_times(t0, dt[: t0.size], counts) if t0.size and self.keep_values else np.zeros(0),
            values_v=np.concatenate(values) if values else np.zeros(0, np.float32),
            sample_period_s=float(dt[0]), unit=m.unit, range_min_v=m.range_min_v, range_max_v=m.range_max_v,
            resolution_v=m.resolution_v, bits=int(m.bits), sequence=seq, block_t0_s=t0, block_samples=counts,
            sample_periods_s=dt[: t0.size], gaps=gaps,
            malformed_sequence=np.asarray(self.seq, dtype=np.int64)[bad_idx],
            malformed_t0_s=np.asarray(self.t0, dtype=np.float64)[bad_idx],
            malformed_samples=sizes[bad_idx],
            declared_block_samples=declared,
            block_offsets=np.asarray(self.offsets, dtype=np.int64)[idx] if self.spill is not None else None,
            spill=self.spill)


class _TruthAcc:
    def __init__(self) -> None:
        self.q: list[np.ndarray] = []
        self.tip: list[np.ndarray] = []
        self.speed: list[np.ndarray] = []
        self.t0: list[float] = []
        self.dt: list[float] = []
        self.seq: list[int] = []
        self.n_modes: int | None = None

    def add(self, m) -> None:
        n_modes = int(m.n_modes)
        if self.n_modes is None:
            self.n_modes = n_modes
        elif n_modes != self.n_modes:
            raise McapFileError(f"truth block {m.sequence} has {n_modes} modes, earlier blocks {self.n_modes}")
        q = np.array(m.q_modal, dtype=np.float64)
        tip = np.array(m.tip_deflection_m, dtype=np.float64)
        if n_modes == 0 or q.size != tip.size * n_modes:
            raise McapFileError(f"truth block {m.sequence}: q_modal has {q.size} values, expected "
                                f"{tip.size} samples x {n_modes} modes")
        speed = np.array(m.speed_mps, dtype=np.float64)
        why = (nonfinite_reason("q_modal", q) or nonfinite_reason("tip_deflection_m", tip)
               or nonfinite_reason("speed_mps", speed))
        if why is not None:
            raise McapFileError(why)
        self.q.append(q.reshape(tip.size, n_modes))
        self.tip.append(tip)
        self.speed.append(speed)
        self.t0.append(m.t0_s)
        self.dt.append(m.sample_period_s)
        self.seq.append(m.sequence)

    def build(self, topic: str, run_id: str) -> TruthChannel:
        idx = _order(self.seq)
        idx = idx[_forward_only(np.asarray(self.t0)[idx], True, topic)]
        counts = np.array([self.tip[i].size for i in idx], dtype=np.int64)
        t0 = np.asarray(self.t0)[idx]
        dt = np.asarray(self.dt)[idx]
        seq = np.asarray(self.seq, dtype=np.int64)[idx]
        return TruthChannel(
            t_s=_sample_times(t0, dt, counts), q_modal=np.concatenate([self.q[i] for i in idx]),
            tip_deflection_m=np.concatenate([self.tip[i] for i in idx]),
            speed_mps=np.concatenate([self.speed[i] for i in idx]), sample_period_s=float(dt[0]),
            sequence=seq, block_t0_s=t0, gaps=gaps_in(topic, run_id, seq, t0))


class _StateAcc:
    _FIELDS = 11

    def __init__(self) -> None:
        self.rows = array("d")  # the rows' 11 numbers each, flat: 88 B a row (a list of tuples took ~400)

    def add(self, m) -> None:
        self.rows.extend((m.sequence, m.t_s, m.speed_set_mps, m.speed_mps, m.alpha_deg, m.air_density_kg_m3,
                          m.turbulence_intensity, m.turbulence_length_scale_m, m.run_state, m.segment_id,
                          float(m.estop_latched)))

    def build(self, topic: str, run_id: str) -> StateChannel:
        a = np.frombuffer(self.rows, dtype=np.float64).reshape(-1, self._FIELDS).copy()
        seq = a[:, 0].astype(np.int64)
        idx = _order(seq.tolist())
        idx = idx[_forward_only(a[idx, 1], False, topic)]
        a, seq = a[idx], seq[idx]
        cols = {name: a[:, i + 1] for i, name in enumerate(STATE_FIELDS)}
        return StateChannel(**cols, run_state=a[:, 8].astype(np.int64), segment_id=a[:, 9].astype(np.int64),
                            sequence=seq, gaps=gaps_in(topic, run_id, seq, cols["t_s"]), estop_latched=a[:, 10] != 0.0)


def _payload(text: str) -> dict[str, Any]:
    if not text:
        return {}
    try:
        obj = strict_json.loads_bounded(text, "event payload")
    except strict_json.JsonInputError:
        return {"_unparsed": text}
    return obj if isinstance(obj, dict) else {"_value": obj}


def _unique_in_sequence_order(events: list) -> list:
    """The events sorted by sequence number (stable), each sequence number kept once (the first)."""
    order = np.argsort([e.sequence for e in events], kind="stable")
    seen: set[int] = set()
    unique = []
    for e in (events[i] for i in order):
        if e.sequence not in seen:
            seen.add(e.sequence)
            unique.append(e)
    return unique


class _RunAccumulator:
    """Collects the decoded messages of a recording per (rig, run_id, instance) and builds the runs."""

    def __init__(self, include_truth: bool, sensor_values: bool = True, spills: list[SampleSpill] | None = None
                 ) -> None:
        self.include_truth = include_truth
        self.sensor_values = sensor_values
        self.spills = spills
        self.runs: dict[tuple[str, str, int], Run] = {}
        self.sensors: dict[tuple[str, str, int, str], _SensorAcc] = {}
        self.truths: dict[tuple[str, str, int], _TruthAcc] = {}
        self.states: dict[tuple[str, str, int], _StateAcc] = {}
        self.instance: dict[tuple[str, str], int] = {}  # (rig, run_id) -> restarts seen (run_restart metadata)

    def restart(self, rig: str, run_id: str) -> None:
        """A segment's ``run_restart`` metadata: later messages of that run belong to a new instance."""
        self.instance[(rig, run_id)] = self.instance.get((rig, run_id), 0) + 1

    def add(self, parsed: wire.ParsedKey, m: Any) -> None:
        """Account one decoded message of topic kind ``parsed.topic``."""
        kind = parsed.topic
        rk = (parsed.rig, m.run_id, self.instance.get((parsed.rig, m.run_id), 0))
        r = self.runs.get(rk)
        if r is None:
            r = self.runs[rk] = Run(rig=rk[0], run_id=rk[1], instance=rk[2])
        if kind == "sensor":
            key = (*rk, parsed.name or "")
            acc = self.sensors.get(key)
            if acc is None:
                acc = self.sensors[key] = _SensorAcc(self.sensor_values, self.spills)
            acc.add(m)
        elif kind == "truth":
            tacc = self.truths.get(rk)
            if tacc is None:
                tacc = self.truths[rk] = _TruthAcc()
            tacc.add(m)
        elif kind == "state":
            sacc = self.states.get(rk)
            if sacc is None:
                sacc = self.states[rk] = _StateAcc()
            sacc.add(m)
        elif kind == "event":
            r.events.append(EventRecord(t_s=m.t_s, kind=wire.EventKind.name(m.kind), text=m.text,
                                        payload=_payload(m.payload_json), sequence=int(m.sequence)))
        elif kind == "run" and r.info is None:
            r.info = m

    def declared_block_samples(self, rk: tuple[str, str, int]) -> int | None:
        """The run's declared sensor block size (its RunInfo's configuration, else its most common block)."""
        info = self.runs[rk].info
        lengths = [acc.lengths() for key, acc in self.sensors.items() if key[:3] == rk]
        return declared_block_samples(getattr(info, "config_toml", None),
                                      np.concatenate(lengths) if lengths else np.zeros(0, np.int64))

    def build(self) -> list[Run]:
        declared = {rk: self.declared_block_samples(rk) for rk in self.runs}
        for (rig, run_id, inst, name), acc in self.sensors.items():
            self.runs[(rig, run_id, inst)].sensors[name] = acc.build(name, wire.sensor_key(rig, name), run_id,
                                                                     declared[(rig, run_id, inst)])
        for (rig, run_id, inst), tacc in self.truths.items():
            self.runs[(rig, run_id, inst)].truth = tacc.build(wire.truth_key(rig), run_id)
        for (rig, run_id, inst), sacc in self.states.items():
            self.runs[(rig, run_id, inst)].state = sacc.build(wire.state_key(rig), run_id)
        for r in self.runs.values():
            r.events = _unique_in_sequence_order(r.events)
            r.sensors = dict(sorted(r.sensors.items()))
        return list(self.runs.values())


def _recording_paths(path: str | Path | Iterable[str | Path], segments: bool) -> list[Path]:
    if isinstance(path, (str, Path)):
        first = check_mcap_file(path)
        paths = existing_segments(first) if segments else [first]
        return paths if first in paths else [first]
    return [Path(p) for p in path]


def _load_file(p: Path, acc: _RunAccumulator, metadata: list[tuple[str, dict[str, str]]],
               damage: list[Damage]) -> None:
    """Read one file of a recording into ``acc`` (its metadata into ``metadata``, its damage into ``damage``)."""
    decode = ALL_KINDS if acc.include_truth else ALL_KINDS - {"truth"}
    with open_recording_file(p) as (mm, layout):
        damage += layout.damage
        check_supported(schema_support(layout), p)  # a newer wire schema: refused, see docs/RECORDING_FORMAT.md
        file_metadata = [(m.name, dict(m.metadata)) for m in layout.metadata]
        metadata += file_metadata
        for name, d in file_metadata:
            if name == "run_restart":  # this segment starts a new instance of that run
                acc.restart(d.get("rig", ""), d.get("run_id", ""))
        skip = _Skips(p)
        for parsed, message, _log_ns in iter_messages(p, decode, damage, layout, mm, skip=skip):
            if message is None or not _valid(parsed, message, skip):
                continue
            try:
                acc.add(parsed, message)
            except McapFileError as exc:  # non-finite samples, a truth block's mode count unlike its run's
                skip(_topic_of(parsed), str(exc))
        skip.close()


def load_recording(path: str | Path | Iterable[str | Path], segments: bool = True,
                   include_truth: bool = True, sensor_values: bool = True) -> McapRecording:
    """Load a recording into numpy arrays.

    Parameters
    ----------
    path : path or iterable of paths
        The recording's (first) file, or an explicit list of files.
    segments : bool
        With a single path, also read its numbered segments (``<stem>.001<suffix>``, ...).
    include_truth : bool
        Decode the truth channel (skip it to load faster when only the instruments matter).
    sensor_values : bool
        Keep the sensor samples. False keeps only each channel's block accounting (sequence, ``block_t0_s``,
        ``block_samples``, periods, gaps, malformed blocks; ``t_s`` and ``values_v`` empty) in memory, and
        writes the samples, as they are decoded, to a temporary file per channel (``SensorChannel.spill``, a
        :class:`SampleSpill`; 4 B a sample on disk, deleted with the recording): memory that does not grow
        with the samples, for a reader that then reads windows of samples on demand (:func:`window_reader_for`)
        without decoding the file a second time.

    Returns
    -------
    McapRecording
        With ``damage``: every damaged stretch that was skipped (a chunk whose CRC does not match, a
        damaged summary, a message that does not decode); the channels then show the matching gaps.

    Raises
    ------
    McapFileError
        A missing, garbage or truncated file (the message says to run ``daq recover``), or a truth
        block whose shape is inconsistent.
    daq.recording.schema_compat.UnsupportedSchemaError
        (a McapFileError) The file was written with a newer wire schema than this reader's.
    """
    paths = _recording_paths(path, segments)
    spills: list[SampleSpill] | None = None if sensor_values else []
    acc = _RunAccumulator(include_truth, sensor_values, spills)
    metadata: list[tuple[str, dict[str, str]]] = []
    damage: list[Damage] = []
    try:
        for p in paths:
            _load_file(p, acc, metadata, damage)
        runs = acc.build()
    except BaseException:
        for spill in spills or ():
            spill.close()
        raise
    return McapRecording(paths=paths, runs=runs, metadata=metadata, damage=damage, spill=spills)


# ---------------------------------------------------------------------------------------- windows by time
# Random access by time to a recording's sensor samples: read a window, not the whole channel.
#
# An hour of two 2 kHz channels is 14 million samples; an analysis that reduces one dwell at a time needs
# one dwell of them at a time. :class:`SensorWindowReader` serves ``read(start_s, end_s)`` from the chunk
# index of one MCAP file: only the chunks whose message time span overlaps the window (with a margin for the
# blocks that started before it) are decompressed, CRC-checked (:func:`daq.recording.message_stream.iter_chunk_messages`)
# and decoded, and the last few chunks' sensor blocks are kept (consecutive windows share chunks). The blocks
# are filtered as :func:`daq.recording.reader.load_recording` filters them: the run's, in sequence order,
# duplicates dropped, not going back in time, of the run's declared length (a malformed block is left out),
# finite. Memory: a window's samples plus ``cache_chunks`` chunks, whatever the recording's length.
#
# Use :func:`window_reader_for` to get one, or None when the file cannot be read this way (no intact chunk
# index: the summary was damaged and the file scanned; more than one file; a run restarted within the file),
# in which case the caller loads the channel whole.


_MARGIN_NS = 2_000_000_000
"""Chunks up to 2 s before a window are read too: a block is logged at its first sample's time, and the
recorder may write a channel's block slightly after another channel's later one."""


class SensorWindowReader:
    """Windows of the sensor samples of one run in one MCAP file (see the comment above: random access by time).

    Parameters
    ----------
    path : path
        The MCAP file (one file; its layout must have an intact chunk index).
    layout : McapLayout
        Its layout (:func:`daq.recording.message_stream.open_recording_file`).
    rig, run_id : str
        The run whose blocks are read.
    declared_block_samples : int or None
        The run's block size: blocks of another length are left out (None: none is).
    cache_chunks : int
        Chunks whose decoded sensor blocks are kept between reads.
    """

    def __init__(self, path: str | Path, layout: Any, rig: str, run_id: str,
                 declared_block_samples: int | None = None, cache_chunks: int = 3) -> None:
        self.path = Path(path)
        self._layout = layout
        self.rig, self.run_id = rig, run_id
        self.declared = declared_block_samples
        self._cache: OrderedDict[int, dict[str, list[tuple[int, float, float, np.ndarray]]]] = OrderedDict()
        self._cache_chunks = max(1, int(cache_chunks))
        self.chunks_decoded = 0

    def _chunk_blocks(self, buf: Any, ref: Any) -> dict[str, list[tuple[int, float, float, np.ndarray]]]:
        """The run's sensor blocks of one chunk per channel name: (sequence, t0_s, period_s, values float32)."""
        hit = self._cache.get(ref.offset)
        if hit is not None:
            self._cache.move_to_end(ref.offset)
            return hit
        out: dict[str, list[tuple[int, float, float, np.ndarray]]] = {}
        prefix = f"vwt/{self.rig}/sensor/"
        damage: list[Damage] = []  # already reported by the full pass over the file
        for topic, data, _log_ns, _pub_ns, _seq in iter_chunk_messages(buf, self._layout, [ref], damage):
            if not topic.startswith(prefix):
                continue
            try:
                m = wire.SensorBlock.FromString(data)
            except Exception:  # noqa: BLE001 - reported by the full pass; a window leaves it out
                continue
            if m.run_id != self.run_id or invalid_reason("sensor", m, arrays=False) is not None:
                continue
            values = np.array(m.values, dtype=np.float32)
            if not np.all(np.isfinite(values)) or not (np.isfinite(m.t0_s) and m.sample_period_s > 0):
                continue
            out.setdefault(topic[len(prefix):], []).append((int(m.sequence), float(m.t0_s),
                                                            float(m.sample_period_s), values))
        self.chunks_decoded += 1
        self._cache[ref.offset] = out
        while len(self._cache) > self._cache_chunks:
            self._cache.popitem(last=False)
        return out

    def read(self, channel: str, start_s: float, end_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The samples of ``channel`` with ``start_s <= t < end_s``.

        Returns
        -------
        t_s : ndarray, shape (n,), float64
            Sample times, s (``t0_s + k * sample_period_s`` of each block, as the full reader computes them).
        values_v : ndarray, shape (n,), float32
            The samples as digitised.
        """
        lo = int(np.floor(start_s * 1e9)) - _MARGIN_NS
        hi = int(np.ceil(end_s * 1e9)) + _MARGIN_NS
        refs = [r for r in self._layout.chunks if r.end_ns >= lo and r.start_ns <= hi]
        blocks: list[tuple[int, float, float, np.ndarray]] = []
        with open(self.path, "rb") as f:
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
            try:
                for ref in refs:
                    blocks += self._chunk_blocks(buf, ref).get(channel, [])
            finally:
                buf.close()
        if not blocks:
            return np.zeros(0), np.zeros(0, np.float32)
        blocks.sort(key=lambda b: b[0])
        kept, seen, latest = [], set(), -np.inf
        for b in blocks:
            if b[0] in seen or b[1] <= latest:  # a duplicate, or going back in time (the reader drops it too)
                continue
            seen.add(b[0])
            latest = b[1]
            if self.declared is not None and b[3].size != self.declared:
                continue
            if b[1] + b[3].size * b[2] <= start_s or b[1] >= end_s:
                continue
            kept.append(b)
        if not kept:
            return np.zeros(0), np.zeros(0, np.float32)
        t = np.concatenate([b[1] + np.arange(b[3].size, dtype=np.int64) * b[2] for b in kept])
        v = np.concatenate([b[3] for b in kept])
        i0, i1 = np.searchsorted(t, [start_s, end_s], side="left")
        return t[i0:i1], v[i0:i1]


class SpilledWindowReader:
    """Windows of the sensor samples of one run loaded without them (``load_recording(..., sensor_values=False)``),
    read back from each channel's :class:`SampleSpill`: the blocks of the run's accounting (the very blocks,
    filtered as :func:`load_recording` filters them, whose samples a full load holds) that overlap the
    window, with their times rebuilt as the full load rebuilds them. No chunk is decompressed or decoded again.

    Parameters
    ----------
    run : Run
        The run (its channels' ``block_offsets`` point into their ``spill``).
    """

    def __init__(self, run: Any) -> None:
        self.run = run
        self.rig, self.run_id = run.rig, run.run_id
        self.reads = 0

    def read(self, channel: str, start_s: float, end_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The samples of ``channel`` with ``start_s <= t < end_s``: ``t_s`` (n,) float64 s, ``values_v``
        (n,) float32, as :meth:`SensorWindowReader.read`."""
        ch = self.run.sensors.get(channel)
        self.reads += 1
        if ch is None or ch.spill is None or ch.block_offsets is None or not ch.block_t0_s.size:
            return np.zeros(0), np.zeros(0, np.float32)
        t0, counts, dt, off = ch.block_t0_s, ch.block_samples, ch.sample_periods_s, ch.block_offsets
        hi = int(np.searchsorted(t0, end_s, side="left"))  # t0 increases (blocks going back are left out)
        sel = np.flatnonzero(t0[:hi] + counts[:hi] * dt[:hi] > start_s)
        if not sel.size:
            return np.zeros(0), np.zeros(0, np.float32)
        o, n = off[sel], counts[sel]
        if np.all(o[1:] == o[:-1] + n[:-1]):  # the usual case: the blocks' samples are consecutive in the spill
            v = ch.spill.read(int(o[0]), int(n.sum()))
        else:
            v = np.concatenate([ch.spill.read(int(a), int(b)) for a, b in zip(o, n)])
        t = _sample_times(t0[sel], dt[sel], n)
        i0, i1 = np.searchsorted(t, [start_s, end_s], side="left")
        return t[i0:i1], v[i0:i1]


def window_reader_for(recording: Any, run: Any, declared_block_samples: int | None
                      ) -> SpilledWindowReader | SensorWindowReader | None:
    """A window reader for ``run`` of a loaded :class:`McapRecording`, or None when it cannot be used.

    A recording loaded without its samples has them in its spill: a :class:`SpilledWindowReader`, for any
    recording (segments, restarted runs, a scanned file alike). Otherwise a :class:`SensorWindowReader` of
    the file, when the recording is one file whose summary and chunk index are intact, with messages in
    chunks, and no run restarted within it (one instance per run id).
    """
    if getattr(recording, "spill", None) is not None:
        return SpilledWindowReader(run)
    if len(recording.paths) != 1 or getattr(run, "instance", 0) != 0:
        return None
    if any(getattr(r, "instance", 0) != 0 for r in recording.runs):
        return None
    path = recording.paths[0]
    with open_recording_file(path) as (_mm, layout):
        if layout.scanned is not None or not layout.chunks or not layout.from_summary:
            return None
    return SensorWindowReader(path, layout, run.rig, run.run_id, declared_block_samples)
