"""The instruments' per-sample loops, compiled (numba): the AC coupling's filter, the strain gauge's
drift and the digitiser.

:mod:`tunnel_sim.rig.instruments` calls them once per DAQ block. Each loop does, sample by sample, the
arithmetic of the NumPy/SciPy expression it replaces, in the same order and without fast-math, so the
outputs are the same bits (the tests compare them with those expressions); what they save is the dozen
array passes and calls a 200-sample block cost between the node's marches. Arrays in, arrays out.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["first_order_filter", "random_walk", "quantise"]


@numba.njit(cache=True)
def first_order_filter(b0: float, b1: float, a1: float, x: NDArray[np.float64], z: float,
                       y: NDArray[np.float64]) -> float:
    """``y = lfilter([b0, b1], [1, a1], x, zi=[z])``, in place; returns the final state.

    Parameters
    ----------
    b0, b1 : float
        Numerator of ``(b0 + b1 z^-1) / (1 + a1 z^-1)``.
    a1 : float
        Denominator coefficient (the leading one is 1).
    x : ndarray, shape (k,)
        Input samples.
    z : float
        State before the first sample (``zi[0]`` of :func:`scipy.signal.lfilter`).
    y : ndarray, shape (k,)
        Output, filled.

    Returns
    -------
    float
        State after the last sample (``zf[0]``).

    Notes
    -----
    Direct form II transposed, as SciPy computes it: ``y_k = z + b0 x_k``, then ``z = x_k b1 - y_k a1``.
    """
    for k in range(x.shape[0]):
        xk = x[k]
        yk = z + b0 * xk
        z = xk * b1 - yk * a1
        y[k] = yk
    return z


@numba.njit(cache=True)
def random_walk(start: float, steps: NDArray[np.float64], out: NDArray[np.float64]) -> float:
    """``out = start + cumsum(steps)``, summed in sample order, in place; returns the last value.

    Parameters
    ----------
    start : float
        Value before the first step.
    steps : ndarray, shape (k,)
        Increments.
    out : ndarray, shape (k,)
        Running sums, filled (``np.cumsum(np.concatenate([[start], steps]))[1:]``, the same bits).

    Returns
    -------
    float
        ``out[-1]`` (``start`` when there is no step).
    """
    acc = start
    for k in range(steps.shape[0]):
        acc = acc + steps[k]
        out[k] = acc
    return acc


@numba.njit(cache=True)
def quantise(volts: NDArray[np.float64], range_v: float, lsb_v: float, code_min: int, code_max: int,
             codes: NDArray[np.int64], quantised_v: NDArray[np.float64], clipped: NDArray[np.bool_]) -> None:
    """Mid-tread quantiser with saturation, in place.

    Parameters
    ----------
    volts : ndarray, shape (k,)
        Analogue input, V (finite).
    range_v : float
        Full scale, V: the input is clipped to +/- ``range_v`` first.
    lsb_v : float
        Quantisation step, V.
    code_min, code_max : int
        The converter's code range.
    codes : ndarray of int64, shape (k,)
        ``clip(rint(clip(v, -range, range) / lsb), code_min, code_max)``, filled.
    quantised_v : ndarray, shape (k,)
        ``codes * lsb``, V, filled.
    clipped : ndarray of bool, shape (k,)
        True where the rounded code left the range or ``|v| > range``, filled.
    """
    for k in range(volts.shape[0]):
        v = volts[k]
        c = v
        if c < -range_v:
            c = -range_v
        elif c > range_v:
            c = range_v
        raw = np.rint(c / lsb_v)
        clipped[k] = raw > code_max or raw < code_min or abs(v) > range_v
        if raw > code_max:
            raw = code_max
        elif raw < code_min:
            raw = code_min
        code = np.int64(raw)
        codes[k] = code
        quantised_v[k] = float(code) * lsb_v
