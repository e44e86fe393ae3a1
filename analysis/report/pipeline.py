"""The test procedure's analysis of a sweep: dwells -> per-dwell response -> onset per angle.

Pure: takes a :class:`~analysis.inputs.recording.Recording` and a :class:`~analysis.calibration.factors.Calibration`,
returns dataclasses; no file I/O (the CLI does that).

Per dwell: the accelerometer volts over the dwell plus a margin on each side
(:func:`analysis.processing.conditioning.integration_margin_s`) are converted to velocity and integrated to
displacement, then cropped to the dwell; :func:`analysis.processing.lco.response_metrics` gives amplitude, frequency,
harmonics and the decision. The static tip deflection is the calibrated strain over the dwell minus the
baseline: the mean of the run's own wind-off readings, interpolated linearly in time between the wind-off
segments before and after the dwell (the bridge drifts), or the one available, or the calibration's baseline
when the run has none. Wind-off segments with a static calibration load on are not baselines. For non-LCO dwells the damping of the critical mode is measured in a band around the
expected flutter frequency (``critical_band_hz``, default 15-40 Hz: above first bending, holding the first
torsion mode that goes unstable; narrowed to 0.7-1.4 times the onset frequency once an onset is found).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from analysis.calibration.factors import Calibration
from analysis.processing.conditioning import integration_margin_s, velocity_to_displacement, volts_to_velocity
from analysis.processing.damping import DampingEstimate, mode_damping
from analysis.processing.lco import LcoCriterion, ResponseMetrics, response_metrics
from analysis.processing.onset import OnsetEstimate, SubcriticalEstimate, flutter_onset, zero_damping_speed
from analysis.inputs.aero_options import describe_aero_options
from analysis.inputs.recording import AnalysisInputError, Recording
from analysis.processing.segmentation import Dwell, SkippedDwell, find_dwells, find_wind_off, missing_set_points
from analysis.processing.spectra import dominant_peak
from analysis.report.theory import TheoryData

if TYPE_CHECKING:  # the prediction (and scipy.signal's import, a third of a second) only when it is asked for
    from analysis.prediction.identify import DwellIdentification
    from analysis.prediction.predict import AnglePrediction

__all__ = [
    "AnalysisSettings",
    "DwellResult",
    "AngleResult",
    "resolve_thickness_m",
    "dwell_displacement",
    "analyse_dwells",
    "analyse_flutter",
]


@dataclass(frozen=True)
class AnalysisSettings:
    """Knobs of the sweep analysis (defaults suit the paper's rig).

    Attributes
    ----------
    highpass_hz : float
        Integration high-pass corner, Hz (below the 7.5 Hz first mode).
    settle_s, min_duration_s : float
        Dwell settling time and shortest dwell, s.
    fmin_hz, fmax_hz : float
        Dominant-frequency search band, Hz.
    criterion : LcoCriterion
        LCO decision thresholds.
    critical_band_hz : tuple of float
        Band searched for the critical mode below flutter, Hz.
    persistence : int
        LCO dwells confirming an onset.
    n_fit : int
        Subcritical points in the zero-damping fit.
    alpha_tolerance_deg : float
        Dwells whose angles differ by less than this belong to one angle, deg.
    """

    highpass_hz: float = 3.0
    settle_s: float = 5.0
    min_duration_s: float = 4.0
    fmin_hz: float = 3.0
    fmax_hz: float = 200.0
    criterion: LcoCriterion = field(default_factory=LcoCriterion)
    critical_band_hz: tuple[float, float] = (15.0, 40.0)
    persistence: int = 2
    n_fit: int = 4
    alpha_tolerance_deg: float = 0.05


@dataclass(frozen=True)
class DwellResult:
    """One analysed dwell.

    Attributes
    ----------
    dwell : Dwell
    metrics : ResponseMetrics
    static_tip_deflection_over_h : float
        Static tip deflection from the strain gauge / h (order-of-magnitude estimate).
    strain_baseline_source : str
        ``"wind-off interpolated"``, ``"wind-off before"``, ``"wind-off after"`` or ``"calibration"``.
    thickness_m : float
        h used, m.
    critical_mode : DampingEstimate or None
        Damping of the critical mode from the random response (non-LCO dwells; None when not measurable).
    accelerometer_clipped_fraction : float
        Fraction of the dwell's accelerometer samples at the digitiser's full scale (NaN: range unknown). Any
        clipping makes the amplitude an underestimate; lower the sensitivity or raise the range.
    source : str
        The recording the dwell came from.
    accelerometer_position_m : tuple of float or None
        Where the accelerometer was, (x, y) m, from the recording's run description: the amplitudes are the
        displacement there, not at the tip.
    aero_model : str or None
        The aerodynamic model the recording was made with (its run description), None if not recorded.
    aero_options : tuple of str or None
        The aerodynamic options it was made with (``()``: the linear lattice), None if not recorded.
    """

    dwell: Dwell
    metrics: ResponseMetrics
    static_tip_deflection_over_h: float
    strain_baseline_source: str
    thickness_m: float
    critical_mode: DampingEstimate | None = None
    source: str = ""
    accelerometer_clipped_fraction: float = float("nan")
    accelerometer_position_m: tuple[float, float] | None = None
    aero_model: str | None = None
    aero_options: tuple[str, ...] | None = None

    def to_json(self) -> dict:
        """The ``analysis lco --json`` record of this dwell (keys fixed by the issue, plus extras).

        ``amplitude_over_h`` (kept for scripts) is the displacement at the accelerometer, as
        ``amplitude_at_accelerometer_over_h`` says; ``static_tip_deflection_over_h`` is the strain gauge's
        estimate of the static deflection at the tip (the calibration load's point).
        """
        m = self.metrics
        return {
            "speed_mps": self.dwell.speed_set_mps,
            "alpha_deg": self.dwell.alpha_deg,
            "amplitude_over_h": m.amplitude_over_h,
            "amplitude_at_accelerometer_over_h": m.amplitude_over_h,
            "amplitude_rms_at_accelerometer_over_h": m.amplitude_rms_over_h,
            "frequency_at_accelerometer_hz": m.frequency_hz,
            "accelerometer_position_m": None if self.accelerometer_position_m is None else list(self.accelerometer_position_m),
            "envelope_trend": m.envelope_trend,
            "envelope_change": m.envelope_change,
            "envelope_growth_uncertainty_per_s": m.envelope_growth_uncertainty_per_s,
            "recording_aero_model": self.aero_model,
            "recording_aero_options": None if self.aero_options is None else list(self.aero_options),
            "frequency_hz": m.frequency_hz,
            "static_tip_deflection_over_h": self.static_tip_deflection_over_h,
            "amplitude_rms_over_h": m.amplitude_rms_over_h,
            "is_lco": m.is_lco,
            "envelope_cv": m.envelope_cv,
            "envelope_growth_per_s": m.envelope_growth_per_s,
            "harmonic_ratio_2": m.harmonic_ratio_2,
            "harmonic_ratio_3": m.harmonic_ratio_3,
            "frequency_resolution_hz": m.frequency_resolution_hz,
            "speed_mean_mps": self.dwell.speed_mean_mps,
            "speed_std_mps": self.dwell.speed_std_mps,
            "start_s": self.dwell.start_s,
            "end_s": self.dwell.end_s,
            "n_cycles": m.n_cycles,
            "strain_baseline_source": self.strain_baseline_source,
            "critical_mode_damping_ratio": None if self.critical_mode is None else self.critical_mode.damping_ratio,
            "critical_mode_frequency_hz": None if self.critical_mode is None else self.critical_mode.frequency_hz,
            "source": self.source,
            "accelerometer_clipped_fraction": self.accelerometer_clipped_fraction,
        }

    def theory_comparison(self, theory: TheoryData) -> dict:
        """This dwell beside the theory at the same angle and speed, quantity by quantity at the same point.

        Keys: ``theory_at_accelerometer`` (bool: the theory was evaluated at this recording's accelerometer
        position), ``theory_amplitude_at_accelerometer_over_h`` / ``theory_frequency_at_accelerometer_hz``
        (null unless it was), ``theory_amplitude_tip_over_h`` / ``theory_frequency_tip_hz``,
        ``tip_over_accelerometer_ratio_model`` (the theory's tip/sensor amplitude ratio of the LCO shape at
        ``ratio_speed_mps``), ``amplitude_tip_model_based_over_h`` (the measured at-sensor amplitude times that
        ratio: a model-based tip estimate, not a measurement), ``theory_lco_model``, ``recording_aero_model``,
        ``same_aero_model``, ``theory_aero_options``, ``recording_aero_options``, ``same_aero_options`` and ``theory_note`` (what could not be compared, in words). For the static
        deflection (at the tip, where the strain calibration's load set it): ``theory_mean_tip_deflection_over_h``
        and ``static_tip_deflection_model_corrected_over_h``, the strain estimate times the model's factor from
        the tip-load shape to this load's shape (model-based).
        """
        nan = float("nan")
        at = theory.lco_at(self.dwell.alpha_deg, self.dwell.speed_set_mps)
        same_point = theory.point_matches(self.accelerometer_position_m)
        notes = []
        if at is None:
            notes.append("no theory LCO at this angle and speed")
        if not same_point:
            where = "unknown" if self.accelerometer_position_m is None else "(%.4g, %.4g) m" % self.accelerometer_position_m
            there = "the tip only" if theory.point_m is None else "(%.4g, %.4g) m" % theory.point_m
            notes.append(f"theory taken at {there}, the accelerometer was at {where}: no at-accelerometer comparison")
        same_model = None
        if theory.lco_model is not None and self.aero_model is not None:
            same_model = theory.lco_model == self.aero_model
            if not same_model:
                notes.append(f"theory LCO with the {theory.lco_model} aerodynamics, the recording with {self.aero_model}")
        same_options = None
        if theory.aero_options is not None and self.aero_options is not None:
            same_options = theory.aero_options == self.aero_options
            if not same_options:
                notes.append(f"theory with the aerodynamic options {describe_aero_options(theory.aero_options)}, the "
                             f"recording with {describe_aero_options(self.aero_options)}")
        ratio = at.tip_over_point_ratio if (at is not None and same_point) else nan
        amp = self.metrics.amplitude_over_h
        corr = at.strain_static_correction if at is not None else nan
        static_corr = self.static_tip_deflection_over_h * corr
        return {
            "theory_at_accelerometer": same_point,
            "theory_amplitude_at_accelerometer_over_h": at.amplitude_at_point_over_h if (at and same_point) else None,
            "theory_frequency_at_accelerometer_hz": at.frequency_at_point_hz if (at and same_point) else None,
            "theory_amplitude_tip_over_h": at.amplitude_tip_over_h if at else None,
            "theory_frequency_tip_hz": at.frequency_tip_hz if at else None,
            "tip_over_accelerometer_ratio_model": ratio,
            "ratio_speed_mps": at.ratio_speed_mps if (at is not None and same_point) else None,
            "amplitude_tip_model_based_over_h": amp * ratio if math.isfinite(ratio) else None,
            "theory_lco_model": theory.lco_model,
            "recording_aero_model": self.aero_model,
            "same_aero_model": same_model,
            "theory_aero_options": None if theory.aero_options is None else list(theory.aero_options),
            "recording_aero_options": None if self.aero_options is None else list(self.aero_options),
            "same_aero_options": same_options,
            "theory_mean_tip_deflection_over_h": at.mean_tip_over_h if at else None,
            "strain_static_correction_model": corr,
            "static_tip_deflection_model_corrected_over_h": static_corr if math.isfinite(static_corr) else None,
            "theory_note": "; ".join(notes),
        }


@dataclass(frozen=True)
class AngleResult:
    """Flutter results of one angle.

    Attributes
    ----------
    alpha_deg : float
    onset : OnsetEstimate
    subcritical : SubcriticalEstimate
    damping : tuple of (speed_mps, DampingEstimate or None)
        Critical-mode damping per subcritical dwell.
    dwells : tuple of DwellResult
        The angle's dwells sorted by speed.
    prediction : AnglePrediction or None
        The identified modes and every method's flutter prediction (:mod:`analysis.prediction`), when the
        dwells were identified.
    """

    alpha_deg: float
    onset: OnsetEstimate
    subcritical: SubcriticalEstimate
    damping: tuple[tuple[float, DampingEstimate | None], ...]
    dwells: tuple[DwellResult, ...]
    prediction: AnglePrediction | None = None

    def to_json(self) -> dict:
        """The ``analysis flutter --json`` record of this angle (keys fixed by the issue, plus extras).

        With a prediction, ``subcritical_estimate_mps`` is the Zimmerman-Weissenburger prediction (null when it
        sees no crossing) with its ``subcritical_estimate_interval_90_mps`` and
        ``subcritical_estimate_lower_bound_90_mps``, ``critical_mode_damping`` is the tracked critical mode with
        its sd, and ``predictions`` / ``identified`` are those of ``analysis predict-flutter``; the straight line
        through one channel's damping stays as ``damping_line_estimate_mps``.
        """
        s = self.subcritical
        doc = self._line_json()
        p = self.prediction
        if p is None:
            return doc
        zw = p.prediction("zimmerman_weissenburger")
        doc["damping_line_estimate_mps"] = s.speed_mps
        doc["subcritical_estimate_method"] = "zimmerman_weissenburger"
        doc["subcritical_estimate_mps"] = None if zw is None else zw.flutter_speed_mps
        iv = None if zw is None else zw.interval_90_mps
        doc["subcritical_estimate_interval_90_mps"] = None if iv is None else list(iv)
        doc["subcritical_estimate_uncertainty_mps"] = None if iv is None else 0.5 * (iv[1] - iv[0])
        doc["subcritical_estimate_lower_bound_90_mps"] = None if zw is None else zw.lower_bound_90_mps
        doc["subcritical_speeds_fitted_mps"] = [] if zw is None else list(zw.dwells_used)
        crit = p.critical
        if crit is not None:
            doc["critical_mode_damping"] = [
                {"speed_mps": float(u), "damping_ratio": None if m is None else m.damping_ratio,
                 "damping_ratio_sd": None if m is None else m.damping_ratio_sd,
                 "frequency_hz": None if m is None else m.frequency_hz}
                for u, m in zip(crit.speeds_mps, crit.modes)]
        doc["predictions"] = [q.to_json() for q in p.predictions]
        doc["identified"] = [d.to_json() for d in p.dwells]
        return doc

    def _line_json(self) -> dict:
        o, s = self.onset, self.subcritical
        return {
            "alpha_deg": self.alpha_deg,
            "onset_speed_mps": o.onset_speed_mps,
            "onset_frequency_hz": o.onset_frequency_hz,
            "subcritical_estimate_mps": s.speed_mps,
            "onset_speed_uncertainty_mps": o.speed_uncertainty_mps,
            "last_stable_speed_mps": o.last_stable_speed_mps,
            "onset_used_growing_dwells": o.used_growing_dwells,
            "onset_growing_speeds_mps": list(o.growing_speeds_mps),
            "subcritical_estimate_uncertainty_mps": s.speed_uncertainty_mps,
            "subcritical_speeds_fitted_mps": list(s.speeds_fitted_mps),
            "critical_mode_damping": [
                {"speed_mps": u, "damping_ratio": None if d is None else d.damping_ratio,
                 "frequency_hz": None if d is None else d.frequency_hz}
                for u, d in self.damping
            ],
        }


def resolve_thickness_m(recording: Recording, calibration: Calibration, thickness_m: float | None = None) -> float:
    """Plate thickness h: the explicit value, else the recording's run description, else the calibration's.

    Raises
    ------
    AnalysisInputError
        If none gives it.
    """
    for value in (thickness_m, recording.thickness_m, calibration.thickness_m):
        if value is not None:
            if not (math.isfinite(value) and value > 0.0):
                raise AnalysisInputError(f"plate thickness must be positive, got {value!r}")
            return float(value)
    raise AnalysisInputError(
        "plate thickness h is unknown: not in the recording's run description (material.thickness_m), not in "
        "the calibration file; pass it explicitly"
    )


def dwell_displacement(
    recording: Recording, calibration: Calibration, start_s: float, end_s: float, highpass_hz: float = 3.0
) -> tuple[np.ndarray, np.ndarray, float]:
    """Tip displacement from the accelerometer over ``[start_s, end_s)``.

    Returns
    -------
    times_s : ndarray, shape (n,)
    displacement_m : ndarray, shape (n,)
    sample_rate_hz : float
    """
    acc = recording.accelerometer_v
    if acc is None:
        raise AnalysisInputError("the recording has no accelerometer channel")
    margin = integration_margin_s(highpass_hz)
    seg = acc.between(start_s - margin, end_s + margin)
    volts, fs = seg.uniform_values()
    velocity = volts_to_velocity(volts, calibration.accelerometer_sensitivity_v_per_mps)
    disp = velocity_to_displacement(velocity, fs, highpass_hz, calibration.accelerometer_ac_coupling_hz)
    keep = (seg.times_s >= start_s) & (seg.times_s < end_s)
    return seg.times_s[keep], disp[keep], fs


def _strain_baseline(recording: Recording, calibration: Calibration, wind_off: list[Dwell], dwell: Dwell) -> tuple[float, str]:
    strain = recording.strain_v
    assert strain is not None
    means = []
    for seg in wind_off:
        vals = strain.between(seg.start_s, seg.end_s).values
        if vals.size:
            means.append((0.5 * (seg.start_s + seg.end_s), float(np.mean(vals))))
    before = [m for m in means if m[0] <= dwell.start_s]
    after = [m for m in means if m[0] >= dwell.end_s]
    if before and after:
        (t0, v0), (t1, v1) = before[-1], after[0]
        tm = 0.5 * (dwell.start_s + dwell.end_s)
        return v0 + (v1 - v0) * (tm - t0) / (t1 - t0), "wind-off interpolated"
    if before:
        return before[-1][1], "wind-off before"
    if after:
        return after[0][1], "wind-off after"
    return calibration.strain_baseline_v, "calibration"


def _static_load_intervals(recording: Recording) -> list[tuple[float, float]]:
    """Intervals with a static calibration load on the plate (not a wind-off baseline), s."""
    from analysis.calibration.records import BOUNDARY_EVENT_KINDS

    boundaries = sorted(e.time_s for e in recording.events_of(*BOUNDARY_EVENT_KINDS))
    out = []
    for e in recording.events_of("calibration"):
        if str(e.payload.get("fixture", "")).lower() != "static_load" or e.payload.get("tip_deflection_m") in (0, 0.0, None):
            continue
        later = [t for t in boundaries if t > e.time_s]
        out.append((e.time_s, later[0] if later else math.inf))
    return out


def analyse_dwells(
    recording: Recording,
    calibration: Calibration,
    thickness_m: float | None = None,
    settings: AnalysisSettings = AnalysisSettings(),
    on_skipped: Callable[..., None] | None = None,
) -> list[DwellResult]:
    """Segment the sweep and analyse every dwell (module docstring).

    Every set point of the sweep is either analysed or told to ``on_skipped(dwell, spans, reason)``: a
    dwell whose samples (with the integration margin) touch a span where the recording lost data
    (``recording.damaged_s``; ``spans`` lists them, reason ``"data lost"``), and each set point that gives no
    dwell at all (:class:`analysis.processing.segmentation.SkippedDwell`: cut by the end of the recording or
    an event, never settled, too short, or commanded but absent from the tunnel state; ``spans`` empty).

    Returns
    -------
    list of DwellResult
        In time order.

    Raises
    ------
    AnalysisInputError
        If the recording lacks the tunnel state or the accelerometer, or holds no settled dwell.
    """
    if recording.tunnel is None:
        raise AnalysisInputError("the recording has no tunnel-state channel: cannot find the dwells")
    h = resolve_thickness_m(recording, calibration, thickness_m)
    unanalysable: list[SkippedDwell] = []
    dwells = find_dwells(recording.tunnel, recording.events, settings.settle_s, min_duration_s=settings.min_duration_s,
                         skipped=unanalysable)
    unanalysable += missing_set_points(recording.tunnel, recording.events)
    if on_skipped is not None:
        for s in sorted(unanalysable, key=lambda s: s.start_s):
            on_skipped(s, [], s.reason)
    if not dwells:
        raise AnalysisInputError("no settled dwell in the recording (tunnel never held a speed set point)")
    loaded = _static_load_intervals(recording)
    wind_off = [w for w in find_wind_off(recording.tunnel, recording.events)
                if not any(w.start_s < b and a < w.end_s for a, b in loaded)]
    out = []
    margin_s = integration_margin_s(settings.highpass_hz)
    for d in dwells:
        lost = recording.damage_touching(d.start_s - margin_s, d.end_s + margin_s)
        if lost:
            if on_skipped is not None:
                on_skipped(d, lost, "data lost")
            continue
        _, disp, fs = dwell_displacement(recording, calibration, d.start_s, d.end_s, settings.highpass_hz)
        metrics = response_metrics(disp, fs, h, max(settings.fmin_hz, settings.highpass_hz), settings.fmax_hz, settings.criterion)
        static = float("nan")
        source = "none"
        if recording.strain_v is not None:
            vals = recording.strain_v.between(d.start_s, d.end_s).values
            if vals.size:
                base, source = _strain_baseline(recording, calibration, wind_off, d)
                static = (float(np.mean(vals)) - base) * calibration.strain_factor_m_per_v / h
        critical = None
        if not metrics.is_lco:
            lo, hi = settings.critical_band_hz
            try:
                peak = dominant_peak(disp, fs, lo, min(hi, 0.45 * fs))
                critical = mode_damping(disp, fs, peak.frequency_hz)
            except AnalysisInputError:
                critical = None
        clipped = recording.accelerometer_v.between(d.start_s, d.end_s).clipped_fraction()
        out.append(DwellResult(d, metrics, static, source, h, critical, recording.source, clipped,
                               recording.accelerometer_position_m, recording.aero_model, recording.aero_options))
    return out


def _group_by_alpha(results: list[DwellResult], tol: float) -> list[list[DwellResult]]:
    groups: list[list[DwellResult]] = []
    for r in sorted(results, key=lambda r: r.dwell.alpha_deg):
        if groups and abs(groups[-1][0].dwell.alpha_deg - r.dwell.alpha_deg) < tol:
            groups[-1].append(r)
        else:
            groups.append([r])
    return groups


def analyse_flutter(
    results: list[DwellResult],
    turbulence_intensity: float | None = None,
    settings: AnalysisSettings = AnalysisSettings(),
    identified: list[DwellIdentification] | None = None,
) -> list[AngleResult]:
    """Onset and subcritical estimate per angle of attack, from analysed dwells (of one or more recordings).

    Parameters
    ----------
    results : list of DwellResult
        From :func:`analyse_dwells`.
    turbulence_intensity : float, optional
        sigma_u / U for the onset's speed uncertainty (default: the measured speed scatter of the dwells;
        the CLI passes the run description's ``tunnel.turbulence.intensity``).
    settings : AnalysisSettings
    identified : list of DwellIdentification, optional
        The dwells' identifications (:func:`analysis.prediction.recording.identify_recording`): each angle then
        carries its :class:`AnglePrediction` (critical band ``settings.critical_band_hz``).

    Returns
    -------
    list of AngleResult
        Sorted by angle.
    """
    if not results:
        raise AnalysisInputError("no analysed dwells")
    out = []
    for group in _group_by_alpha(results, settings.alpha_tolerance_deg):
        group = sorted(group, key=lambda r: r.dwell.speed_set_mps)
        speeds = [r.dwell.speed_set_mps for r in group]
        rms = [
            (turbulence_intensity * r.dwell.speed_set_mps) if turbulence_intensity is not None else r.dwell.speed_std_mps
            for r in group
        ]
        onset = flutter_onset(speeds, [r.metrics.is_lco for r in group], [r.metrics.frequency_hz for r in group],
                              rms, settings.persistence, [r.metrics.envelope_trend == "growing" for r in group])
        damping: list[tuple[float, DampingEstimate | None]] = []
        for r in group:
            if onset.onset_speed_mps is not None and r.dwell.speed_set_mps >= onset.onset_speed_mps:
                break
            if not r.metrics.is_lco:
                damping.append((r.dwell.speed_set_mps, r.critical_mode))
        sub = zero_damping_speed(
            [u for u, _ in damping], [float("nan") if d is None else d.damping_ratio for _, d in damping], settings.n_fit
        )
        alpha = float(np.mean([r.dwell.alpha_deg for r in group]))
        pred = None
        if identified is not None:
            mine = [d for d in identified if abs(d.alpha_deg - alpha) < settings.alpha_tolerance_deg]
            if mine:
                from analysis.prediction.predict import predict_angle

                pred = predict_angle(mine, band_hz=settings.critical_band_hz)
        out.append(AngleResult(alpha, onset, sub, tuple(damping), tuple(group), pred))
    return out
