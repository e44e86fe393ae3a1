"""Damping of a lightly damped mode from its turbulence-excited (random) response.

Method: a single-mode PSD fitted to the periodogram by maximum likelihood (Whittle)
-----------------------------------------------------------------------------------
Below flutter the free-stream turbulence drives the plate broadband; near a lightly damped mode the response's
PSD is that of a single degree of freedom driven by white noise,

    S(f) = A / ((f_n^2 - f^2)^2 + (2 zeta f_n f)^2) + N,

with ``N`` a locally flat background (sensor noise, neighbouring modes' tails). The estimator

1. takes a first guess of ``f_n`` and ``zeta`` from the envelope of the band-limited autocorrelation (a
   random-decrement signature: for a Gaussian response it is proportional to the mode's free decay,
   ``exp(-zeta omega_n tau)``; see :func:`autocorrelation_damping`);
2. fits ``(A, f_n, zeta, N)`` to the raw periodogram of the whole record (rectangular window, resolution
   1 / T) in the band ``f_n +/- B``, ``B = clip(10 zeta f_n, 1.5 Hz, 0.2 f_n)``, by minimising the Whittle
   negative log-likelihood ``sum(ln S + P / S)`` (periodogram ordinates are independent exponential variables
   with mean ``S``);
3. corrects the periodogram's lag window: its expectation is the PSD of ``R(tau) (1 - tau / T)``, which for
   ``T >> 1 / (zeta omega_n)`` decays at ``zeta omega_n + 1 / T``; so ``zeta omega_n = sigma_fit - 1 / T``.

Why not the half-power bandwidth of a Welch PSD: it needs a resolution well below ``2 zeta f`` (0.25 Hz at
zeta = 0.005, 25 Hz), i.e. segments of tens of seconds and almost no averaging in a dwell. Why not the
autocorrelation envelope alone: it is unbiased but its scatter was measured 2-3 times larger (about 40 % at
zeta = 0.02, 25 Hz, 30 s) than the Whittle fit's (about 18 %), which is close to the Cramer-Rao scale
``sqrt(2 / (zeta omega_n T))``. The record length against the correlation time ``1 / (zeta omega_n)`` sets
the accuracy: the tests state the measured scatter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import fft as sp_fft
from scipy import optimize

from analysis.inputs.recording import AnalysisInputError
from analysis.processing.spectra import band_gain, check_record

__all__ = ["DampingEstimate", "mode_damping", "autocorrelation_damping"]


@dataclass(frozen=True)
class DampingEstimate:
    """Damping of one mode from a random response.

    Attributes
    ----------
    damping_ratio : float
        zeta (fraction of critical).
    frequency_hz : float
        Damped natural frequency f_d, Hz.
    decay_rate_per_s : float
        zeta omega_n, 1/s.
    band_hz : tuple of float
        The band the mode was isolated in, Hz.
    fit_window_s : tuple of float
        Lags the envelope was fitted over, s.
    correlation_time_s : float
        1 / (zeta omega_n), s; the record should be many of these long.
    record_s : float
        Record length, s.
    """

    damping_ratio: float
    frequency_hz: float
    decay_rate_per_s: float
    band_hz: tuple[float, float]
    fit_window_s: tuple[float, float]
    correlation_time_s: float
    record_s: float


def _envelope_fit(
    spec: np.ndarray, f: np.ndarray, n: int, fs: float, f_lo: float, f_hi: float, fit_decays: float
) -> tuple[float, float, float, float]:
    """(sigma, omega_d, tau0, tau1) from the band's complex autocorrelation."""
    gain = band_gain(f, f_lo, f_hi, 0.1)
    power = np.abs(spec) ** 2 * gain**2
    r = sp_fft.ifft(power)[:n]
    r = r / (n - np.arange(n))
    env = np.abs(r)
    half_bw = 0.5 * (f_hi - f_lo)
    k0 = max(1, int(round(0.5 / half_bw * fs)))
    if k0 >= n // 2:
        raise AnalysisInputError("record too short for the damping fit")
    level = env[k0] * math.exp(-fit_decays)
    below = np.nonzero(env[k0 : n // 2] < level)[0]
    if below.size == 0:
        raise AnalysisInputError(
            "the mode's response does not decay within half the record: record too short or the mode is "
            "not damped (an LCO?)"
        )
    k1 = k0 + int(below[0])
    if k1 - k0 < 4:
        k1 = k0 + 4
    lags = np.arange(k0, k1) / fs
    w = env[k0:k1] ** 2
    A = np.column_stack([lags, np.ones_like(lags)])
    sw = np.sqrt(w)
    slope, _ = np.linalg.lstsq(A * sw[:, None], np.log(env[k0:k1]) * sw, rcond=None)[0]
    phase = np.unwrap(np.angle(r[k0:k1]))
    omega_d, _ = np.linalg.lstsq(A * sw[:, None], phase * sw, rcond=None)[0]
    return float(-slope), float(abs(omega_d)), k0 / fs, k1 / fs


def autocorrelation_damping(
    x: np.ndarray,
    sample_rate_hz: float,
    frequency_hz: float,
    half_bandwidth_hz: float | None = None,
    fit_decays: float = 1.5,
) -> DampingEstimate:
    """First-guess damping and frequency from the envelope of the band-limited autocorrelation.

    The record's spectrum is kept on ``f_c +/- B`` (positive frequencies), the periodogram inverse-transformed
    (zero-padded to twice the length: linear correlation) and lag-window corrected; ``ln |R(tau)|`` is fitted
    by a line from ``0.5 / B`` until it has fallen by ``fit_decays``, and the unwrapped phase for
    ``omega_d``. ``B`` is adaptive: ``0.15 f_c`` first, then ``clip(8 zeta f_c, 1 Hz, 0.15 f_c)``.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Response record (displacement or velocity; any units), uniformly sampled, stationary.
    sample_rate_hz : float
        Sample rate, Hz.
    frequency_hz : float
        Approximate mode frequency f_c (e.g. the PSD peak), Hz.
    half_bandwidth_hz : float, optional
        Fix the band half-width B, Hz (default: adaptive, see module docstring).
    fit_decays : float
        How far the envelope is fitted, in time constants.

    Returns
    -------
    DampingEstimate

    Raises
    ------
    AnalysisInputError
        If the band does not fit below the Nyquist frequency, the record is too short, or the response does
        not decay (not a damped mode).
    """
    x = check_record(x, sample_rate_hz, min_samples=64)
    if not 0.0 < frequency_hz < 0.5 * sample_rate_hz:
        raise AnalysisInputError(f"mode frequency must be in (0, fs/2), got {frequency_hz!r}")
    if fit_decays <= 0.0:
        raise AnalysisInputError(f"fit_decays must be positive, got {fit_decays}")
    n = x.size
    nfft = sp_fft.next_fast_len(2 * n)
    spec = sp_fft.fft(x - x.mean(), nfft)
    f = sp_fft.fftfreq(nfft, 1.0 / sample_rate_hz)
    b_max = 0.15 * frequency_hz
    b = b_max if half_bandwidth_hz is None else float(half_bandwidth_hz)
    if b <= 0.0 or frequency_hz + b >= 0.5 * sample_rate_hz or frequency_hz - b <= 0.0:
        raise AnalysisInputError(f"band {frequency_hz} +/- {b} Hz does not fit in (0, fs/2)")
    sigma, omega_d, tau0, tau1 = _envelope_fit(spec, f, n, sample_rate_hz, frequency_hz - b, frequency_hz + b, fit_decays)
    if half_bandwidth_hz is None:
        zeta0 = sigma / math.hypot(sigma, omega_d)
        b = float(np.clip(8.0 * zeta0 * frequency_hz, 1.0, b_max))
        sigma, omega_d, tau0, tau1 = _envelope_fit(spec, f, n, sample_rate_hz, frequency_hz - b, frequency_hz + b, fit_decays)
    if sigma <= 0.0:
        raise AnalysisInputError("the fitted envelope does not decay: not a damped mode")
    zeta = sigma / math.hypot(sigma, omega_d)
    return DampingEstimate(
        damping_ratio=zeta,
        frequency_hz=omega_d / (2.0 * math.pi),
        decay_rate_per_s=sigma,
        band_hz=(frequency_hz - b, frequency_hz + b),
        fit_window_s=(tau0, tau1),
        correlation_time_s=1.0 / sigma,
        record_s=n / sample_rate_hz,
    )


def _whittle_fit(
    f: np.ndarray, periodogram: np.ndarray, fc: float, zeta0: float, b: float, fs: float, record_s: float
) -> tuple[float, float, float]:
    """Whittle fit of the single-mode PSD on ``fc +/- b``: (f_n, zeta as fitted, b)."""
    if b <= 0.0 or fc - b <= 0.0 or fc + b >= 0.5 * fs:
        raise AnalysisInputError(f"fit band {fc:.4g} +/- {b:.4g} Hz does not fit in (0, fs/2)")
    sel = (f > fc - b) & (f < fc + b)
    if np.count_nonzero(sel) < 12:
        raise AnalysisInputError(
            f"only {np.count_nonzero(sel)} periodogram bins in the fit band: record of {record_s:.3g} s too short"
        )
    fk = f[sel]
    pk = periodogram[sel] / float(np.mean(periodogram[sel]))

    def model(p: np.ndarray) -> np.ndarray:
        ln_a, fn, ln_z, ln_n = p
        z = math.exp(ln_z)
        return math.exp(ln_a) / ((fn * fn - fk * fk) ** 2 + (2.0 * z * fn * fk) ** 2) + math.exp(ln_n)

    def nll(p: np.ndarray) -> float:
        if not fc - b < p[1] < fc + b or not -12.0 < p[2] < 0.0:
            return 1e300
        s = model(p)
        return float(np.sum(np.log(s) + pk / s))

    peak = float(np.max(pk))
    p0 = np.array([math.log(peak * (2.0 * zeta0 * fc * fc) ** 2), fc, math.log(zeta0),
                   math.log(max(1e-3 * float(np.median(pk)), 1e-12))])
    res = optimize.minimize(nll, p0, method="Nelder-Mead",
                            options={"xatol": 1e-7, "fatol": 1e-7, "maxiter": 6000, "maxfev": 12000})
    return float(res.x[1]), math.exp(float(res.x[2])), b


def mode_damping(
    x: np.ndarray,
    sample_rate_hz: float,
    frequency_hz: float,
    half_bandwidth_hz: float | None = None,
) -> DampingEstimate:
    """Damping ratio and frequency of the mode near ``frequency_hz`` from a random response record.

    Whittle fit of a single-mode PSD (module docstring), started from :func:`autocorrelation_damping`.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Stationary response record (displacement or velocity; any units), uniformly sampled.
    sample_rate_hz : float
        Sample rate, Hz.
    frequency_hz : float
        Approximate mode frequency (e.g. the PSD peak), Hz.
    half_bandwidth_hz : float, optional
        Fix the fit band's half-width B, Hz (default ``clip(10 zeta f_n, 1.5 Hz, 0.2 f_n)``).

    Returns
    -------
    DampingEstimate

    Raises
    ------
    AnalysisInputError
        If the record is too short or the response is not that of a damped mode.
    """
    first = autocorrelation_damping(x, sample_rate_hz, frequency_hz)
    x = np.asarray(x, dtype=float)
    n = x.size
    record_s = n / sample_rate_hz
    spec = sp_fft.rfft(x - x.mean())
    f = sp_fft.rfftfreq(n, 1.0 / sample_rate_hz)
    periodogram = 2.0 * np.abs(spec) ** 2 / (sample_rate_hz * n)
    fc = first.frequency_hz
    zeta0 = float(np.clip(first.damping_ratio, 3e-3, 0.1))
    if half_bandwidth_hz is None:
        # a wide first band (robust to a poor first guess), then one tailored to the fitted peak width
        fn, zeta_fit, b = _whittle_fit(f, periodogram, fc, zeta0, 0.25 * fc, sample_rate_hz, record_s)
        b = float(np.clip(10.0 * zeta_fit * fn, 1.5, 0.25 * fn))
        fn, zeta_fit, b = _whittle_fit(f, periodogram, fn, zeta_fit, b, sample_rate_hz, record_s)
    else:
        fn, zeta_fit, b = _whittle_fit(f, periodogram, fc, zeta0, float(half_bandwidth_hz), sample_rate_hz, record_s)
    omega_n = 2.0 * math.pi * fn
    sigma = zeta_fit * omega_n - 1.0 / record_s
    if sigma <= 0.0:
        raise AnalysisInputError(
            "the fitted decay rate is below the periodogram's 1/T resolution: record too short for this mode's "
            "damping, or not a damped mode"
        )
    zeta = sigma / omega_n
    fc = fn
    return DampingEstimate(
        damping_ratio=zeta,
        frequency_hz=fn * math.sqrt(max(0.0, 1.0 - zeta * zeta)),
        decay_rate_per_s=sigma,
        band_hz=(fc - b, fc + b),
        fit_window_s=first.fit_window_s,
        correlation_time_s=1.0 / sigma,
        record_s=record_s,
    )
