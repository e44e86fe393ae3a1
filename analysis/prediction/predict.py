"""Flutter predictions from the dwells below a chosen speed: each method's speed, 90 % interval and one-sided
90 % lower bound.

Methods (:func:`predict_flutter`), each fitted in dynamic pressure with the identification's sds as weights and
its interval propagated from the fit (:mod:`analysis.prediction.extrapolate`):

- ``damping_extrapolation`` (the baseline): the critical mode's damping ratio, a straight line in q through
  3 dwells, a quadratic through 4 or more; with 4 or more, its interval and lower bound are the union of the
  quadratic's and the line's (the damping first rises, then falls: the quadratic's own covariance knows nothing
  of that model-form error, and alone its interval missed U_f on 4 of 5 ROM recordings).
- ``zimmerman_weissenburger``: the flutter margin F of the critical mode and the mode it coalesces with
  (:mod:`analysis.prediction.margins`), normalised by its value at the first dwell, a quadratic in q.
- ``arma_jury``: the Jury stability parameter of the dwell's AR model (:mod:`analysis.prediction.arma`),
  normalised likewise, a quadratic in q (a line through 3 dwells).
- ``noiray_envelope``: the onset from the envelope PDF (:mod:`analysis.prediction.envelope`): between the last
  dwell whose envelope is a forced resonance and the first that is an LCO; without an LCO, the lower bound is the
  highest dwell that is significantly a resonance.

Dwells past the onset (the critical mode's damping below zero by more than 1.28 sd, an LCO envelope, or an
envelope that is not significantly a resonance, at that dwell and every faster one) are not fitted by the
subcritical methods, and are named in the note with the reason. The last is the dwell nearest flutter where the
linear model no longer holds: there the response's amplitude stiffens the plate (the identified frequency and
damping of the critical mode rise above the linear roots; with the turbulence 10 times weaker they fall back onto
them, docs/CLEARANCE.md "What limits the accuracy"), which biased every method's crossing upwards; such a dwell
below a stable one is an outlier of the identification, kept (weighted by its sd) and named. A method without enough dwells says so and names
the dwells it had; with no crossing it gives ``flutter_speed_mps = None`` and still its lower bound (the 10 %
quantile of the drawn crossings, or, when fewer than 10 % of them cross, the highest dwell flown whose margin is
positive by 1.28 sd: demonstrated stability, not an extrapolation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from analysis.prediction.extrapolate import ZeroCrossing, zero_crossing_speed
from analysis.prediction.identify import DwellIdentification
from analysis.prediction.result import FlutterPrediction
from analysis.prediction.margins import zw_margin_of_modes
from analysis.prediction.tracking import ModeTrack, coalescing_partner, critical_track, fill_track, track_modes

__all__ = ["FlutterPrediction", "AnglePrediction", "predict_flutter", "predict_angle", "METHODS", "Z_ONE_SIDED_90"]

Z_ONE_SIDED_90 = 1.2815515655446004
"""The standard normal's 90 % quantile."""

METHODS = ("zimmerman_weissenburger", "damping_extrapolation", "arma_jury", "noiray_envelope")


def _speeds(ds: Sequence[DwellIdentification]) -> str:
    return ", ".join(f"{d.speed_mps:g}" for d in ds) + " m/s" if ds else "none"


def _density(ds: Sequence[DwellIdentification]) -> float:
    return float(np.median([2.0 * d.dynamic_pressure_pa / d.speed_mps ** 2 for d in ds]))


def _from_crossing(method: str, zc: ZeroCrossing, speeds: np.ndarray, y: np.ndarray, sd: np.ndarray, note: str
                   ) -> FlutterPrediction:
    lower = zc.lower_bound_90_mps
    notes = [note] if note else []
    if zc.speed_mps is None:
        notes.append("no crossing of the fitted curve within 1.5 times the highest dwell speed")
    if lower is None:
        ok = y - Z_ONE_SIDED_90 * sd > 0.0
        if np.any(ok):
            lower = float(speeds[ok].max())
            notes.append(f"fewer than 10 % of the fit's draws cross: lower bound = the highest dwell whose margin "
                         f"is positive by 1.28 sd ({lower:g} m/s)")
        else:
            notes.append("fewer than 10 % of the fit's draws cross and no dwell is significantly stable: no bound")
    if zc.speed_mps is not None and zc.interval_90_mps is None:
        notes.append("upper end of the 90 % interval unbounded (more than 5 % of the draws do not cross)")
    if math.isfinite(zc.chi2_reduced):
        notes.append(f"reduced chi-square {zc.chi2_reduced:.2g}")
    return FlutterPrediction(method, zc.speed_mps, zc.interval_90_mps, lower, tuple(float(u) for u in speeds),
                             "; ".join(notes))


def _not_enough(method: str, used: Sequence[float], need: int, why: str = "") -> FlutterPrediction:
    had = (", ".join(f"{u:g}" for u in used) + " m/s") if len(used) else "none"
    return FlutterPrediction(method, None, None, None, tuple(float(u) for u in used),
                             f"not enough dwells: {need} needed, {len(used)} usable ({had}){'; ' + why if why else ''}")


def _fit_measure(method: str, speeds: np.ndarray, q: np.ndarray, y: np.ndarray, sd: np.ndarray, rho: float,
                 min_points: int, note: str, normalise: bool = False, both_forms: bool = False) -> FlutterPrediction:
    ok = np.isfinite(y) & np.isfinite(sd) & (sd > 0.0)
    speeds, q, y, sd = speeds[ok], q[ok], y[ok], sd[ok]
    if speeds.size < min_points:
        return _not_enough(method, speeds, min_points, note)
    if normalise:
        ref = abs(float(y[0]))
        if ref <= 0.0:
            return FlutterPrediction(method, None, None, None, tuple(speeds), "margin zero at the first dwell")
        y, sd = y / ref, sd / ref
    degree = 1 if speeds.size < 4 else 2
    zc = zero_crossing_speed(q, y, sd, rho, degree=degree)
    out = _from_crossing(method, zc, speeds, y, sd, note + (f"; degree {degree} in q" if note else f"degree {degree} in q"))
    if not both_forms or degree == 1:
        return out
    line = _from_crossing(method, zero_crossing_speed(q, y, sd, rho, degree=1), speeds, y, sd, "")
    interval = None
    if out.interval_90_mps is not None and line.interval_90_mps is not None:
        interval = (min(out.interval_90_mps[0], line.interval_90_mps[0]),
                    max(out.interval_90_mps[1], line.interval_90_mps[1]))
    lower = None
    if out.lower_bound_90_mps is not None and line.lower_bound_90_mps is not None:
        lower = min(out.lower_bound_90_mps, line.lower_bound_90_mps)
    return FlutterPrediction(method, out.flutter_speed_mps, interval, lower, out.dwells_used,
                             out.note + "; interval and lower bound: the union over the quadratic and the line in q "
                             f"(the line alone: {_fmt_speed(line.flutter_speed_mps)}, lower bound "
                             f"{_fmt_speed(line.lower_bound_90_mps)}), the data cannot tell which form holds to the "
                             "crossing")


def _fmt_speed(u: float | None) -> str:
    return "none" if u is None else f"{u:.1f} m/s"


def _damping_extrapolation(crit: ModeTrack | None, rho: float) -> FlutterPrediction:
    if crit is None:
        return _not_enough("damping_extrapolation", [], 3, "no critical mode tracked in the dwells")
    return _fit_measure("damping_extrapolation", crit.speeds_mps, crit.dynamic_pressure_pa,
                        crit.values("damping_ratio"), crit.values("damping_ratio_sd"), rho, 3,
                        f"critical mode near {crit.mean_frequency_hz:.1f} Hz", both_forms=True)


def _zw(crit: ModeTrack | None, partner: ModeTrack | None, rho: float) -> FlutterPrediction:
    method = "zimmerman_weissenburger"
    if crit is None or partner is None:
        return _not_enough(method, [], 3, "no critical mode and coalescing partner tracked")
    f_vals = []
    for mc, mp in zip(crit.modes, partner.modes):
        if mc is None or mp is None:
            f_vals.append((math.nan, math.nan))
            continue
        f_vals.append(zw_margin_of_modes(mc.frequency_hz, mc.damping_ratio, mp.frequency_hz, mp.damping_ratio,
                                         (mc.frequency_hz_sd, mc.damping_ratio_sd, mp.frequency_hz_sd,
                                          mp.damping_ratio_sd)))
    f = np.array(f_vals)
    return _fit_measure(method, crit.speeds_mps, crit.dynamic_pressure_pa, f[:, 0], f[:, 1], rho, 3,
                        f"modes near {crit.mean_frequency_hz:.1f} and {partner.mean_frequency_hz:.1f} Hz",
                        normalise=True)


def _arma(ds: Sequence[DwellIdentification], rho: float) -> FlutterPrediction:
    y = np.array([math.nan if d.stability_parameter is None else d.stability_parameter for d in ds])
    sd = np.array([math.nan if d.stability_parameter_sd is None else d.stability_parameter_sd for d in ds])
    return _fit_measure("arma_jury", np.array([d.speed_mps for d in ds]), np.array([d.dynamic_pressure_pa for d in ds]),
                        y, sd, rho, 3, "Jury stability parameter of the AR model", normalise=True)


def _past_onset(d: DwellIdentification, crit: ModeTrack | None) -> str | None:
    """Why the dwell is not a linear resonance (an LCO envelope, an envelope that is not significantly a
    resonance, the critical mode's damping significantly below zero), or None."""
    env = d.envelope
    kind = getattr(env, "classification", None) if env is not None else None
    if kind == "lco":
        return "LCO envelope"
    if kind == "undecided":
        return "envelope not a significant resonance"
    if crit is None:
        return None
    k = int(np.flatnonzero(crit.speeds_mps == d.speed_mps)[0]) if np.any(crit.speeds_mps == d.speed_mps) else -1
    m = crit.modes[k] if k >= 0 else None
    if m is not None and m.damping_ratio + Z_ONE_SIDED_90 * m.damping_ratio_sd < 0.0:
        return "damping below zero"
    return None


@dataclass(frozen=True)
class AnglePrediction:
    """One angle's identification and predictions (what the report draws).

    Attributes
    ----------
    alpha_deg : float
    dwells : tuple of DwellIdentification
        Every dwell of the angle, by speed (also those above ``below_mps``).
    predictions : tuple of FlutterPrediction
    critical, partner : ModeTrack or None
        The critical mode's track and its coalescing partner over the fitted (subcritical) dwells.
    below_mps : float or None
    """

    alpha_deg: float
    dwells: tuple[DwellIdentification, ...]
    predictions: tuple[FlutterPrediction, ...]
    critical: ModeTrack | None
    partner: ModeTrack | None
    below_mps: float | None = None

    def prediction(self, method: str) -> FlutterPrediction | None:
        """The prediction of ``method`` (None if not run)."""
        return next((p for p in self.predictions if p.method == method), None)

    def to_json(self) -> dict:
        """``{"alpha_deg", "below_mps", "predictions", "identified"}`` (the predict-flutter document's angle)."""
        return {"alpha_deg": self.alpha_deg, "below_mps": self.below_mps,
                "predictions": [p.to_json() for p in self.predictions],
                "identified": [d.to_json() for d in self.dwells]}


def predict_angle(dwells: Sequence[DwellIdentification], *, below_mps: float | None = None,
                  band_hz: tuple[float, float] = (15.0, 40.0), methods: Sequence[str] = METHODS) -> AnglePrediction:
    """:func:`predict_flutter` with the tracks it used, for one angle's dwells."""
    preds, crit, partner = _predict(dwells, below_mps, band_hz, methods)
    ds = tuple(sorted(dwells, key=lambda d: d.speed_mps))
    alpha = float(np.mean([d.alpha_deg for d in ds])) if ds else math.nan
    return AnglePrediction(alpha, ds, tuple(preds), crit, partner, below_mps)


def predict_flutter(dwells: Sequence[DwellIdentification], *, below_mps: float | None = None,
                    band_hz: tuple[float, float] = (15.0, 40.0),
                    methods: Sequence[str] = METHODS) -> list[FlutterPrediction]:
    """Every method's prediction from the dwells (of one angle) below ``below_mps`` (module docstring).

    Parameters
    ----------
    dwells : sequence of DwellIdentification
        One angle's dwells (any order).
    below_mps : float, optional
        Use only dwells with a speed below this, m/s (default: all).
    band_hz : (float, float)
        Band holding the critical mode, Hz.
    methods : sequence of str
        Which of :data:`METHODS`, in that order.

    Returns
    -------
    list of FlutterPrediction
        One per method, in the order of ``methods``.
    """
    return _predict(dwells, below_mps, band_hz, methods)[0]


def _predict(dwells: Sequence[DwellIdentification], below_mps: float | None, band_hz: tuple[float, float],
             methods: Sequence[str]) -> tuple[list[FlutterPrediction], ModeTrack | None, ModeTrack | None]:
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {unknown}; known: {', '.join(METHODS)}")
    ds = sorted((d for d in dwells if below_mps is None or d.speed_mps < below_mps), key=lambda d: d.speed_mps)
    if not ds:
        why = f"no dwell below {below_mps:g} m/s" if below_mps is not None else "no dwell"
        return [FlutterPrediction(m, None, None, None, (), f"not enough dwells: {why} (dwells: {_speeds(dwells)})")
                for m in methods], None, None
    rho = _density(ds)
    crit_all = critical_track(track_modes(ds), band_hz)
    flagged = [_past_onset(d, crit_all) for d in ds]
    # past the onset (or nearer it than the linear model holds): the flagged dwells from which every faster one
    # is flagged too; a flagged dwell below a resonance is an outlier of the identification (kept, weighted by
    # its sd), not the onset
    k = len(ds)
    while k > 0 and flagged[k - 1]:
        k -= 1
    past = ds[k:]
    sub = ds[:k]
    outliers = [d for d, f in zip(sub, flagged) if f]
    notes = []
    if past:
        why = "; ".join(f"{d.speed_mps:g}: {f}" for d, f in zip(past, flagged[k:]))
        notes.append(f"dwells past the onset left out: {_speeds(past)} ({why})")
    if outliers:
        notes.append(f"kept although unstable-looking (faster dwells are stable): {_speeds(outliers)}")
    note_past = "; ".join(notes)
    tracks = track_modes(sub) if sub else []
    crit = critical_track(tracks, band_hz) if sub else None
    partner = coalescing_partner(tracks, crit) if crit is not None else None
    if partner is not None:
        partner = fill_track(partner, sub, exclude=crit)
    makers: dict[str, Callable[[], FlutterPrediction]] = {
        "damping_extrapolation": lambda: _damping_extrapolation(crit, rho),
        "zimmerman_weissenburger": lambda: _zw(crit, partner, rho),
        "arma_jury": lambda: _arma(sub, rho),
        "noiray_envelope": lambda: _noiray(ds),
    }
    out = []
    for m in methods:
        p = makers[m]()
        if note_past and m != "noiray_envelope":
            p = FlutterPrediction(p.method, p.flutter_speed_mps, p.interval_90_mps, p.lower_bound_90_mps,
                                  p.dwells_used, "; ".join(x for x in (note_past, p.note) if x))
        out.append(p)
    return out, crit, partner


def _noiray(ds: Sequence[DwellIdentification]) -> FlutterPrediction:
    from analysis.prediction.envelope import onset_from_envelopes

    return onset_from_envelopes(ds)
