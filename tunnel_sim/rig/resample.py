"""Streaming resampler from the speed-dependent aerodynamic step to the fixed DAQ clock.

The aeroelastic stepper produces the state ``(q, qdot)`` at times ``t_0 < t_1 < ...`` spaced by
``dt = d / U`` (0.49 ms at 52 m/s, 2.5 ms at 10 m/s; it changes with the speed). The DAQ samples at
``t_j = t_start + j / fs``. On each interval ``[t_a, t_b]`` the resampler builds the cubic Hermite
interpolant of ``q`` from the end values and slopes ``(q_a, qdot_a, q_b, qdot_b)``: it is exact for a cubic,
and for a smooth signal its error is bounded by ``h^4 max|q''''| / 384`` (value) and
``sqrt(3) h^3 max|q''''| / 216`` (its derivative, the velocity), ``h = t_b - t_a``.

Streaming: the last aero point is kept between calls; each DAQ index ``j`` is produced exactly once, in the
call whose new states first reach ``t_j`` (``t_a < t_j <= t_b``), whatever the step sizes are. The DAQ times
are computed from the integer index (``t_start + j / fs``), so they do not accumulate rounding.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["hermite_cubic", "ResampledBlock", "DaqResampler"]


def hermite_cubic(
    t_a: NDArray[np.float64],
    t_b: NDArray[np.float64],
    q_a: NDArray[np.float64],
    qdot_a: NDArray[np.float64],
    q_b: NDArray[np.float64],
    qdot_b: NDArray[np.float64],
    t: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cubic Hermite interpolant and its derivative at ``t`` in ``[t_a, t_b]``.

    Parameters
    ----------
    t_a, t_b : ndarray, shape (m,)
        Interval ends for each output time, s.
    q_a, qdot_a, q_b, qdot_b : ndarray, shape (m, n)
        Values and time derivatives at the ends.
    t : ndarray, shape (m,)
        Output times, s.

    Returns
    -------
    q, qdot : ndarray, shape (m, n)
        Interpolated value and its time derivative.
    """
    h = (t_b - t_a)[:, None]
    s = ((t - t_a)[:, None]) / h
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = s3 - 2.0 * s2 + s
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = s3 - s2
    q = h00 * q_a + h10 * h * qdot_a + h01 * q_b + h11 * h * qdot_b
    d00 = (6.0 * s2 - 6.0 * s) / h
    d10 = 3.0 * s2 - 4.0 * s + 1.0
    d01 = -d00
    d11 = 3.0 * s2 - 2.0 * s
    qdot = d00 * q_a + d10 * qdot_a + d01 * q_b + d11 * qdot_b
    return q, qdot


class ResampledBlock(NamedTuple):
    """DAQ samples produced by one call of :meth:`DaqResampler.push`.

    Attributes
    ----------
    first_index : int
        DAQ index j of the first sample (``t = t_start + j / fs``).
    times_s : ndarray, shape (m,)
        Sample times, s.
    q : ndarray, shape (m, n)
        Interpolated state (e.g. modal coordinates).
    qdot : ndarray, shape (m, n)
        Interpolated time derivative.
    """

    first_index: int
    times_s: NDArray[np.float64]
    q: NDArray[np.float64]
    qdot: NDArray[np.float64]


class DaqResampler:
    """Streaming cubic-Hermite resampler from aerodynamic steps to the DAQ clock.

    Parameters
    ----------
    sample_rate_hz : float
        DAQ rate fs, Hz.
    start_time_s : float
        Time of DAQ sample j = 0, s. It must not precede the first aero state pushed.
    n_states : int
        Number of columns n of q (e.g. the number of modes).
    """

    def __init__(self, sample_rate_hz: float, start_time_s: float, n_states: int) -> None:
        if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
            raise ValueError(f"resample: sample_rate_hz must be positive, got {sample_rate_hz!r}")
        if not math.isfinite(start_time_s):
            raise ValueError(f"resample: start_time_s must be finite, got {start_time_s!r}")
        if isinstance(n_states, bool) or not isinstance(n_states, (int, np.integer)) or n_states < 1:
            raise ValueError(f"resample: n_states must be a positive integer, got {n_states!r}")
        self.sample_rate_hz = float(sample_rate_hz)
        self.start_time_s = float(start_time_s)
        self.n_states = int(n_states)
        self._next_index = 0
        self._last: tuple[float, NDArray[np.float64], NDArray[np.float64]] | None = None

    @property
    def next_index(self) -> int:
        """DAQ index of the next sample to be produced."""
        return self._next_index

    def _index_after(self, t: float) -> int:
        """Smallest DAQ index j with t_j > t (integer arithmetic, corrected for rounding)."""
        j = int(math.floor((t - self.start_time_s) * self.sample_rate_hz)) + 1
        j = max(j, 0)
        while j > 0 and self.start_time_s + (j - 1) / self.sample_rate_hz > t:
            j -= 1
        while self.start_time_s + j / self.sample_rate_hz <= t:
            j += 1
        return j

    def push(self, times_s: ArrayLike, q: ArrayLike, qdot: ArrayLike) -> ResampledBlock:
        """Add new aerodynamic states and return the DAQ samples they complete.

        Parameters
        ----------
        times_s : array_like, shape (k,)
            Times of the new states, s, strictly increasing and after the last state pushed.
        q, qdot : array_like, shape (k, n)
            State and its time derivative at those times (shape (n,) is accepted for k = 1).

        Returns
        -------
        ResampledBlock
            Samples with index ``next_index ..`` whose times lie up to the last new state (possibly none).
        """
        n = self.n_states
        t = np.asarray(times_s, dtype=float).reshape(-1)
        k = t.size
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qdot, dtype=float)
        if k and q.ndim == 1:
            q = q.reshape(1, -1) if k == 1 else q
        if k and qd.ndim == 1:
            qd = qd.reshape(1, -1) if k == 1 else qd
        if q.shape != (k, n) or qd.shape != (k, n):
            raise ValueError(
                f"resample: expected times (k,), q and qdot (k, {n}); got {np.shape(times_s)}, "
                f"{np.shape(q)}, {np.shape(qd)}"
            )
        first = self._next_index
        if k == 0:
            return ResampledBlock(first, np.empty(0), np.empty((0, n)), np.empty((0, n)))
        # a sum of finite values is finite unless it overflows (then the element-wise check decides)
        if not math.isfinite(float(t.sum()) + float(q.sum()) + float(qd.sum())) and not (
                np.isfinite(t).all() and np.isfinite(q).all() and np.isfinite(qd).all()):
            raise ValueError("resample: times, q and qdot must be finite")
        last = self._last
        if last is None:
            if self.start_time_s < t[0]:
                raise ValueError(
                    f"resample: the DAQ starts at {self.start_time_s:g} s, before the first state at {t[0]:g} s"
                )
            if not _strictly_increasing(t):
                raise ValueError("resample: state times must be strictly increasing")
        else:
            if t[0] <= last[0] or not _strictly_increasing(t):
                raise ValueError("resample: state times must be strictly increasing (and after the last state pushed)")
        t_end = float(t[-1])
        j_end = self._index_after(t_end)
        self._last = (t_end, q[-1].copy(), qd[-1].copy())
        if j_end <= first:
            return ResampledBlock(first, np.empty(0), np.empty((0, n)), np.empty((0, n)))
        self._next_index = j_end
        tj = self.start_time_s + np.arange(first, j_end) / self.sample_rate_hz
        if last is None:
            if k == 1:  # the DAQ start coincides with the single first state
                return ResampledBlock(first, tj, np.repeat(q, tj.size, axis=0), np.repeat(qd, tj.size, axis=0))
            t_all, q_all, qd_all = t, np.ascontiguousarray(q), np.ascontiguousarray(qd)
        else:
            t_all = np.empty(k + 1)
            t_all[0] = last[0]
            t_all[1:] = t
            q_all = np.empty((k + 1, n))
            q_all[0] = last[1]
            q_all[1:] = q
            qd_all = np.empty((k + 1, n))
            qd_all[0] = last[2]
            qd_all[1:] = qd
        # Interval i: t_all[i] < t_j <= t_all[i+1] (the very first sample may sit on t_all[0]). Each
        # sample is evaluated with the same scalar-weight arithmetic whatever the batch, so the output is
        # bitwise independent of how the states are pushed.
        qj = np.empty((tj.size, n))
        qdj = np.empty((tj.size, n))
        _hermite_into(tj, t_all, q_all, qd_all, qj, qdj)
        return ResampledBlock(first, tj, qj, qdj)


@numba.njit(cache=True)
def _strictly_increasing(t: NDArray[np.float64]) -> bool:
    """``(np.diff(t) > 0).all()`` in one pass (True for fewer than two times)."""
    for i in range(1, t.shape[0]):
        if not t[i] > t[i - 1]:
            return False
    return True


@numba.njit(cache=True)
def _hermite_into(t: NDArray[np.float64], t_knots: NDArray[np.float64], q_knots: NDArray[np.float64],
                  qd_knots: NDArray[np.float64], q_out: NDArray[np.float64], qd_out: NDArray[np.float64]) -> None:
    """Cubic Hermite value and slope at the increasing times ``t`` (m,) from the knots (K,), (K, n), in place.

    Sample r lies in the interval ``i`` with ``t_knots[i] < t[r] <= t_knots[i + 1]`` (clipped to the first
    and last interval). The weights are computed per sample in IEEE arithmetic element by element (compiled
    without fast-math); a time on an interval end returns the end's values exactly (the later end wins).
    """
    n_knots = t_knots.shape[0]
    n = q_out.shape[1]
    i = 0
    for r in range(t.shape[0]):
        tr = t[r]
        while i < n_knots - 2 and t_knots[i + 1] < tr:
            i += 1
        t_a = t_knots[i]
        t_b = t_knots[i + 1]
        h = t_b - t_a
        u = (tr - t_a) / (t_b - t_a)
        u2 = u * u
        u3 = u2 * u
        w_qa = 2.0 * u3 - 3.0 * u2 + 1.0
        w_qda = (u3 - 2.0 * u2 + u) * h
        w_qb = -2.0 * u3 + 3.0 * u2
        w_qdb = (u3 - u2) * h
        d0 = (6.0 * u2 - 6.0 * u) / h
        d_qda = 3.0 * u2 - 4.0 * u + 1.0
        d_qdb = 3.0 * u2 - 2.0 * u
        if tr == t_b:
            for c in range(n):
                q_out[r, c] = q_knots[i + 1, c]
                qd_out[r, c] = qd_knots[i + 1, c]
        elif tr == t_a:
            for c in range(n):
                q_out[r, c] = q_knots[i, c]
                qd_out[r, c] = qd_knots[i, c]
        else:
            for c in range(n):
                qa = q_knots[i, c]
                qda = qd_knots[i, c]
                qb = q_knots[i + 1, c]
                qdb = qd_knots[i + 1, c]
                q_out[r, c] = w_qa * qa + w_qda * qda + w_qb * qb + w_qdb * qdb
                qd_out[r, c] = d0 * (qa - qb) + d_qda * qda + d_qdb * qdb
