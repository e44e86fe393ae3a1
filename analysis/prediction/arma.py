"""The discrete-time flutter margin of a turbulence-excited response: an autoregressive model of the dwell's time
series and the Jury stability test of its characteristic polynomial (Matsuzaki & Ando, J. Aircraft 1981; Torii &
Matsuzaki, J. Aircraft 2001).

One concept. The response is modelled as AR(p), ``y_t + a_1 y_(t-1) + ... + a_p y_(t-p) = e_t`` (least squares;
the AR part of an ARMA model, whose roots are the system's discrete poles when the excitation is white). Its
characteristic polynomial ``z^p + a_1 z^(p-1) + ... + a_p`` is stable when every root is inside the unit circle;
the Jury (Schur-Cohn) inner determinant ``det(X_(p-1) - Y_(p-1))`` of its coefficients (:func:`jury_determinant`)
equals ``prod_(i<j) (1 - z_i z_j)`` over the roots, positive while stable and zero when a complex pair reaches the
unit circle (``1 - |z|^2 = 0``): a stability parameter that needs no mode picking. Its sd follows from the
least-squares covariance of the AR coefficients by first-order propagation.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["fit_ar", "jury_determinant", "stability_parameter"]


def fit_ar(y: np.ndarray, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares AR(p) fit of a series.

    Parameters
    ----------
    y : ndarray, shape (n,)
    order : int
        p.

    Returns
    -------
    a : ndarray, shape (p + 1,)
        ``[1, a_1, ..., a_p]``.
    cov : ndarray, shape (p, p)
        Covariance of ``a_1 .. a_p``.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    p = order
    x = np.column_stack([y[p - k - 1:n - k - 1] for k in range(p)])
    t = y[p:]
    coef, *_ = np.linalg.lstsq(x, -t, rcond=None)
    resid = t + x @ coef
    sigma2 = float(resid @ resid) / max(t.size - p, 1)
    cov = sigma2 * np.linalg.inv(x.T @ x)
    return np.concatenate([[1.0], coef]), cov


def jury_determinant(a: np.ndarray) -> float:
    """Jury's inner determinant ``det(X_(p-1) - Y_(p-1))`` of ``a_0 z^p + ... + a_p`` (``a`` shape (p + 1,)).

    ``X`` is the lower-triangular Toeplitz matrix of ``a_0 .. a_(p-2)``, ``Y`` the upper-left anti-triangular
    one of ``a_2 .. a_p`` (``a_p`` in its corner). For ``a_0 = 1`` it equals ``prod_(i<j) (1 - z_i z_j)``.
    """
    a = np.asarray(a, dtype=float)
    n = a.size - 1
    m = n - 1
    if m < 1:
        return 1.0 - a[-1] ** 2 if n == 1 else 1.0
    i, j = np.indices((m, m))
    x = np.where(i >= j, a[np.clip(i - j, 0, n)], 0.0)
    k = n - (m - 1 - (i + j))
    y = np.where(i + j <= m - 1, a[np.clip(k, 0, n)], 0.0)
    return float(np.linalg.det(x - y))


def stability_parameter(y: np.ndarray, sample_rate_hz: float, order: int = 4, channel: int = -1
                        ) -> tuple[float, float]:
    """The Jury stability parameter of the AR(``order``) model of one channel, and its sd.

    Parameters
    ----------
    y : ndarray, shape (n, c) or (n,)
        Conditioned (zero-mean) channels.
    sample_rate_hz : float
        Unused by the parameter itself (it is per sample); kept so the call names its rate.
    order : int
        p; default 4, twice the two coupling modes (the Matsuzaki-Ando choice: the AR part of ARMA(2m, 2m-1)
        for m = 2 modes). On one ROM recording at 0 deg (20-40 m/s, 30 s dwells) higher orders did not extrapolate
        to a crossing at all (docs/CLEARANCE.md gives the table): the parameter then carries every mode's pairs.
    channel : int
        Which channel (default the last: the strain gauge in the recording's order).

    Returns
    -------
    (value, sd) : float
    """
    series = np.asarray(y, dtype=float)
    if series.ndim == 2:
        series = series[:, channel]
    a, cov = fit_ar(series, order)
    value = jury_determinant(a)
    grad = np.zeros(order)
    for k in range(order):
        h = 1e-6
        e = np.zeros(order + 1)
        e[k + 1] = h
        grad[k] = (jury_determinant(a + e) - jury_determinant(a - e)) / (2.0 * h)
    sd = float(math.sqrt(max(float(grad @ cov @ grad), 0.0)))
    return value, sd
