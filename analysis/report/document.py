"""The campaign report: the paper's figures as PNGs and a Markdown page with the tables.

:func:`figure_data` turns analysed dwells and angles into the arrays the plots take (pure);
:func:`write_report` draws them, writes ``report.md``, the PNGs and ``lco_comparison.json`` into a directory,
and returns the path.

Like with like: every theory-versus-experiment figure and number compares one quantity at one point. The
measured LCO is the displacement at the accelerometer (its position from the recording's run description);
it is set beside the theory evaluated at that same position (``tunnel-sim theory --point accelerometer``,
which the campaign asks for). The tip comparison uses a model-based tip estimate (the measured amplitude
times the theory's tip/sensor ratio of the LCO shape at that speed and angle), labelled as such, beside the
theory's tip. When the theory was not evaluated at the accelerometer, or with other aerodynamics than the
recording, the report says so instead of overlaying different quantities.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from analysis.report import plots
from analysis.calibration.factors import Calibration
from analysis.report.pipeline import AngleResult, DwellResult
from analysis.inputs.aero_options import describe_aero_options
from analysis.inputs.recording import Recording
from analysis.report.figure_data import (dwell_series, dwells_nearest, lco_points, normalised_amplitude_data,
                                         onset_data, subcritical_speed)
from analysis.report.theory import TheoryData

__all__ = ["FigureData", "figure_data", "lco_comparison_rows", "write_report", "identification_theory_rows"]


@dataclass
class FigureData:
    """Arrays behind the figures, per angle (keys are alpha in deg)."""

    lco_amplitude: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    lco_growing: dict[float, np.ndarray] = field(default_factory=dict)
    lco_frequency: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    normalised_amplitude: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    damping: dict[float, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    damping_fits: dict[float, tuple[float, float, float | None]] = field(default_factory=dict)
    alpha_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    onset_speed_mps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    onset_uncertainty_mps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    onset_frequency_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    subcritical_mps: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _f(x: float | None) -> float:
    return math.nan if x is None else float(x)


def figure_data(angles: Sequence[AngleResult]) -> FigureData:
    """The figures' arrays from the per-angle results (LCO dwells only in the LCO plots)."""
    fd = FigureData()
    for a in angles:
        lco = [r for r in a.dwells if r.metrics.is_lco]
        u = np.array([r.dwell.speed_set_mps for r in lco])
        fd.lco_amplitude[a.alpha_deg] = (u, np.array([r.metrics.amplitude_over_h for r in lco]))
        fd.lco_growing[a.alpha_deg] = np.array([r.metrics.envelope_trend == "growing" for r in lco], dtype=bool)
        fd.lco_frequency[a.alpha_deg] = (u, np.array([r.metrics.frequency_hz for r in lco]))
        if a.onset.onset_speed_mps:
            fd.normalised_amplitude[a.alpha_deg] = (u / a.onset.onset_speed_mps, fd.lco_amplitude[a.alpha_deg][1])
        pts = [(s, d.damping_ratio) for s, d in a.damping if d is not None]
        fd.damping[a.alpha_deg] = (np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
        fd.damping_fits[a.alpha_deg] = (a.subcritical.intercept, a.subcritical.slope_per_mps, a.subcritical.speed_mps)
    fd.alpha_deg = np.array([a.alpha_deg for a in angles])
    fd.onset_speed_mps = np.array([_f(a.onset.onset_speed_mps) for a in angles])
    fd.onset_uncertainty_mps = np.array([_f(a.onset.speed_uncertainty_mps) for a in angles])
    fd.onset_frequency_hz = np.array([_f(a.onset.onset_frequency_hz) for a in angles])
    fd.subcritical_mps = np.array([_f(_subcritical_speed(a)) for a in angles])
    return fd


_subcritical_speed = subcritical_speed


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}"


def _tip_estimates(angles: Sequence[AngleResult], theory: TheoryData) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """Per angle, the LCO dwells' model-based tip estimates (speeds, amplitude / h), NaN-free."""
    out = {}
    for a in angles:
        rows = [(r.dwell.speed_set_mps, r.theory_comparison(theory)["amplitude_tip_model_based_over_h"])
                for r in a.dwells if r.metrics.is_lco]
        rows = [(u, v) for u, v in rows if v is not None]
        out[a.alpha_deg] = (np.array([u for u, _ in rows]), np.array([v for _, v in rows]))
    return out


def _rel(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or not (math.isfinite(a) and math.isfinite(b)) or b == 0.0:
        return None
    return (a - b) / b


def lco_comparison_rows(dwells: Sequence[DwellResult], theory: TheoryData) -> list[dict]:
    """Per dwell: the measured LCO and the theory's at the same point, and the tip estimate (JSON-ready).

    Each row holds :meth:`DwellResult.to_json`'s location-named keys, :meth:`DwellResult.theory_comparison`
    and the relative differences ``rel_diff_amplitude_at_accelerometer``, ``rel_diff_frequency_at_accelerometer``
    and ``rel_diff_amplitude_tip_model_based`` (measured minus theory, over theory; null when not comparable).
    """
    rows = []
    for r in sorted(dwells, key=lambda r: (r.dwell.alpha_deg, r.dwell.speed_set_mps)):
        j = r.to_json()
        c = r.theory_comparison(theory)
        row = {k: j[k] for k in ("alpha_deg", "speed_mps", "is_lco", "envelope_trend", "envelope_change",
                                 "amplitude_at_accelerometer_over_h", "frequency_at_accelerometer_hz",
                                 "accelerometer_position_m", "static_tip_deflection_over_h")}
        row["static_tip_deflection_strain_over_h"] = row.pop("static_tip_deflection_over_h")
        row.update(c)
        row["rel_diff_amplitude_at_accelerometer"] = _rel(j["amplitude_at_accelerometer_over_h"],
                                                          c["theory_amplitude_at_accelerometer_over_h"])
        row["rel_diff_frequency_at_accelerometer"] = _rel(j["frequency_at_accelerometer_hz"],
                                                          c["theory_frequency_at_accelerometer_hz"])
        row["rel_diff_amplitude_tip_model_based"] = _rel(c["amplitude_tip_model_based_over_h"],
                                                         c["theory_amplitude_tip_over_h"])
        rows.append(row)
    return rows


def _model_branch_of(theory: TheoryData, alpha_deg: float, track) -> tuple[np.ndarray, np.ndarray] | None:
    """The model's damping over speed of the branch nearest in frequency to the tracked mode (None: no sweep)."""
    sw = theory.sweep_at(alpha_deg)
    if sw is None:
        return None
    f = track.values("frequency_hz")
    votes = []
    for u, fi in zip(track.speeds_mps, f):
        at = theory.modes_at(alpha_deg, float(u))
        if at is not None and math.isfinite(fi):
            votes.append(int(np.argmin(np.abs(at[0] - fi))))
    if not votes:
        return None
    k = max(set(votes), key=votes.count)
    return sw.speeds_mps, sw.damping_ratio[:, k]


def identification_theory_rows(angles: Sequence[AngleResult], theory: TheoryData) -> list[dict]:
    """Per angle and dwell, each identified mode beside the model's nearest branch at the same speed and angle.

    Keys per mode: ``frequency_hz``, ``frequency_hz_sd``, ``damping_ratio``, ``damping_ratio_sd``, and, when the
    theory holds a root sweep covering the speed, ``model_branch`` (1-based), ``model_frequency_hz`` (the undamped
    natural frequency |lambda| / 2 pi, like the identified one),
    ``model_damping_ratio`` and ``damping_error_over_sd`` (identified minus model, in sds); else those are null.
    """
    out = []
    for a in angles:
        if a.prediction is None:
            continue
        rows = []
        for d in a.prediction.dwells:
            at = theory.modes_at(a.alpha_deg, d.speed_mps)
            modes = []
            for m in d.modes:
                row = m.to_json() | {"model_branch": None, "model_frequency_hz": None, "model_damping_ratio": None,
                                     "damping_error_over_sd": None}
                if at is not None:
                    k = int(np.argmin(np.abs(at[0] - m.frequency_hz)))
                    zm = float(at[1][k])
                    row |= {"model_branch": k + 1, "model_frequency_hz": float(at[0][k]), "model_damping_ratio": zm,
                            "damping_error_over_sd": (m.damping_ratio - zm) / m.damping_ratio_sd
                            if m.damping_ratio_sd > 0 else None}
                modes.append(row)
            rows.append({"speed_mps": d.speed_mps, "modes": modes})
        out.append({"alpha_deg": a.alpha_deg, "dwells": rows,
                    "predictions": [q.to_json() for q in a.prediction.predictions]})
    return out


def write_report(
    out_dir: str | Path,
    dwells: Sequence[DwellResult],
    angles: Sequence[AngleResult],
    recordings: Sequence[Recording],
    calibration: Calibration,
    theory: TheoryData | None = None,
    time_history_speed_mps: float = 52.2,
    highpass_hz: float = 3.0,
    skipped_dwells: Sequence[dict] = (),
) -> Path:
    """Draw the figures, write ``report.md`` and ``lco_comparison.json`` into ``out_dir`` (created).

    ``skipped_dwells``: the set points not analysed (``analysis lco --json``'s ``skipped_dwells`` entries:
    ``alpha_deg``, ``speed_mps``, ``start_s``, ``end_s``, ``reason``); each is a row of the dwell table
    and an entry of ``lco_comparison.json``'s ``skipped_dwells``, so no dwell of the plan goes missing.

    Returns the report's path.
    """
    from daq.wire import strict_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    theory = theory or TheoryData()
    fd = figure_data(angles)
    figs: list[tuple[str, str]] = []

    def save(fig, name: str, caption: str) -> None:
        plots.save_figure(fig, out / name)
        figs.append((name, caption))

    positions = sorted({r.accelerometer_position_m for r in dwells if r.accelerometer_position_m is not None})
    acc_text = ", ".join(f"({x:.4g}, {y:.4g}) m" for x, y in positions) or "unknown (not in the run description)"
    same_point = bool(positions) and all(theory.point_matches(p) for p in positions)
    theory_acc = [c.at_point() for c in theory.lco if c.has_point] if same_point else []
    rec_models = sorted({r.aero_model for r in dwells if r.aero_model})
    rec_options = sorted({r.aero_options for r in dwells if r.aero_options is not None})

    near = dwells_nearest(dwells, time_history_speed_mps)
    by_source = {r.source: r for r in recordings}
    pairs = [dwell_series(by_source[r.source], calibration, r, highpass_hz) for r in near if r.source in by_source]
    if pairs:
        speed = max(near, key=lambda r: -abs(r.dwell.speed_set_mps - time_history_speed_mps)).dwell.speed_set_mps
        th, sp = [p[0] for p in pairs], [p[1] for p in pairs]
        save(plots.plot_time_histories(th, speed), "fig14_time_histories.png",
             f"Dynamic deflection / h at the accelerometer {acc_text} at {speed:.1f} m/s, from the integrated "
             "accelerometer (which holds no mean); the strain gauge's raw static estimate, the tip's and not the "
             "sensor's, is given in the legend, not added (cf. paper Figs. 12, 14).")
        peaks = "; ".join(f"{s.label}: FFT peak {s.peak_over_h:.3g} h, cycle amplitude {s.cycle_amplitude_over_h:.3g} h"
                          for s in sp)
        save(plots.plot_spectra(sp, speed), "fig15_fft.png",
             f"Amplitude spectrum of the deflection / h at the accelerometer at {speed:.1f} m/s over the whole dwell "
             "(Hann, coherent gain corrected: a sinusoid of amplitude A h peaks at A; zero-padded 8 times, so a "
             "tone between bins loses at most 0.25 %). The tick at the peak is the dwell's time-domain cycle "
             "amplitude: where the peak is lower, the limit cycle's amplitude and frequency wandered during the "
             f"dwell and its line is spread over several bins ({peaks}). Cf. Figs. 13, 15.")
    theory_note = ("" if same_point else
                   " The theory was not evaluated at the accelerometer (run `tunnel-sim theory --point accelerometer`):"
                   " no theory curve is drawn, rather than one at another point.")
    pts = lco_points(angles)
    spread = {a: p.spread_over_h for a, p in pts.items()}
    buffet_amp = {a: (p.buffet_speed_mps, p.buffet_amplitude_over_h) for a, p in pts.items()}
    save(plots.plot_lco_amplitude(fd.lco_amplitude, theory_acc, "accelerometer", fd.lco_growing, spread=spread,
                                  buffeting=buffet_amp),
         "fig17_lco_amplitude.png",
         f"LCO amplitude / h at the accelerometer {acc_text} versus speed per angle, measured and theory at the "
         "same point (cf. Figs. 16, 17). Bars: +/- one standard deviation of the limit cycle's envelope over the "
         "dwell (how much it varied, not the uncertainty of the mean). Grey crosses: dwells without an LCO "
         f"(buffeting; their median half peak-to-peak, a random response). Ringed: dwells still growing.{theory_note}")
    tip_est = _tip_estimates(angles, theory)
    save(plots.plot_lco_amplitude(tip_est, theory.lco if same_point else [], "tip", None,
                                  "model-based tip estimate", "theory"),
         "fig17_lco_amplitude_tip.png",
         "LCO amplitude / h at the tip: the model-based estimate (measured at-accelerometer amplitude x the "
         "theory's tip/accelerometer ratio of the LCO shape at that speed and angle; not a measurement) beside the "
         "theory's tip amplitude.")
    norm = normalised_amplitude_data(angles, theory, theory_acc)
    save(plots.plot_normalised_amplitude(norm, "accelerometer"), "fig18_normalised_amplitude.png",
         "LCO amplitude / h at the accelerometer versus U / U_flutter (cf. Fig. 18). Filled markers and dashed "
         "theory: both divided by the same speed, the model's flutter speed at that angle (in the legend), so "
         "curves that agree in m/s coincide. Open markers, dotted: the experiment over its own measured onset "
         "(the first LCO dwell, up to one speed step above the flutter speed), the paper's normalisation."
         + ("" if any(s.model_flutter_speed_mps for s in norm) else
            " No theory flutter speed was given (--theory DIR): only the onset-normalised curve is drawn."))
    save(plots.plot_lco_frequency(fd.lco_frequency, theory_acc, "accelerometer", fd.lco_growing,
                                  {a: (p.buffet_speed_mps, p.buffet_frequency_hz) for a, p in pts.items()}),
         "fig20_lco_frequency.png",
         "LCO frequency at the accelerometer versus speed per angle, theory at the same point (cf. Figs. 19, 20). "
         "Grey crosses: the dominant frequency of the dwells without an LCO (the buffeting critical mode).")
    od = onset_data(angles)
    save(plots.plot_flutter_speed(od, theory.flutter), "fig10_flutter_speed.png",
         "Flutter speed versus angle (cf. Fig. 10). Experiment: the first confirmed LCO dwell, its bar down to the "
         "last stable dwell: the flutter speed lies in that bracket, the sweep resolves it to one speed step. "
         "Subcritical: the zero-damping extrapolation with its standard uncertainty. Theory: the linear flutter "
         "speed per in-plane condition.")
    save(plots.plot_flutter_frequency(od, theory.flutter), "fig11_flutter_frequency.png",
         "Flutter frequency versus angle (cf. Fig. 11): the LCO frequency at the first LCO dwell, at the "
         "accelerometer, beside the theory's linear flutter frequency.")
    predicted = [a for a in angles if a.prediction is not None]
    if predicted:
        crit, crit_model, preds = {}, {}, {}
        for a in predicted:
            p = a.prediction
            preds[a.alpha_deg] = [(q.method, q.flutter_speed_mps, q.interval_90_mps, q.lower_bound_90_mps)
                                  for q in p.predictions]
            if p.critical is not None:
                ok = p.critical.present
                crit[a.alpha_deg] = (p.critical.speeds_mps[ok], p.critical.values("damping_ratio")[ok],
                                     p.critical.values("damping_ratio_sd")[ok])
                branch = _model_branch_of(theory, a.alpha_deg, p.critical)
                if branch is not None:
                    crit_model[a.alpha_deg] = branch
        save(plots.plot_critical_damping(crit, crit_model, preds), "damping_trend.png",
             "The critical mode's damping ratio (SSI-cov on both channels, tracked across dwells by frequency and "
             "mode shape) with 90 % error bars (block bootstrap), the model's damping of the same branch at the same "
             "speeds and angle (dashed, when the theory holds a root sweep), and the Zimmerman-Weissenburger and "
             "damping-fit predictions with their 90 % intervals on the zero line.")
        for a in predicted:
            ident = [(d.speed_mps, m.frequency_hz, m.frequency_hz_sd, m.damping_ratio, m.damping_ratio_sd)
                     for d in a.prediction.dwells for m in d.modes]
            sw = theory.sweep_at(a.alpha_deg)
            model = None if sw is None else (sw.speeds_mps, sw.natural_frequency_hz, sw.damping_ratio)
            save(plots.plot_vg_vf(a.alpha_deg, ident, model), f"vg_vf_alpha{a.alpha_deg:g}.png",
                 f"Identified modes (90 % error bars) beside the model's V-g and V-f curves at alpha = "
                 f"{a.alpha_deg:g} deg" + ("" if sw is not None else " (no root sweep in the theory: add "
                                           "`tunnel-sim flutter --sweep --json` output to the theory directory)") + ".")
        (out / "identification_vs_theory.json").write_text(
            strict_json.dumps({"angles": identification_theory_rows(predicted, theory)}, indent=1), encoding="utf-8")
    else:
        save(plots.plot_damping_trend(fd.damping, fd.damping_fits), "damping_trend.png",
             "Critical-mode damping from the turbulence response below flutter, and its extrapolation to zero.")

    comparison = lco_comparison_rows(dwells, theory)
    (out / "lco_comparison.json").write_text(
        strict_json.dumps({"dwells": comparison, "skipped_dwells": list(skipped_dwells)}, indent=1), encoding="utf-8")

    lines = ["# Flutter and LCO of the delta-wing plate: analysis report", ""]
    lines += [f"Recordings: {', '.join(sorted({r.source for r in recordings}))}.", ""]
    lines += ["## Calibration", "",
              f"- Accelerometer sensitivity {calibration.accelerometer_sensitivity_v_per_mps:.5g} "
              f"+/- {calibration.accelerometer_sensitivity_uncertainty_v_per_mps:.2g} V/(m/s) "
              f"(AC coupling {calibration.accelerometer_ac_coupling_hz:g} Hz undone).",
              f"- Strain-to-tip-deflection factor {calibration.strain_factor_m_per_v:.5g} "
              f"+/- {calibration.strain_factor_uncertainty_m_per_v:.2g} m/V. {calibration.notes}", ""]
    lines += ["## Theory beside experiment: what is compared with what", "",
              f"- Where: the measured LCO is the displacement at the accelerometer, {acc_text} (from the recording's "
              "run description), not at the tip. "
              + (f"The theory was evaluated at the same point ({theory.point_label or 'point'} "
                 f"({theory.point_m[0]:.4g}, {theory.point_m[1]:.4g}) m) and at the tip."
                 if same_point and theory.point_m is not None else
                 "The theory was NOT evaluated at that point: only the tip is available, so no theory amplitude is "
                 "set beside the measured one."),
              "- Tip: the model-based tip estimate is the measured at-accelerometer amplitude times the theory's "
              "tip/accelerometer amplitude ratio of the LCO at that speed and angle (at the nearest theory LCO speed "
              "when the theory has none there); it is not measured.",
              f"- Aerodynamics: recording made with {', '.join(rec_models) or 'an unrecorded model'}; theory LCO "
              f"with {theory.lco_model or 'an unstated model'}, theory flutter boundary with "
              f"{theory.flutter_model or 'an unstated model'}."
              + ("" if not rec_models or theory.lco_model in (None, *rec_models) else
                 " The models DIFFER: the ROM's flutter speed is about 2 % above the full lattice's, and on the quick "
                 "campaign's LCO points its LCO amplitude is 6-16 % lower and its frequency about 4.6 % lower "
                 "(docs/EXPERIMENT.md); rerun the theory with the recording's model to compare like with like."),
              f"- Aerodynamic options (`[aero]`): recording made with "
              f"{'; '.join(describe_aero_options(o) for o in rec_options) or 'not recorded'}; theory with "
              f"{describe_aero_options(theory.aero_options)}."
              + ("" if not rec_options or theory.aero_options is None or rec_options == [theory.aero_options] else
                 " The options DIFFER: the theory is not the model the recording was flown with; rerun it with the "
                 "recording's configuration (`tunnel-sim theory --config`)."), ""]
    diffs = [row for row in comparison if row["is_lco"] and row["rel_diff_amplitude_at_accelerometer"] is not None]
    if diffs:
        def stat(key: str) -> str:
            v = np.array([row[key] for row in diffs if row[key] is not None], dtype=float)
            return f"median {100 * np.median(v):+.1f} %, range {100 * v.min():+.1f} to {100 * v.max():+.1f} %" if v.size else "-"
        settled = [row for row in diffs if row["envelope_trend"] == "settled"]
        lines += [f"Measured minus theory over theory, LCO dwells ({len(diffs)}, of which {len(settled)} settled): "
                  f"amplitude at the accelerometer {stat('rel_diff_amplitude_at_accelerometer')}; frequency "
                  f"{stat('rel_diff_frequency_at_accelerometer')}; model-based tip estimate against the theory's tip "
                  f"{stat('rel_diff_amplitude_tip_model_based')}.", ""]
    corr = [row for row in comparison if row["strain_static_correction_model"] is not None
            and math.isfinite(row["strain_static_correction_model"])]
    lines += ["## Strain-derived static deflection and its error", "",
              "The strain gauge's factor is calibrated with a tip point load, so it converts root strain to tip "
              "deflection for that load's deflected shape. The aerodynamic load bends the plate in another shape "
              "(more root strain per tip deflection), so the raw estimate over-reads: on this rig about twice the "
              "true static deflection (measured against the simulator's truth: docs/EXPERIMENT.md). The model-based "
              "correction below multiplies it by the theory's ratio of tip deflection to gauge-axis curvature under "
              "the dwell's mean load, over that ratio under the tip load (measured there: within 1 % of the truth). "
              "It uses the theory at that angle and speed; at 0 deg the "
              "static deflection is too small to define it.", ""]
    if corr:
        factors = np.array([row["strain_static_correction_model"] for row in corr])
        lines += [f"Here the model's correction factor is {factors.min():.3g} to {factors.max():.3g} over "
                  f"{len(corr)} dwells: the raw strain estimate is {100 * (1 / factors.max() - 1):.0f} to "
                  f"{100 * (1 / factors.min() - 1):.0f} % above the static tip deflection the model predicts for "
                  "that load.", "",
                  "| alpha (deg) | U (m/s) | static, strain raw / h | model factor | static, corrected (model-based) / h "
                  "| theory mean tip / h |", "|---|---|---|---|---|---|"]
        for row in corr:
            lines.append(f"| {row['alpha_deg']:g} | {row['speed_mps']:.1f} | {_fmt(row['static_tip_deflection_strain_over_h'])} "
                         f"| {row['strain_static_correction_model']:.3f} | "
                         f"{_fmt(row['static_tip_deflection_model_corrected_over_h'])} | "
                         f"{_fmt(row['theory_mean_tip_deflection_over_h'])} |")
        lines.append("")
    else:
        lines += ["No correction available here (no theory data set with `strain_static_correction`, or no static "
                  "deflection to correct): the static column is the raw estimate, about twice the true static "
                  "deflection on this rig.", ""]
    h = dwells[0].thickness_m if dwells else math.nan
    lines += ["## Flutter onset per angle", "",
              f"Plate thickness h = {h * 1e3:.3g} mm. Onset: the lowest speed with an LCO confirmed by the next dwell; "
              "the flutter speed lies between the last stable dwell and it (one speed step: the sweep's resolution), "
              "so the onset reads up to one step high. +/-: half that step and the turbulence's speed RMS in "
              "quadrature. "
              "Subcritical: the Zimmerman-Weissenburger prediction from the identified dwells (next section; "
              "without identification, the critical-mode damping's straight line to zero). "
              "Growing dwells used: the onset's LCO dwells whose envelope was still growing (an LCO, not yet "
              f"settled). Theory flutter speed: {theory.flutter_model or 'unstated'} aerodynamics, zero in-plane "
              "restraint.", "",
              "| alpha (deg) | onset: first LCO dwell (m/s) | +/- (m/s) | last stable (m/s) | flutter speed within (m/s) "
              "| onset frequency (Hz) | "
              "subcritical estimate (m/s) | theory flutter speed (m/s) | theory flutter frequency (Hz) | "
              "growing dwells used |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for a in angles:
        o = a.onset
        grown = ", ".join(f"{u:g}" for u in o.growing_speeds_mps) + " m/s" if o.used_growing_dwells else "none"
        bracket = (f"{_fmt(o.last_stable_speed_mps)} .. {_fmt(o.onset_speed_mps)}"
                   if o.onset_speed_mps is not None and o.last_stable_speed_mps is not None else
                   (f"<= {_fmt(o.onset_speed_mps)}" if o.onset_speed_mps is not None else "-"))
        lines.append(f"| {a.alpha_deg:g} | {_fmt(o.onset_speed_mps)} | {_fmt(o.speed_uncertainty_mps, 2)} | "
                     f"{_fmt(o.last_stable_speed_mps)} | {bracket} | {_fmt(o.onset_frequency_hz)} | {_fmt(_subcritical_speed(a))} | "
                     f"{_fmt(theory.flutter_speed_at(a.alpha_deg))} | {_fmt(_flutter_frequency_at(theory, a.alpha_deg))} | "
                     f"{grown} |")
    if any(a.prediction is not None for a in angles):
        lines += ["", "## Flutter predictions from the identified dwells", "",
                  "Each dwell's modes by covariance-driven SSI on both channels (stabilisation diagram, block-bootstrap "
                  "sds), tracked across dwells; each method fitted in dynamic pressure and weighted by those sds "
                  "(docs/CLEARANCE.md, Methods). No crossing: no speed, and the 90 % lower bound still. Per dwell and "
                  "mode beside the model's: `identification_vs_theory.json`.", "",
                  "| alpha (deg) | method | flutter speed (m/s) | 90 % interval (m/s) | 90 % lower bound (m/s) | "
                  "dwells used (m/s) | note |", "|---|---|---|---|---|---|---|"]
        for a in angles:
            if a.prediction is None:
                continue
            for q in a.prediction.predictions:
                iv = "-" if q.interval_90_mps is None else f"{q.interval_90_mps[0]:.1f} .. {q.interval_90_mps[1]:.1f}"
                used = ", ".join(f"{u:g}" for u in q.dwells_used) or "none"
                lines.append(f"| {a.alpha_deg:g} | {q.method} | {_fmt(q.flutter_speed_mps)} | {iv} | "
                             f"{_fmt(q.lower_bound_90_mps)} | {used} | {q.note.replace('|', '/')} |")
    lines += ["", "## Dwells", "",
              f"Amplitude: median per-cycle half peak-to-peak of the displacement at the accelerometer {acc_text}, "
              "from the integrated accelerometer; RMS-based: sqrt(2) x RMS of the fundamental's band. LCO if the "
              "fundamental's envelope varies by less than 25 % (std/mean; a turbulence-excited mode gives 52 %) and "
              "the amplitude exceeds 0.1 h. Trend: the fitted envelope's change over the dwell, settled within "
              "+/- 10 % or within two standard uncertainties of the trend, else growing or decaying (for LCO dwells; a buffeting envelope's trend is random). Theory columns: the theory at the same angle and speed, at the "
              "accelerometer and at the tip; tip est.: the model-based tip estimate. Static: the root strain gauge's "
              "raw estimate of the static tip deflection (its error and the corrected value: section above).", "",
              "| alpha (deg) | U (m/s) | LCO | trend (change) | amplitude at acc. / h (LCO: the limit cycle's; no: buffeting) | theory at acc. / h | "
              "f (Hz) | theory f (Hz) | tip est. (model-based) / h | theory tip / h | RMS-based / h | 2f / f | "
              "3f / f | envelope CV | static / h |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    by_key = {(row["alpha_deg"], row["speed_mps"]): row for row in comparison}
    for r in sorted(dwells, key=lambda r: (r.dwell.alpha_deg, r.dwell.speed_set_mps)):
        m = r.metrics
        c = by_key[(r.dwell.alpha_deg, r.dwell.speed_set_mps)]
        lines.append(f"| {r.dwell.alpha_deg:g} | {r.dwell.speed_set_mps:.1f} | {'yes' if m.is_lco else 'no'} | "
                     f"{_trend_cell(m)} | {m.amplitude_over_h:.3g} | "
                     f"{_fmt(c['theory_amplitude_at_accelerometer_over_h'])} | {m.frequency_hz:.4g} | "
                     f"{_fmt(c['theory_frequency_at_accelerometer_hz'], 4)} | "
                     f"{_fmt(c['amplitude_tip_model_based_over_h']) if m.is_lco else '-'} | "
                     f"{_fmt(c['theory_amplitude_tip_over_h'])} | {m.amplitude_rms_over_h:.3g} | "
                     f"{_fmt(m.harmonic_ratio_2, 2)} | {_fmt(m.harmonic_ratio_3, 2)} | {m.envelope_cv:.2f} | "
                     f"{_fmt(r.static_tip_deflection_over_h)} |"
                     + (f" CLIPPED {100 * r.accelerometer_clipped_fraction:.2g} %" if r.accelerometer_clipped_fraction > 0 else ""))
    lines += _skipped_rows(skipped_dwells)
    if skipped_dwells:
        lines += ["", f"{len(skipped_dwells)} set point(s) of the sweep not analysed: the rows marked 'not analysed' "
                      "say why (the end of the recording or an event cut them, the fan did not settle in time, or "
                      "their data were lost)."]
    lines += ["", "## Figures", ""]
    for name, caption in figs:
        lines += [f"![{caption}]({name})", "", caption, ""]
    lines += ["Theory: " + (", ".join(theory.sources) if theory.sources else "none given (--theory DIR)."), ""]
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _skipped_rows(skipped_dwells: Sequence[dict]) -> list[str]:
    """The dwell table's rows of the set points not analysed (15 cells: angle, speed, 'not analysed', why)."""
    lines = []
    for sk in sorted(skipped_dwells, key=lambda s: (_f(s.get("alpha_deg")), _f(s.get("speed_mps")))):
        reason = str(sk.get("reason") or sk.get("status", "skipped")).replace("|", "/")
        lines.append(f"| {_fmt(sk.get('alpha_deg'), 3)} | {_f(sk.get('speed_mps')):.1f} | not analysed | "
                     f"{reason} (t = {_f(sk.get('start_s')):.2f} .. {_f(sk.get('end_s')):.2f} s) |"
                     + " - |" * 11)
    return lines


def _trend_cell(m) -> str:
    """The dwell table's trend: the verdict for an LCO; for buffeting the (random) envelope change only."""
    change = f"{100 * m.envelope_change:+.0f} %"
    return f"{m.envelope_trend} ({change})" if m.is_lco else f"- (buffeting, {change})"


def _flutter_frequency_at(theory: TheoryData, alpha_deg: float) -> float | None:
    """The theory's flutter frequency at an angle on the zero in-plane curve (else the first), Hz."""
    curves = [c for c in theory.flutter if c.label == "zero"] or list(theory.flutter)
    if not curves or curves[0].alpha_deg.size == 0:
        return None
    c = curves[0]
    ok = np.isfinite(c.frequency_hz)
    if not np.any(ok) or not c.alpha_deg[ok][0] - 1e-6 <= alpha_deg <= c.alpha_deg[ok][-1] + 1e-6:
        return None
    return float(np.interp(alpha_deg, c.alpha_deg[ok], c.frequency_hz[ok]))
