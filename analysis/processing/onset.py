"""Flutter onset per angle of attack: from the LCO decisions of a sweep, and subcritically from damping.

Onset from the sweep (what the paper did)
-----------------------------------------
The dwells of one angle are sorted by speed. The onset speed is the lowest speed with an LCO that the next
``persistence - 1`` dwells confirm (default 2: one LCO dwell followed by one more; a lone LCO decision between
buffeting dwells is not an onset; the top dwell of a sweep confirms itself). The true onset lies between the
last non-LCO dwell below it and it; the reported uncertainty combines, in quadrature, half that bracket (the
speed step) and the RMS speed fluctuation of the turbulence at the onset dwell (``intensity * U``, or the
measured speed scatter). The onset frequency is the LCO frequency at the onset dwell. When the onset dwell
or a confirming dwell is still growing (:func:`analysis.processing.lco.envelope_trend`), the onset says so
(``growing_speeds_mps``): a growing LCO is an LCO, but its amplitude and frequency are not yet the limit
cycle's.

Subcritical estimate (beyond the paper; flight flutter testing practice)
------------------------------------------------------------------------
Below flutter, the damping ratio of the critical mode, measured from the turbulence-excited response at each
dwell (:func:`analysis.processing.damping.mode_damping`), falls with speed. A straight line ``zeta = a + b U`` is fitted
(least squares) to the last ``n_fit`` subcritical dwells (those nearest flutter, where the trend is closest to
linear) and extrapolated to ``zeta = 0``: ``U_0 = -a / b``, with a standard uncertainty from the fit's
covariance by the delta method. A line through a damping trend that really bends down near flutter (hard
flutter) overestimates the speed; the estimate is only as good as the dwells near the boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from analysis.inputs.recording import AnalysisInputError

__all__ = ["OnsetEstimate", "SubcriticalEstimate", "flutter_onset", "zero_damping_speed"]


@dataclass(frozen=True)
class OnsetEstimate:
    """Flutter onset of one angle from the sweep.

    Attributes
    ----------
    onset_speed_mps : float or None
        Lowest confirmed LCO speed, m/s (None: no LCO in the sweep).
    onset_frequency_hz : float or None
        LCO frequency there, Hz.
    last_stable_speed_mps : float or None
        Highest non-LCO speed below the onset, m/s (None: LCO from the first dwell).
    speed_uncertainty_mps : float or None
        Standard uncertainty of the onset speed, m/s (see module docstring).
    onset_index : int or None
        Index (in the input order) of the onset dwell.
    growing_speeds_mps : tuple of float
        Speeds of the onset's dwells (onset and confirming) whose envelope was still growing, m/s.
    """

    onset_speed_mps: float | None
    onset_frequency_hz: float | None
    last_stable_speed_mps: float | None
    speed_uncertainty_mps: float | None
    onset_index: int | None
    growing_speeds_mps: tuple[float, ...] = ()

    @property
    def used_growing_dwells(self) -> bool:
        """The onset rests on at least one dwell whose LCO was still growing."""
        return bool(self.growing_speeds_mps)


@dataclass(frozen=True)
class SubcriticalEstimate:
    """Zero-damping speed from the subcritical damping trend.

    Attributes
    ----------
    speed_mps : float or None
        Extrapolated speed of zero damping, m/s (None: no decreasing trend).
    speed_uncertainty_mps : float or None
        Its standard uncertainty from the fit, m/s.
    intercept, slope_per_mps : float
        ``a`` and ``b`` of ``zeta = a + b U``.
    speeds_fitted_mps : tuple of float
        Speeds the line was fitted to, m/s.
    """

    speed_mps: float | None
    speed_uncertainty_mps: float | None
    intercept: float
    slope_per_mps: float
    speeds_fitted_mps: tuple[float, ...]


def flutter_onset(
    speeds_mps: Sequence[float],
    is_lco: Sequence[bool],
    frequencies_hz: Sequence[float],
    speed_rms_mps: Sequence[float] | float = 0.0,
    persistence: int = 2,
    growing: Sequence[bool] | None = None,
) -> OnsetEstimate:
    """Onset speed and frequency of one angle's sweep (module docstring).

    Parameters
    ----------
    speeds_mps : sequence of float, shape (k,)
        Dwell speeds, m/s (any order).
    is_lco : sequence of bool, shape (k,)
        LCO decision per dwell.
    frequencies_hz : sequence of float, shape (k,)
        Dominant frequency per dwell, Hz.
    speed_rms_mps : float or sequence of float
        RMS speed fluctuation from turbulence (per dwell or one value), m/s.
    persistence : int
        Consecutive LCO dwells that confirm an onset (>= 1).
    growing : sequence of bool, shape (k,), optional
        Whether each dwell's envelope was still growing (reported, not used to decide).

    Returns
    -------
    OnsetEstimate
    """
    u = np.asarray(speeds_mps, dtype=float)
    lco = np.asarray(is_lco, dtype=bool)
    fr = np.asarray(frequencies_hz, dtype=float)
    if not (u.shape == lco.shape == fr.shape) or u.ndim != 1:
        raise AnalysisInputError("speeds, LCO decisions and frequencies must be 1-D arrays of equal length")
    if persistence < 1:
        raise AnalysisInputError(f"persistence must be >= 1, got {persistence}")
    rms = np.broadcast_to(np.asarray(speed_rms_mps, dtype=float), u.shape)
    grow = np.zeros(u.shape, dtype=bool) if growing is None else np.asarray(growing, dtype=bool)
    if grow.shape != u.shape:
        raise AnalysisInputError("the growing flags must have one entry per dwell")
    order = np.argsort(u, kind="stable")
    for j, i in enumerate(order):
        if not lco[i]:
            continue
        following = order[j : j + persistence]
        if not np.all(lco[following]):
            continue
        below = order[:j]
        last_stable = float(u[below[-1]]) if below.size else None
        half_step = 0.5 * (u[i] - last_stable) if last_stable is not None else float("nan")
        unc = math.hypot(half_step, float(rms[i])) if last_stable is not None else None
        grown = tuple(float(u[k]) for k in following if grow[k])
        return OnsetEstimate(float(u[i]), float(fr[i]), last_stable, unc, int(i), grown)
    return OnsetEstimate(None, None, float(u.max()) if u.size else None, None, None)


def zero_damping_speed(
    speeds_mps: Sequence[float],
    damping_ratios: Sequence[float],
    n_fit: int = 4,
) -> SubcriticalEstimate:
    """Extrapolate the critical mode's damping trend to zero (module docstring).

    Parameters
    ----------
    speeds_mps : sequence of float, shape (k,)
        Subcritical dwell speeds, m/s.
    damping_ratios : sequence of float, shape (k,)
        Critical-mode damping ratio at each, NaN where it could not be measured (left out).
    n_fit : int
        Number of highest-speed points fitted (>= 2).

    Returns
    -------
    SubcriticalEstimate
        ``speed_mps`` None when fewer than 2 usable points or the damping does not decrease with speed.
    """
    u = np.asarray(speeds_mps, dtype=float)
    z = np.asarray(damping_ratios, dtype=float)
    if u.shape != z.shape or u.ndim != 1:
        raise AnalysisInputError("speeds and damping ratios must be 1-D arrays of equal length")
    if n_fit < 2:
        raise AnalysisInputError(f"n_fit must be >= 2, got {n_fit}")
    ok = np.isfinite(u) & np.isfinite(z)
    u, z = u[ok], z[ok]
    order = np.argsort(u)[-n_fit:]
    u, z = u[order], z[order]
    if u.size < 2 or np.ptp(u) == 0.0:
        return SubcriticalEstimate(None, None, float("nan"), float("nan"), tuple(map(float, u)))
    A = np.column_stack([np.ones_like(u), u])
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    a, b = float(coef[0]), float(coef[1])
    if b >= 0.0:
        return SubcriticalEstimate(None, None, a, b, tuple(map(float, u)))
    u0 = -a / b
    dof = u.size - 2
    if dof > 0:
        resid = z - A @ coef
        s2 = float(resid @ resid) / dof
        cov = s2 * np.linalg.inv(A.T @ A)
        grad = np.array([-1.0 / b, a / b**2])
        unc = float(math.sqrt(max(0.0, grad @ cov @ grad)))
    else:
        unc = float("nan")
    return SubcriticalEstimate(u0, unc, a, b, tuple(map(float, u)))
