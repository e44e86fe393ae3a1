"""Per-dwell response: LCO amplitude in plate thicknesses, frequency, harmonics, and the LCO/buffeting decision.

Amplitudes
----------
- ``amplitude_over_h`` (half peak-to-peak): the record is cut into cycles at the up-crossings of its
  fundamental (the band ``f0 (1 +/- band_fraction)``, zero phase); each cycle's half peak-to-peak of the full
  displacement (harmonics included, as in the paper's time histories) is taken and the **median** over cycles
  reported. The median ignores the few cycles a gust inflates and the noise spikes.
- ``amplitude_rms_over_h`` (RMS-based): ``sqrt(2)`` times the RMS of the fundamental's band, i.e. the
  amplitude of the sinusoid with that band's power. For a pure sinusoid both agree; harmonics raise the first
  (the waveform's peaks) but not the second.

The decision: LCO or turbulence buffeting
-----------------------------------------
An LCO is a self-sustained oscillation of nearly constant amplitude; a turbulence-excited response of a
damped mode is a narrow-band Gaussian process whose envelope is Rayleigh distributed, with a coefficient of
variation ``sqrt(4 / pi - 1) = 0.52`` whatever its damping. The statistic is the coefficient of variation
(std / mean) of the envelope (modulus of the fundamental band's analytic signal, ends trimmed) after dividing
out a fitted exponential trend ``exp(g t)``: near onset an LCO may still be growing during the dwell, and a
smooth growth is not the random modulation of buffeting. The trend's rate ``g`` is reported
(``envelope_growth_per_s``). The decision:

    LCO  if  envelope_cv <= max_envelope_cv (default 0.25, halfway between a clean sinusoid's ~0 and 0.52)
         and amplitude_over_h >= min_amplitude_over_h (default 0.1: below it the "oscillation" is sensor noise
         or buffeting, not the plate-thickness-scale LCO of the paper)
         and the envelope does not decay by more than half over the record (g T > -ln 2: a decaying free
         vibration, e.g. a transient, is not an LCO).

Near onset a weak LCO modulated by turbulence sits in between; the threshold decides and the values are
reported so that a reader can judge. For a growing LCO the amplitudes are the dwell's medians, not the
final limit cycle: the dwell was too short for it to settle (``envelope_growth_per_s`` says so).

Settled, growing or decaying
----------------------------
The verdict on the envelope's trend over the record (length T): ``change = exp(g T) - 1``, the fitted
envelope's relative change from the record's start to its end. ``settled`` if
``|g T| <= ln(1 + settled_change)`` (default 10 %), ``growing`` above, ``decaying`` below, provided the trend
also exceeds two standard uncertainties of g (from the scatter of block means of the log envelope): under
turbulence a weakly modulated LCO shows chance trends of 10-25 % over a dwell that are no trend. A growing
dwell's amplitude is not the limit cycle's: comparisons with a settled theory must say so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from analysis.inputs.recording import AnalysisInputError
from analysis.processing.spectra import band_analytic_signal, dominant_peak, harmonic_ratios

__all__ = [
    "LcoCriterion",
    "ResponseMetrics",
    "cycle_half_peak_to_peak",
    "band_rms_amplitude",
    "envelope_cv",
    "envelope_statistics",
    "envelope_trend_statistics",
    "envelope_trend",
    "response_metrics",
    "RAYLEIGH_ENVELOPE_CV",
]

RAYLEIGH_ENVELOPE_CV = math.sqrt(4.0 / math.pi - 1.0)


@dataclass(frozen=True)
class LcoCriterion:
    """Thresholds of the LCO/buffeting decision (module docstring).

    Attributes
    ----------
    max_envelope_cv : float
        Largest envelope coefficient of variation of an LCO.
    min_amplitude_over_h : float
        Smallest LCO amplitude (half peak-to-peak), in plate thicknesses.
    band_fraction : float
        Half-width of the fundamental's band as a fraction of f0, in (0, 0.5) (2 f0 must stay out).
    settled_change : float
        Largest relative change of the fitted envelope over the record of a settled response (> 0).
    """

    max_envelope_cv: float = 0.25
    min_amplitude_over_h: float = 0.1
    band_fraction: float = 0.25
    settled_change: float = 0.1

    def __post_init__(self) -> None:
        if not 0.0 < self.max_envelope_cv < RAYLEIGH_ENVELOPE_CV:
            raise AnalysisInputError(f"max_envelope_cv must be in (0, {RAYLEIGH_ENVELOPE_CV:.3f}), got {self.max_envelope_cv}")
        if self.min_amplitude_over_h < 0.0:
            raise AnalysisInputError("min_amplitude_over_h must be >= 0")
        if not 0.0 < self.band_fraction < 0.5:
            raise AnalysisInputError(f"band_fraction must be in (0, 0.5), got {self.band_fraction}")
        if not (math.isfinite(self.settled_change) and self.settled_change > 0.0):
            raise AnalysisInputError(f"settled_change must be positive, got {self.settled_change}")


@dataclass(frozen=True)
class ResponseMetrics:
    """What one dwell's tip displacement shows.

    Attributes
    ----------
    frequency_hz : float
        Dominant (fundamental) frequency, interpolated, Hz.
    frequency_resolution_hz : float
        Hann ENBW 1.5 / T of the record, Hz.
    amplitude_over_h : float
        Median per-cycle half peak-to-peak / h.
    amplitude_rms_over_h : float
        sqrt(2) * RMS of the fundamental's band / h.
    harmonic_ratio_2, harmonic_ratio_3 : float
        Amplitudes at 2 f0 and 3 f0 over the fundamental's (NaN above Nyquist).
    envelope_cv : float
        Coefficient of variation of the fundamental's (detrended) envelope.
    envelope_growth_per_s : float
        Exponential growth rate of the envelope over the record, 1/s.
    n_cycles : int
        Cycles the median was taken over.
    is_lco : bool
        The decision.
    envelope_change : float
        Relative change of the fitted envelope over the record, ``exp(g T) - 1``.
    envelope_growth_uncertainty_per_s : float
        Standard uncertainty of the growth rate from the envelope's scatter, 1/s.
    envelope_trend : str
        ``"settled"``, ``"growing"`` or ``"decaying"`` (module docstring).
    """

    frequency_hz: float
    frequency_resolution_hz: float
    amplitude_over_h: float
    amplitude_rms_over_h: float
    harmonic_ratio_2: float
    harmonic_ratio_3: float
    envelope_cv: float
    envelope_growth_per_s: float
    n_cycles: int
    is_lco: bool
    envelope_change: float = 0.0
    envelope_trend: str = "settled"
    envelope_growth_uncertainty_per_s: float = float("nan")


def _band(f0: float, band_fraction: float) -> tuple[float, float]:
    return f0 * (1.0 - band_fraction), f0 * (1.0 + band_fraction)


def cycle_half_peak_to_peak(
    x: np.ndarray, sample_rate_hz: float, fundamental_hz: float, band_fraction: float = 0.25
) -> np.ndarray:
    """Half peak-to-peak of ``x`` in each cycle of its fundamental.

    Cycles run between consecutive up-crossings of the zero-phase band-passed fundamental; the extremes are
    taken on the full-band ``x``.

    Returns
    -------
    ndarray, shape (n_cycles,)
        Per-cycle half peak-to-peak, units of ``x`` (empty if fewer than two up-crossings).
    """
    x = np.asarray(x, dtype=float)
    lo, hi = _band(fundamental_hz, band_fraction)
    fund = band_analytic_signal(x, sample_rate_hz, lo, hi).real
    up = np.nonzero((fund[:-1] < 0.0) & (fund[1:] >= 0.0))[0] + 1
    if up.size < 2:
        return np.zeros(0)
    seg = x[up[0] : up[-1]]
    idx = up[:-1] - up[0]
    return 0.5 * (np.maximum.reduceat(seg, idx) - np.minimum.reduceat(seg, idx))


def band_rms_amplitude(x: np.ndarray, sample_rate_hz: float, fundamental_hz: float, band_fraction: float = 0.25) -> float:
    """``sqrt(2) * RMS`` of ``x`` in the fundamental's band (the equivalent sinusoid's amplitude)."""
    lo, hi = _band(fundamental_hz, band_fraction)
    fund = band_analytic_signal(x, sample_rate_hz, lo, hi, taper_fraction=0.0).real
    return float(math.sqrt(2.0) * np.sqrt(np.mean(fund**2)))


def envelope_trend_statistics(
    x: np.ndarray, sample_rate_hz: float, fundamental_hz: float, band_fraction: float = 0.25, trim_cycles: float = 3.0,
    n_blocks: int = 8,
) -> tuple[float, float, float]:
    """Detrended envelope CV, its growth rate, and the growth rate's standard uncertainty.

    The envelope (``trim_cycles`` cut at each end against the filter's edge effects) is fitted by
    ``ln env = c + g t`` (least squares); the CV is that of ``env exp(-g t)``. The uncertainty of g comes from
    ``n_blocks`` consecutive blocks: the slope of the blocks' mean ``ln env`` against their centre times and
    its standard error from their scatter about that line (blocks much longer than the envelope's correlation
    time are nearly independent; a turbulence-modulated LCO gets a large uncertainty, a clean one a small one).

    Returns
    -------
    cv : float
        std / mean of the detrended envelope (NaN for a zero record).
    growth_per_s : float
        g, 1/s (positive: growing).
    growth_uncertainty_per_s : float
        Standard uncertainty of g from the block scatter, 1/s (NaN if not computable).
    """
    lo, hi = _band(fundamental_hz, band_fraction)
    env = np.abs(band_analytic_signal(x, sample_rate_hz, lo, hi))
    trim = int(trim_cycles * sample_rate_hz / fundamental_hz)
    if env.size <= 4 * trim:
        raise AnalysisInputError("record too short for the envelope statistic")
    env = env[trim:-trim]
    if not np.all(env > 0.0):
        return float("nan"), 0.0, float("nan")
    t = (np.arange(env.size) - 0.5 * (env.size - 1)) / sample_rate_hz
    log_env = np.log(env)
    g = float(np.dot(t, log_env - log_env.mean()) / np.dot(t, t))
    detrended = env * np.exp(-g * t)
    se = float("nan")
    k = env.size // n_blocks
    if n_blocks >= 3 and k >= 2:
        tb = t[: k * n_blocks].reshape(n_blocks, k).mean(axis=1)
        yb = log_env[: k * n_blocks].reshape(n_blocks, k).mean(axis=1)
        tc = tb - tb.mean()
        slope = float(np.dot(tc, yb - yb.mean()) / np.dot(tc, tc))
        resid = yb - yb.mean() - slope * tc
        se = float(math.sqrt(float(resid @ resid) / (n_blocks - 2) / float(np.dot(tc, tc))))
    return float(np.std(detrended) / np.mean(detrended)), g, se


def envelope_statistics(
    x: np.ndarray, sample_rate_hz: float, fundamental_hz: float, band_fraction: float = 0.25, trim_cycles: float = 3.0
) -> tuple[float, float]:
    """Detrended coefficient of variation of the fundamental's envelope, and its growth rate.

    See :func:`envelope_trend_statistics` (which also gives the growth rate's uncertainty).

    Returns
    -------
    cv : float
        std / mean of the detrended envelope (NaN for a zero record).
    growth_per_s : float
        g, 1/s (positive: growing).
    """
    cv, g, _ = envelope_trend_statistics(x, sample_rate_hz, fundamental_hz, band_fraction, trim_cycles)
    return cv, g


def envelope_trend(growth_per_s: float, duration_s: float, settled_change: float = 0.1,
                   growth_uncertainty_per_s: float = 0.0, coverage: float = 2.0) -> tuple[float, str]:
    """Relative change ``exp(g T) - 1`` of the fitted envelope over a record and the verdict.

    Growing (decaying) needs both ``g T > ln(1 + settled_change)`` (``< -``) and a trend beyond ``coverage``
    standard uncertainties of g (a random modulation's chance trend is no trend).

    Parameters
    ----------
    growth_per_s : float
        Fitted envelope growth rate g, 1/s.
    duration_s : float
        Record length T, s.
    settled_change : float
        Largest |relative change| (in log measure) of a settled record.
    growth_uncertainty_per_s : float
        Standard uncertainty of g, 1/s (NaN: treated as 0).
    coverage : float
        Uncertainties the trend must exceed.

    Returns
    -------
    change : float
    verdict : str
        ``"settled"``, ``"growing"`` or ``"decaying"``.
    """
    gt = growth_per_s * duration_s
    if not math.isfinite(gt):
        return float("nan"), "settled"
    se = growth_uncertainty_per_s if math.isfinite(growth_uncertainty_per_s) else 0.0
    limit = max(math.log1p(settled_change), coverage * se * duration_s)
    verdict = "growing" if gt > limit else "decaying" if gt < -limit else "settled"
    return math.expm1(gt), verdict


def envelope_cv(
    x: np.ndarray, sample_rate_hz: float, fundamental_hz: float, band_fraction: float = 0.25, trim_cycles: float = 3.0
) -> float:
    """Detrended coefficient of variation of the fundamental's envelope (:func:`envelope_statistics`)."""
    return envelope_statistics(x, sample_rate_hz, fundamental_hz, band_fraction, trim_cycles)[0]


def response_metrics(
    displacement_m: np.ndarray,
    sample_rate_hz: float,
    thickness_m: float,
    fmin_hz: float = 3.0,
    fmax_hz: float = 200.0,
    criterion: LcoCriterion = LcoCriterion(),
) -> ResponseMetrics:
    """Frequency, amplitudes, harmonics and the LCO decision for one dwell's tip displacement.

    Parameters
    ----------
    displacement_m : ndarray, shape (n,)
        Tip displacement (dynamic part, e.g. from :func:`analysis.processing.conditioning.velocity_to_displacement`), m.
    sample_rate_hz : float
        Sample rate, Hz.
    thickness_m : float
        Plate thickness h, m.
    fmin_hz, fmax_hz : float
        Band searched for the dominant frequency, Hz (``fmin`` at or above the integration's high-pass).
    criterion : LcoCriterion
        Decision thresholds.

    Returns
    -------
    ResponseMetrics
    """
    if not (math.isfinite(thickness_m) and thickness_m > 0.0):
        raise AnalysisInputError(f"plate thickness must be positive, got {thickness_m!r}")
    x = np.asarray(displacement_m, dtype=float)
    fmax = min(fmax_hz, 0.45 * sample_rate_hz)
    peak = dominant_peak(x, sample_rate_hz, fmin_hz, fmax)
    f0 = peak.frequency_hz
    if x.size / sample_rate_hz * f0 < 20.0:
        raise AnalysisInputError(
            f"dwell of {x.size / sample_rate_hz:.3g} s holds fewer than 20 cycles at {f0:.3g} Hz: too short"
        )
    halves = cycle_half_peak_to_peak(x, sample_rate_hz, f0, criterion.band_fraction)
    amp = float(np.median(halves)) if halves.size else float("nan")
    amp_rms = band_rms_amplitude(x, sample_rate_hz, f0, criterion.band_fraction)
    ratios = harmonic_ratios(x, sample_rate_hz, f0, (2, 3))
    cv, growth, growth_se = envelope_trend_statistics(x, sample_rate_hz, f0, criterion.band_fraction)
    amp_h = amp / thickness_m
    decaying = growth * x.size / sample_rate_hz < -math.log(2.0)
    change, trend = envelope_trend(growth, x.size / sample_rate_hz, criterion.settled_change, growth_se)
    is_lco = bool(cv <= criterion.max_envelope_cv and amp_h >= criterion.min_amplitude_over_h and not decaying)
    return ResponseMetrics(
        frequency_hz=f0,
        frequency_resolution_hz=peak.resolution_hz,
        amplitude_over_h=amp_h,
        amplitude_rms_over_h=amp_rms / thickness_m,
        harmonic_ratio_2=ratios.get(2, float("nan")),
        harmonic_ratio_3=ratios.get(3, float("nan")),
        envelope_cv=cv,
        envelope_growth_per_s=growth,
        n_cycles=int(halves.size),
        is_lco=is_lco,
        envelope_change=change,
        envelope_trend=trend,
        envelope_growth_uncertainty_per_s=growth_se,
    )
