"""The Zimmerman-Weissenburger flutter margin of two coupled modes (J. Aircraft 1(4), 1964).

One concept. For the two modes that couple, with continuous roots ``-beta_k +- i omega_k`` (beta the decay rate,
omega the damped frequency, rad/s), the characteristic quartic ``s^4 + A3 s^3 + A2 s^2 + A1 s + A0`` has

    A3 = 2 (beta1 + beta2)
    A2 = omega1^2 + beta1^2 + omega2^2 + beta2^2 + 4 beta1 beta2
    A1 = 2 beta1 (omega2^2 + beta2^2) + 2 beta2 (omega1^2 + beta1^2)
    A0 = (omega1^2 + beta1^2)(omega2^2 + beta2^2)

and its Routh-Hurwitz determinant ``F = A2 (A1/A3) - (A1/A3)^2 - A0`` is positive while both modes are stable
and zero when one of them has no damping (flutter). Below flutter, F is close to a quadratic in dynamic
pressure, which is what makes it extrapolable where the damping itself is not (it may rise before it falls).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["zimmerman_weissenburger", "zw_margin_of_modes"]


def zimmerman_weissenburger(beta1, omega1, beta2, omega2):
    """The flutter margin F of two modes, (rad/s)^4 (array_like in, same shape out).

    Parameters
    ----------
    beta1, beta2 : array_like
        Decay rates -Re(lambda), 1/s (negative: growing).
    omega1, omega2 : array_like
        Damped frequencies Im(lambda), rad/s.
    """
    b1, w1, b2, w2 = (np.asarray(v, dtype=float) for v in (beta1, omega1, beta2, omega2))
    a3 = 2.0 * (b1 + b2)
    a2 = w1 ** 2 + b1 ** 2 + w2 ** 2 + b2 ** 2 + 4.0 * b1 * b2
    a1 = 2.0 * b1 * (w2 ** 2 + b2 ** 2) + 2.0 * b2 * (w1 ** 2 + b1 ** 2)
    a0 = (w1 ** 2 + b1 ** 2) * (w2 ** 2 + b2 ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a1 / a3
    return a2 * r - r ** 2 - a0


def _roots(f_hz: float, zeta: float) -> tuple[float, float]:
    w = 2.0 * math.pi * f_hz
    return zeta * w, w * math.sqrt(max(1.0 - zeta ** 2, 0.0))


def zw_margin_of_modes(f1_hz: float, zeta1: float, f2_hz: float, zeta2: float,
                       sd: tuple[float, float, float, float] | None = None) -> tuple[float, float]:
    """F of two identified modes (natural frequency Hz, damping ratio) and its sd by first-order propagation.

    Parameters
    ----------
    f1_hz, zeta1, f2_hz, zeta2 : float
    sd : (f1_sd, zeta1_sd, f2_sd, zeta2_sd), optional
        Independent standard deviations of the four inputs.

    Returns
    -------
    (F, F_sd) : float, (rad/s)^4 (F_sd NaN without ``sd``)
    """
    x = np.array([f1_hz, zeta1, f2_hz, zeta2], dtype=float)

    def fn(v: np.ndarray) -> float:
        b1, w1 = _roots(v[0], v[1])
        b2, w2 = _roots(v[2], v[3])
        return float(zimmerman_weissenburger(b1, w1, b2, w2))

    value = fn(x)
    if sd is None:
        return value, math.nan
    s = np.asarray(sd, dtype=float)
    grad = np.zeros(4)
    for k in range(4):
        h = 1e-6 * max(abs(x[k]), 1e-3)
        e = np.zeros(4)
        e[k] = h
        grad[k] = (fn(x + e) - fn(x - e)) / (2.0 * h)
    return value, float(math.sqrt(np.sum((grad * s) ** 2)))
