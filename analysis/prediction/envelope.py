"""The envelope-PDF test of a noisy Hopf bifurcation (Noiray & Schuermans, Proc. R. Soc. A 2013): forced resonance
or limit cycle, from the statistics of the critical mode's amplitude.

One concept. Near a Hopf bifurcation driven by noise, the amplitude A of the critical mode obeys
``dA/dt = nu A - kappa A^3 / 8 + Gamma / (4 omega^2 A) + noise``, whose stationary PDF is
``P(A) ~ A exp(alpha A^2 - beta A^4)`` with ``alpha = 2 omega^2 nu / Gamma`` and ``beta >= 0``. Below the onset
(``nu < 0``, a forced resonance) the envelope is Rayleigh-like (``alpha < 0``); past it (``nu > 0``, an LCO in
noise) the PDF peaks away from zero (``alpha > 0``). The amplitude alone cannot tell a large resonance from a small
LCO; the sign of alpha can. Here the channel is band-passed around the critical mode (+-25 %), its Hilbert
envelope A is scaled by its rms (a Rayleigh envelope then has alpha = -1, beta = 0), ``(alpha, beta)`` are fitted by
maximum likelihood, and alpha's sd comes from a block bootstrap over the dwell (blocks of ``block_s``). A dwell is
an ``"lco"`` when alpha > 1.28 sd, a ``"resonance"`` when alpha < -1.28 sd, else ``"undecided"``. The kurtosis
of the band-passed signal is given beside it (3 for Gaussian noise, 1.5 for a sinusoid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import optimize
from scipy import signal as sp_signal

__all__ = ["EnvelopeStatistics", "fit_envelope_pdf", "envelope_statistics", "onset_from_envelopes"]

_Z90 = 1.2815515655446004


@dataclass(frozen=True)
class EnvelopeStatistics:
    """The envelope test of one dwell: alpha (and its sd), beta, kurtosis, the band's centre and the verdict."""

    alpha: float
    alpha_sd: float
    beta: float
    kurtosis: float
    frequency_hz: float
    classification: str


_GRID = np.linspace(0.0, 6.0, 1201)
_trapezoid = getattr(np, "trapezoid", None) or np.trapz


def _nll(params: np.ndarray, m_log: float, m2: float, m4: float) -> float:
    """Mean negative log-likelihood from the sufficient statistics mean(log A), mean(A^2), mean(A^4)."""
    alpha, log_beta = params
    beta = math.exp(log_beta)
    g = _GRID
    logp_grid = np.log(np.maximum(g, 1e-300)) + alpha * g ** 2 - beta * g ** 4
    top = logp_grid.max()
    z = _trapezoid(np.exp(logp_grid - top), g)
    return float(-(m_log + alpha * m2 - beta * m4 - top - math.log(z)))


def fit_envelope_pdf(amplitude: np.ndarray) -> tuple[float, float]:
    """Maximum-likelihood ``(alpha, beta)`` of ``P(A) ~ A exp(alpha A^2 - beta A^4)`` for A scaled to unit rms."""
    a = np.asarray(amplitude, dtype=float)
    a = a / math.sqrt(float(np.mean(a ** 2)))
    a = np.clip(a, 1e-12, _GRID[-1])
    a2 = a * a
    stats = (float(np.mean(np.log(a))), float(np.mean(a2)), float(np.mean(a2 * a2)))
    res = optimize.minimize(_nll, np.array([-1.0, math.log(0.01)]), args=stats, method="Nelder-Mead",
                            options={"xatol": 1e-4, "fatol": 1e-7, "maxiter": 400})
    return float(res.x[0]), float(math.exp(res.x[1]))


def envelope_statistics(y: np.ndarray, sample_rate_hz: float, modes: Sequence, band_hz: tuple[float, float] = (15.0, 40.0),
                        channel: int = -1, block_s: float = 2.0, n_bootstrap: int = 30, seed: int = 0
                        ) -> EnvelopeStatistics | None:
    """The envelope test of a dwell's channel around its least damped mode in ``band_hz`` (None: no such mode)."""
    inband = [m for m in modes if band_hz[0] <= m.frequency_hz <= band_hz[1]]
    if not inband:
        return None
    f0 = min(inband, key=lambda m: m.damping_ratio).frequency_hz
    x = np.asarray(y, dtype=float)
    x = x[:, channel] if x.ndim == 2 else x
    hi = min(1.25 * f0, 0.45 * sample_rate_hz)
    sos = sp_signal.butter(4, [0.75 * f0, hi], "bandpass", fs=sample_rate_hz, output="sos")
    xb = sp_signal.sosfiltfilt(sos, x)
    env = np.abs(sp_signal.hilbert(xb))
    cut = int(0.05 * env.size)
    env, xb = env[cut:env.size - cut], xb[cut:xb.size - cut]
    alpha, beta = fit_envelope_pdf(env)
    m2 = float(np.mean(xb ** 2))
    kurt = float(np.mean(xb ** 4) / m2 ** 2) if m2 > 0 else math.nan
    nblock = max(2, int(env.size / (block_s * sample_rate_hz)))
    blocks = np.array_split(env, nblock)
    rng = np.random.default_rng(seed)
    reps = [fit_envelope_pdf(np.concatenate([blocks[i] for i in rng.integers(nblock, size=nblock)]))[0]
            for _ in range(n_bootstrap)]
    sd = float(np.std(reps, ddof=1))
    verdict = "lco" if alpha - _Z90 * sd > 0 else ("resonance" if alpha + _Z90 * sd < 0 else "undecided")
    return EnvelopeStatistics(alpha, sd, beta, kurt, float(f0), verdict)


def onset_from_envelopes(dwells: Sequence):
    """The ``noiray_envelope`` prediction: the onset between the last resonance and the first LCO (module doc)."""
    from analysis.prediction.result import FlutterPrediction

    ds = sorted(dwells, key=lambda d: d.speed_mps)
    tested = [d for d in ds if isinstance(d.envelope, EnvelopeStatistics)]
    used = tuple(float(d.speed_mps) for d in tested)
    if not tested:
        return FlutterPrediction("noiray_envelope", None, None, None, (),
                                 "not enough dwells: no dwell with an envelope test (no mode in the critical band)")
    verdicts = ", ".join(f"{d.speed_mps:g}: {d.envelope.classification}" for d in tested)
    first_lco = next((d for d in tested if d.envelope.classification == "lco"), None)
    below = [d for d in tested if first_lco is None or d.speed_mps < first_lco.speed_mps]
    resonances = [d for d in below if d.envelope.classification == "resonance"]
    lower = float(resonances[-1].speed_mps) if resonances else None
    if first_lco is None:
        return FlutterPrediction("noiray_envelope", None, None, lower, used,
                                 f"no LCO envelope in the dwells ({verdicts}): the onset is above them")
    if lower is None:
        return FlutterPrediction("noiray_envelope", None, None, None, used,
                                 f"no dwell below the first LCO envelope ({first_lco.speed_mps:g} m/s) is significantly "
                                 f"a resonance ({verdicts}): the onset is below {first_lco.speed_mps:g} m/s")
    mid = 0.5 * (lower + first_lco.speed_mps)
    return FlutterPrediction("noiray_envelope", mid, (lower, float(first_lco.speed_mps)), lower, used,
                             f"onset between the last resonance and the first LCO envelope ({verdicts}); "
                             "the interval is the bracket, not a probability statement")
