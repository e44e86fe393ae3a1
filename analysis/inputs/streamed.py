"""A sensor channel of a recording read window by window: the analysis' memory bounded by one dwell.

:class:`StreamedSignal` stands where a :class:`~analysis.inputs.recording.Signal` of the whole channel would:
the per-dwell analysis only ever asks a channel for ``between(start_s, end_s)`` (a dwell with its
integration margin, a wind-off stretch), and each such call reads that window from the samples the load
spilled to a temporary file as it decoded them (:class:`daq.recording.reader.SpilledWindowReader`), reduces
to a plain :class:`Signal` of float64 values (the processing's precision; the file's float32 samples are
exact in it) and is dropped after use; the last
few windows are kept, since a dwell's window is asked for more than once. The peak memory is then a dwell's
samples, independent of the recording's length.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np

from analysis.inputs.recording import Signal

__all__ = ["StreamedSignal"]


class StreamedSignal:
    """One channel of a recording, read from its file one window at a time.

    Parameters
    ----------
    reader : daq.recording.reader.SpilledWindowReader or daq.recording.reader.SensorWindowReader
        Reads ``(t_s, values_v)`` of a channel over a window.
    channel : str
        Channel name in the recording (``accelerometer``, ``strain``).
    units : str
    name : str
    full_scale_v : float or None
        As :class:`Signal`'s.
    sample_period_s : float
        The channel's sample period, s.
    span_s : (float, float)
        First and last sample time, s.
    cache_windows : int
        Windows kept after they are read.
    """

    def __init__(self, reader: Any, channel: str, units: str, name: str, full_scale_v: float | None,
                 sample_period_s: float, span_s: tuple[float, float], cache_windows: int = 4) -> None:
        self.reader, self.channel = reader, channel
        self.units, self.name, self.full_scale_v = units, name, full_scale_v
        self.sample_period_s = float(sample_period_s)
        self.span_s = (float(span_s[0]), float(span_s[1]))
        self._cache: OrderedDict[tuple[float, float], Signal] = OrderedDict()
        self._cache_windows = max(1, int(cache_windows))
        self.windows_read = 0

    @property
    def sample_rate_hz(self) -> float:
        """1 / sample period, Hz."""
        return 1.0 / self.sample_period_s

    def between(self, start_s: float, end_s: float) -> Signal:
        """The samples with ``start_s <= t < end_s``, read from the file (as :meth:`Signal.between`)."""
        key = (float(start_s), float(end_s))
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        t, v = self.reader.read(self.channel, key[0], key[1])
        sig = Signal(np.asarray(t, dtype=float), np.asarray(v, dtype=float), self.units, self.name, self.full_scale_v)
        self.windows_read += 1
        self._cache[key] = sig
        while len(self._cache) > self._cache_windows:
            self._cache.popitem(last=False)
        return sig
