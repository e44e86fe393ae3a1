"""What each report figure draws, computed by pure functions (the plots in :mod:`analysis.report.plots` only draw it).

Each function takes analysed dwells / angles (and, for the time histories and spectra, the recording they came
from, as arrays) and returns small frozen dataclasses of arrays; the tests check these numbers against known
synthetic signals, so the figures are right by test, not only written.

==============================  ===========================================================  ==============
function                        data                                                         figure
==============================  ===========================================================  ==============
dwell_series                    deflection / h at the accelerometer versus time; its         Figs. 12-15
                                amplitude spectrum (a sinusoid of amplitude A peaks at A)
normalised_amplitude_data       LCO amplitude / h versus U over the model's flutter speed     Fig. 18
                                (both sides), and the experiment over its own onset
onset_data                      the onset bracket (last stable dwell .. first LCO dwell)      Figs. 10, 11
lco_points                      per angle the LCO dwells (amplitude, its spread over the       Figs. 16, 17,
                                dwell, frequency) and the buffeting dwells beside them        19, 20
==============================  ===========================================================  ==============
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import Recording
from analysis.processing.spectra import amplitude_spectrum
from analysis.report.pipeline import AngleResult, DwellResult, dwell_displacement
from analysis.report.theory import LcoCurve, TheoryData

__all__ = [
    "TimeHistorySeries",
    "SpectrumSeries",
    "dwell_series",
    "dwells_nearest",
    "NormalisedSeries",
    "normalised_amplitude_data",
    "OnsetData",
    "onset_data",
    "LcoPoints",
    "lco_points",
    "subcritical_speed",
    "subcritical_uncertainty",
]

_SPECTRUM_ZERO_PAD = 8
"""Zero padding of the figure's FFT: its bins are 1/8 of the unpadded spacing (fs / n) apart, so a tone between bins loses
at most 0.25 % to scalloping (Hann, a sixteenth of a bin off)."""


@dataclass(frozen=True)
class TimeHistorySeries:
    """One dwell's deflection at the accelerometer (Figs. 12, 14).

    Attributes
    ----------
    label : str
    times_s : ndarray, shape (n,)
        Time from the dwell's start, s.
    dynamic_over_h : ndarray, shape (n,)
        Dynamic deflection at the accelerometer / h (the integrated accelerometer: it holds no mean).
    static_tip_over_h : float
        The strain gauge's raw estimate of the static deflection at the tip / h (not at the sensor; NaN if none).
    speed_mps, alpha_deg : float
        The dwell's set point.
    """

    label: str
    times_s: np.ndarray
    dynamic_over_h: np.ndarray
    static_tip_over_h: float
    speed_mps: float
    alpha_deg: float


@dataclass(frozen=True)
class SpectrumSeries:
    """One dwell's amplitude spectrum of the deflection at the accelerometer / h (Figs. 13, 15).

    Attributes
    ----------
    label : str
    frequencies_hz : ndarray, shape (k,)
    amplitude_over_h : ndarray, shape (k,)
        Hann-windowed single-sided amplitude spectrum: a sinusoid of amplitude ``A h`` peaks at ``A``.
    peak_frequency_hz, peak_over_h : float
        The highest bin (of the zero-padded spectrum), Hz and / h.
    cycle_amplitude_over_h : float
        The dwell's time-domain amplitude (median half peak-to-peak per cycle) / h, for comparison.
    band_amplitude_over_h : float
        sqrt(2) x RMS of the fundamental's band / h: the amplitude of the sinusoid with the line's power. A line
        spread by amplitude or frequency wander within the dwell peaks below it.
    resolution_hz : float
        Hann equivalent noise bandwidth 1.5 / T of the dwell, Hz.
    """

    label: str
    frequencies_hz: np.ndarray
    amplitude_over_h: np.ndarray
    peak_frequency_hz: float
    peak_over_h: float
    cycle_amplitude_over_h: float
    band_amplitude_over_h: float
    resolution_hz: float


def dwells_nearest(dwells: Sequence[DwellResult], target_mps: float) -> list[DwellResult]:
    """Per angle (rounded to 1e-3 deg), the dwell whose set speed is nearest ``target_mps``; sorted by angle."""
    best: dict[float, DwellResult] = {}
    for r in dwells:
        a = round(r.dwell.alpha_deg, 3)
        if a not in best or abs(r.dwell.speed_set_mps - target_mps) < abs(best[a].dwell.speed_set_mps - target_mps):
            best[a] = r
    return [best[a] for a in sorted(best)]


def dwell_series(recording: Recording, calibration: Calibration, result: DwellResult,
                 highpass_hz: float = 3.0) -> tuple[TimeHistorySeries, SpectrumSeries]:
    """The time history and the amplitude spectrum one dwell's figures draw (Figs. 12-15).

    Parameters
    ----------
    recording : Recording
        The recording the dwell came from.
    calibration : Calibration
    result : DwellResult
        The analysed dwell (:func:`analysis.report.pipeline.analyse_dwells`).
    highpass_hz : float
        Integration high-pass corner, Hz (as in the analysis).

    Returns
    -------
    TimeHistorySeries, SpectrumSeries
    """
    d = result.dwell
    t, disp, fs = dwell_displacement(recording, calibration, d.start_s, d.end_s, highpass_hz)
    x = disp / result.thickness_m
    label = f"alpha = {d.alpha_deg:g} deg, {d.speed_set_mps:.1f} m/s"
    static = result.static_tip_deflection_over_h
    th = TimeHistorySeries(label, t - t[0], x, static, d.speed_set_mps, d.alpha_deg)
    spec = amplitude_spectrum(x, fs, zero_pad_factor=_SPECTRUM_ZERO_PAD)
    k = int(np.argmax(spec.values[1:])) + 1
    m = result.metrics
    sp = SpectrumSeries(label, spec.frequencies_hz, spec.values, float(spec.frequencies_hz[k]), float(spec.values[k]),
                        float(m.amplitude_over_h), float(m.amplitude_rms_over_h), spec.enbw_hz)
    return th, sp


@dataclass(frozen=True)
class NormalisedSeries:
    """Fig. 18 for one angle: LCO amplitude / h against speed ratios.

    Attributes
    ----------
    alpha_deg : float
    speed_mps, amplitude_over_h : ndarray, shape (n,)
        The experiment's LCO dwells.
    growing : ndarray of bool, shape (n,)
    model_flutter_speed_mps : float or None
        The theory's flutter speed at this angle (the common normaliser), m/s.
    onset_speed_mps : float or None
        The experiment's own onset (first confirmed LCO dwell), m/s.
    theory_speed_mps, theory_amplitude_over_h : ndarray, shape (m,)
        The theory's LCO at the same point as the experiment (empty when it was not evaluated there).
    """

    alpha_deg: float
    speed_mps: np.ndarray
    amplitude_over_h: np.ndarray
    growing: np.ndarray
    model_flutter_speed_mps: float | None
    onset_speed_mps: float | None
    theory_speed_mps: np.ndarray
    theory_amplitude_over_h: np.ndarray

    @property
    def by_model(self) -> np.ndarray | None:
        """U / U_flutter of the model, for the experiment (None without a model flutter speed)."""
        return None if not self.model_flutter_speed_mps else self.speed_mps / self.model_flutter_speed_mps

    @property
    def by_onset(self) -> np.ndarray | None:
        """U / U_onset of the experiment (None without an onset)."""
        return None if not self.onset_speed_mps else self.speed_mps / self.onset_speed_mps

    @property
    def theory_by_model(self) -> np.ndarray | None:
        """U / U_flutter of the model, for the theory curve."""
        return None if not self.model_flutter_speed_mps else self.theory_speed_mps / self.model_flutter_speed_mps


def normalised_amplitude_data(angles: Sequence[AngleResult], theory: TheoryData,
                              theory_curves: Sequence[LcoCurve] = ()) -> list[NormalisedSeries]:
    """Fig. 18's data: the same normaliser (the model's flutter speed) for experiment and theory.

    Parameters
    ----------
    angles : sequence of AngleResult
    theory : TheoryData
        Gives the model's flutter speed per angle (zero in-plane curve).
    theory_curves : sequence of LcoCurve
        The theory LCO at the experiment's point (none: no theory curve drawn).
    """
    out = []
    by_alpha = {round(c.alpha_deg, 6): c for c in theory_curves}
    for a in angles:
        lco = [r for r in a.dwells if r.metrics.is_lco]
        c = by_alpha.get(round(a.alpha_deg, 6))
        uf = theory.flutter_speed_at(a.alpha_deg)
        out.append(NormalisedSeries(
            a.alpha_deg,
            np.array([r.dwell.speed_set_mps for r in lco], dtype=float),
            np.array([r.metrics.amplitude_over_h for r in lco], dtype=float),
            np.array([r.metrics.envelope_trend == "growing" for r in lco], dtype=bool),
            uf if uf and math.isfinite(uf) else None,
            a.onset.onset_speed_mps,
            np.zeros(0) if c is None else np.asarray(c.speed_mps, dtype=float),
            np.zeros(0) if c is None else np.asarray(c.amplitude_over_h, dtype=float),
        ))
    return out


@dataclass(frozen=True)
class OnsetData:
    """Figs. 10 and 11: per angle, the onset and what bounds it.

    Attributes
    ----------
    alpha_deg : ndarray, shape (k,)
    onset_speed_mps : ndarray, shape (k,)
        First confirmed LCO dwell's speed, m/s (NaN: no LCO).
    last_stable_speed_mps : ndarray, shape (k,)
        The highest non-LCO dwell below it, m/s (NaN: LCO from the first dwell). The flutter speed lies in
        ``[last_stable, onset]``: the sweep resolves it to one speed step.
    onset_uncertainty_mps : ndarray, shape (k,)
        The analysis' standard uncertainty (half the step and the turbulence's speed RMS in quadrature), m/s.
    onset_frequency_hz : ndarray, shape (k,)
        LCO frequency at the onset dwell, at the accelerometer, Hz.
    subcritical_mps, subcritical_uncertainty_mps : ndarray, shape (k,)
        Zero-damping extrapolation and its standard uncertainty, m/s (NaN: none).
    """

    alpha_deg: np.ndarray
    onset_speed_mps: np.ndarray
    last_stable_speed_mps: np.ndarray
    onset_uncertainty_mps: np.ndarray
    onset_frequency_hz: np.ndarray
    subcritical_mps: np.ndarray
    subcritical_uncertainty_mps: np.ndarray

    @property
    def bracket_below_mps(self) -> np.ndarray:
        """Length of the bracket below each onset (onset - last stable), m/s; NaN where it is open."""
        return self.onset_speed_mps - self.last_stable_speed_mps


def _f(x: float | None) -> float:
    return math.nan if x is None else float(x)


def subcritical_speed(a: AngleResult) -> float | None:
    """The angle's subcritical estimate, m/s: the Zimmerman-Weissenburger prediction when the dwells were
    identified (None when it sees no crossing), else the damping line's zero."""
    if a.prediction is not None:
        zw = a.prediction.prediction("zimmerman_weissenburger")
        return None if zw is None else zw.flutter_speed_mps
    return a.subcritical.speed_mps


def subcritical_uncertainty(a: AngleResult) -> float | None:
    """Its standard uncertainty, m/s: for the ZW prediction the 90 % interval's width / (2 x 1.645) (None when the
    interval is unbounded), else the damping line's."""
    if a.prediction is not None:
        zw = a.prediction.prediction("zimmerman_weissenburger")
        iv = None if zw is None else zw.interval_90_mps
        return None if iv is None else (iv[1] - iv[0]) / (2.0 * 1.6448536269514722)
    return a.subcritical.speed_uncertainty_mps


def onset_data(angles: Sequence[AngleResult]) -> OnsetData:
    """Figs. 10 and 11's data from the per-angle results."""
    return OnsetData(
        np.array([a.alpha_deg for a in angles], dtype=float),
        np.array([_f(a.onset.onset_speed_mps) for a in angles]),
        np.array([_f(a.onset.last_stable_speed_mps) for a in angles]),
        np.array([_f(a.onset.speed_uncertainty_mps) for a in angles]),
        np.array([_f(a.onset.onset_frequency_hz) for a in angles]),
        np.array([_f(subcritical_speed(a)) for a in angles]),
        np.array([_f(subcritical_uncertainty(a)) for a in angles]),
    )


@dataclass(frozen=True)
class LcoPoints:
    """Figs. 16-17 and 19-20 for one angle: the LCO dwells and, apart, the dwells without an LCO.

    Attributes
    ----------
    speed_mps, amplitude_over_h, frequency_hz : ndarray, shape (n,)
        The LCO dwells: set speed, amplitude at the accelerometer / h (median per-cycle half peak-to-peak),
        LCO frequency, Hz.
    spread_over_h : ndarray, shape (n,)
        One standard deviation of the fundamental's envelope over the dwell / h (amplitude x envelope CV): how
        much the limit cycle's amplitude varied during the dwell, not the uncertainty of its mean.
    growing : ndarray of bool, shape (n,)
    buffet_speed_mps, buffet_amplitude_over_h, buffet_frequency_hz : ndarray, shape (m,)
        The dwells without an LCO (turbulence buffeting): their median half peak-to-peak / h and dominant
        frequency, Hz; a random response, not a limit cycle.
    """

    speed_mps: np.ndarray
    amplitude_over_h: np.ndarray
    frequency_hz: np.ndarray
    spread_over_h: np.ndarray
    growing: np.ndarray
    buffet_speed_mps: np.ndarray
    buffet_amplitude_over_h: np.ndarray
    buffet_frequency_hz: np.ndarray


def lco_points(angles: Sequence[AngleResult]) -> dict[float, LcoPoints]:
    """Per angle (deg), the LCO dwells and the buffeting dwells (:class:`LcoPoints`), sorted by speed."""
    out = {}
    for a in angles:
        lco = [r for r in a.dwells if r.metrics.is_lco]
        other = [r for r in a.dwells if not r.metrics.is_lco]

        def arr(rows: Sequence[DwellResult], f) -> np.ndarray:
            return np.array([f(r) for r in rows], dtype=float)

        out[a.alpha_deg] = LcoPoints(
            arr(lco, lambda r: r.dwell.speed_set_mps), arr(lco, lambda r: r.metrics.amplitude_over_h),
            arr(lco, lambda r: r.metrics.frequency_hz),
            arr(lco, lambda r: r.metrics.amplitude_over_h * r.metrics.envelope_cv),
            np.array([r.metrics.envelope_trend == "growing" for r in lco], dtype=bool),
            arr(other, lambda r: r.dwell.speed_set_mps), arr(other, lambda r: r.metrics.amplitude_over_h),
            arr(other, lambda r: r.metrics.frequency_hz))
    return out
