"""Synthetic multichannel responses with known modes, for testing identification and prediction.

Each mode k is a complex first-order recursion ``x_(t+1) = mu_k x_t + e_t`` with ``mu_k = exp(lambda_k dt)``,
``lambda_k = -zeta_k omega_k + i omega_k sqrt(1 - zeta_k^2)`` and complex white ``e_t``; the channels are
``Re(sum_k phi_k x_k)`` plus white measurement noise. The real part of a complex AR(1) is a real second-order
process with exactly the poles ``mu_k``, ``conj(mu_k)``: the identification's truth is the ``(f_k, zeta_k)``
given, negative dampings included (then the mode grows from ``x_0 = 0``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["modal_response"]


def modal_response(frequencies_hz, damping_ratios, shapes, duration_s: float, sample_rate_hz: float,
                   noise_fraction: float = 0.05, seed: int | None = 0, amplitudes=None) -> np.ndarray:
    """A seeded random response of known modes.

    Parameters
    ----------
    frequencies_hz, damping_ratios : array_like, shape (m,)
        Undamped natural frequencies (Hz) and damping ratios (|zeta| < 1) of the modes.
    shapes : array_like, shape (c, m)
        Real or complex mode shapes at the c channels.
    duration_s, sample_rate_hz : float
    noise_fraction : float
        Measurement-noise rms per channel as a fraction of that channel's response rms.
    seed : int or None
    amplitudes : array_like, shape (m,), optional
        Excitation scale per mode (default 1).

    Returns
    -------
    ndarray, shape (n, c)
    """
    rng = np.random.default_rng(seed)
    f = np.asarray(frequencies_hz, dtype=float)
    z = np.asarray(damping_ratios, dtype=float)
    phi = np.asarray(shapes, dtype=complex)
    amp = np.ones_like(f) if amplitudes is None else np.asarray(amplitudes, dtype=float)
    n = int(round(duration_s * sample_rate_hz))
    dt = 1.0 / sample_rate_hz
    w = 2.0 * np.pi * f
    lam = -z * w + 1j * w * np.sqrt(1.0 - z ** 2)
    mu = np.exp(lam * dt)
    e = (rng.standard_normal((n, f.size)) + 1j * rng.standard_normal((n, f.size))) * amp
    x = np.zeros((n, f.size), dtype=complex)
    from scipy.signal import lfilter

    for k in range(f.size):
        x[:, k] = lfilter([1.0], [1.0, -mu[k]], e[:, k])
    y = np.real(x @ phi.T)
    rms = y.std(axis=0)
    return y + noise_fraction * rms[None, :] * rng.standard_normal(y.shape)
