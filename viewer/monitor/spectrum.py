"""The live spectrum of a monitored run: the accelerometer's last window through the analysis's own functions.

:func:`live_spectrum` takes the spectrum, the dominant frequency and the LCO amplitude of a record with
:func:`analysis.processing.spectra.amplitude_spectrum`, :func:`analysis.processing.spectra.dominant_peak` and
:func:`analysis.processing.lco.cycle_half_peak_to_peak`, so the monitor shows what the analysis will find. The
LCO amplitude is given only when the window holds a limit cycle by the analysis's own criterion (the envelope's
coefficient of variation, :func:`analysis.processing.lco.envelope_cv`, at most ``LcoCriterion().max_envelope_cv``);
otherwise the monitor says "no oscillation" rather than the amplitude of noise or of a wandering random response.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LiveSpectrum", "live_spectrum"]


@dataclass
class LiveSpectrum:
    """The live spectrum of the last window: frequencies (k,) Hz, amplitudes (k,) V, the dominant peak
    (Hz, V), the envelope's coefficient of variation at that frequency and the LCO amplitude estimate (median
    half peak-to-peak per cycle, V; None under 2 cycles or when the window holds no limit cycle)."""

    frequencies_hz: np.ndarray
    amplitude_v: np.ndarray
    dominant_hz: float
    dominant_amplitude_v: float
    lco_amplitude_v: float | None
    envelope_cv: float | None = None

    @property
    def oscillation(self) -> str:
        """``"LCO amplitude 0.412 V"`` or ``"no oscillation"``."""
        return "no oscillation" if self.lco_amplitude_v is None else f"LCO amplitude {self.lco_amplitude_v:.3g} V"


def live_spectrum(volts: np.ndarray, sample_rate_hz: float, fmin_hz: float = 3.0,
                  fmax_hz: float = 200.0) -> LiveSpectrum:
    """Spectrum, dominant frequency and LCO amplitude of a record with the analysis's own functions.

    Parameters
    ----------
    volts : ndarray (n,)
        The last samples of the accelerometer, V.
    sample_rate_hz : float
    fmin_hz, fmax_hz : float
        Band searched for the dominant peak (clipped to the Nyquist frequency), Hz.
    """
    from analysis.processing.lco import LcoCriterion, cycle_half_peak_to_peak, envelope_cv
    from analysis.processing.spectra import amplitude_spectrum, dominant_peak

    x = np.asarray(volts, dtype=float)
    fmax = min(fmax_hz, 0.5 * sample_rate_hz)
    spec = amplitude_spectrum(x, sample_rate_hz)
    keep = spec.frequencies_hz <= fmax
    peak = dominant_peak(x, sample_rate_hz, fmin_hz, fmax)
    cycles = cycle_half_peak_to_peak(x, sample_rate_hz, peak.frequency_hz)
    try:
        cv: float | None = float(envelope_cv(x, sample_rate_hz, peak.frequency_hz))
    except Exception:  # too short a record for the envelope: no claim of a limit cycle
        cv = None
    steady = cv is not None and np.isfinite(cv) and cv <= LcoCriterion().max_envelope_cv
    return LiveSpectrum(spec.frequencies_hz[keep], spec.values[keep], float(peak.frequency_hz), float(peak.amplitude),
                        float(np.median(cycles)) if cycles.size >= 2 and steady else None, cv)
