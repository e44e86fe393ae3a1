"""Random access by time to a recording's sensor samples: read a window, not the whole channel.

An hour of two 2 kHz channels is 14 million samples; an analysis that reduces one dwell at a time needs
one dwell of them at a time. :class:`SensorWindowReader` serves ``read(start_s, end_s)`` from the chunk
index of one MCAP file: only the chunks whose message time span overlaps the window (with a margin for the
blocks that started before it) are decompressed, CRC-checked (:func:`daq.recording.message_stream.iter_chunk_messages`)
and decoded, and the last few chunks' sensor blocks are kept (consecutive windows share chunks). The blocks
are filtered as :func:`daq.recording.reader.load_recording` filters them: the run's, in sequence order,
duplicates dropped, not going back in time, of the run's declared length (a malformed block is left out),
finite. Memory: a window's samples plus ``cache_chunks`` chunks, whatever the recording's length.

Use :func:`window_reader_for` to get one, or None when the file cannot be read this way (no intact chunk
index: the summary was damaged and the file scanned; more than one file; a run restarted within the file),
in which case the caller loads the channel whole.
"""

from __future__ import annotations

import mmap
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np

from daq import wire
from daq.recording.mcapfile import Damage
from daq.recording.message_stream import iter_chunk_messages, open_recording_file
from daq.recording.validation import invalid_reason

__all__ = ["SensorWindowReader", "window_reader_for"]

_MARGIN_NS = 2_000_000_000
"""Chunks up to 2 s before a window are read too: a block is logged at its first sample's time, and the
recorder may write a channel's block slightly after another channel's later one."""


class SensorWindowReader:
    """Windows of the sensor samples of one run in one MCAP file (see the module's description).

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


def window_reader_for(recording: Any, run: Any, declared_block_samples: int | None) -> SensorWindowReader | None:
    """A window reader for ``run`` of a loaded :class:`McapRecording`, or None when it cannot be used.

    It can when the recording is one file whose summary and chunk index are intact, with messages in
    chunks, and no run restarted within it (one instance per run id).
    """
    if len(recording.paths) != 1 or getattr(run, "instance", 0) != 0:
        return None
    if any(getattr(r, "instance", 0) != 0 for r in recording.runs):
        return None
    path = recording.paths[0]
    with open_recording_file(path) as (_mm, layout):
        if layout.scanned is not None or not layout.chunks or not layout.from_summary:
            return None
    return SensorWindowReader(path, layout, run.rig, run.run_id, declared_block_samples)
