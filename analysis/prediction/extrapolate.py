"""Where a stability measure fitted in dynamic pressure reaches zero, with an interval from the fit's covariance.

One concept, shared by every method: the measure ``y_k`` (damping, flutter margin, stability parameter) at the
dwells' dynamic pressures ``q_k`` with standard deviations ``s_k`` is fitted by weighted least squares with a
polynomial of degree ``degree`` in ``x = q / q_max``. The coefficients' covariance is ``(X^T W X)^-1``, scaled
by the reduced chi-square when that exceeds 1 (the scatter is larger than the sds say: the data's own word is
taken). The zero crossing is the first root above the lowest fitted q where the polynomial goes from positive to
negative, searched up to ``max_speed_factor`` (1.5) times the highest dwell speed (a quadratic's crossing further out is no
statement about the wing). The interval propagates the fit:
``n_draws`` coefficient vectors drawn from the fit's normal distribution give a distribution of crossing speeds
(no crossing counts as infinitely far); its 5 and 95 % quantiles are the 90 % interval (None when the 95 %
quantile is no crossing) and its 10 % quantile the one-sided 90 % lower bound.

The covariance knows the scatter the sds promise, not a systematic error of some dwells (on the ROM's recordings the
dwells nearest flutter carry an amplitude-stiffened damping, a bias the bootstrap sd of a dwell does not see, and
their reduced chi-square stayed below 1). So, with ``2 (degree + 1)`` dwells or more, a bootstrap over the dwells
(``n_boot`` refits of dwells drawn with replacement, each weighted by its sd) gives a second distribution of
crossings, and the interval and lower bound are the wider of the two: the data's own scatter about the curve, and
its dependence on single dwells, are in it. Measured on 12 paper-plan recordings of the ROM (4 cases, 3 seeds):
the Zimmerman-Weissenburger interval's coverage of U_f went from 0.58 to 0.83, its lower bound's from 0.67 to
0.92 (docs/CLEARANCE.md, "What limits the accuracy"). With fewer dwells a bootstrap over them says little (a
resample of 4 points is often degenerate) and the covariance alone is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ZeroCrossing", "zero_crossing_speed"]


@dataclass(frozen=True)
class ZeroCrossing:
    """A fitted measure's zero crossing.

    Attributes
    ----------
    speed_mps : float or None
        Of the fitted polynomial (None: no crossing).
    interval_90_mps : (float, float) or None
    lower_bound_90_mps : float or None
        10 % quantile of the drawn crossings (None when fewer than 10 % of the draws cross).
    coefficients : ndarray, shape (degree + 1,)
        In ``x = q / q_max``, lowest power first.
    covariance : ndarray, shape (degree + 1, degree + 1)
    chi2_reduced : float
        NaN with no degrees of freedom.
    crossing_fraction : float
        Fraction of the draws that cross.
    """

    speed_mps: float | None
    interval_90_mps: tuple[float, float] | None
    lower_bound_90_mps: float | None
    coefficients: np.ndarray
    covariance: np.ndarray
    chi2_reduced: float
    crossing_fraction: float


def _first_crossing(coef: np.ndarray, x_lo: float, x_hi: float) -> float:
    """First x in (x_lo, x_hi] where the polynomial (lowest power first) goes from + to -; inf if none."""
    p = np.polynomial.Polynomial(coef)
    if float(p(x_lo)) <= 0.0:
        return x_lo  # already unstable at the first dwell
    r = p.roots()
    real_roots = [float(v.real) for v in r if abs(v.imag) <= 1e-12 * max(1.0, abs(v))]
    dp = p.deriv()
    for x in sorted(real_roots):
        if x_lo < x <= x_hi and float(dp(x)) < 0.0:
            return float(x)
    return math.inf


def _first_crossings(coefs: np.ndarray, x_lo: float, x_hi: float) -> np.ndarray:
    """:func:`_first_crossing` of each row of ``coefs`` (m, degree + 1); closed form up to degree 2."""
    deg = coefs.shape[1] - 1
    if deg > 2:
        return np.array([_first_crossing(c, x_lo, x_hi) for c in coefs])
    c0 = coefs[:, 0]
    c1 = coefs[:, 1]
    c2 = coefs[:, 2] if deg == 2 else np.zeros_like(c0)
    out = np.full(c0.shape, np.inf)
    at_lo = c0 + c1 * x_lo + c2 * x_lo ** 2
    cand = []
    lin = np.abs(c2) <= 1e-14 * (np.abs(c1) + np.abs(c0) + 1e-300)
    with np.errstate(all="ignore"):
        cand.append(np.where(lin, -c0 / c1, np.nan))
        disc = c1 ** 2 - 4.0 * c2 * c0
        sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
        for sign in (-1.0, 1.0):
            cand.append(np.where(lin, np.nan, (-c1 + sign * sq) / (2.0 * c2)))
    for x in cand:  # the smallest root in (x_lo, x_hi] where the slope is negative
        ok = np.isfinite(x) & (x > x_lo) & (x <= x_hi) & (c1 + 2.0 * c2 * np.where(np.isfinite(x), x, 0.0) < 0.0)
        out = np.where(ok & (x < out), x, out)
    return np.where(at_lo <= 0.0, x_lo, out)


def _bootstrap_crossings(xm: np.ndarray, y: np.ndarray, w: np.ndarray, n_boot: int, x_lo: float, x_hi: float,
                         rng: np.random.Generator) -> np.ndarray:
    """First crossings (in x) of the weighted fits to ``n_boot`` resamples of the rows (dwells) with replacement.

    ``xm`` (k, degree + 1) is the design matrix, ``w`` (k,) the weights; a resample with fewer distinct dwells
    than coefficients is drawn again (it cannot be fitted), at most ``2 n_boot`` draws in all."""
    k, p = xm.shape
    coefs = []
    for _ in range(2 * n_boot):
        idx = rng.integers(k, size=k)
        if np.unique(idx).size < p:
            continue
        xi, wi = xm[idx], w[idx]
        coefs.append(np.linalg.solve(xi.T @ (xi * wi[:, None]), xi.T @ (wi * y[idx])))
        if len(coefs) == n_boot:
            break
    if not coefs:
        return np.full(0, np.inf)
    return _first_crossings(np.array(coefs), x_lo, x_hi)


def zero_crossing_speed(q_pa, y, y_sd, air_density_kg_m3: float, degree: int = 2, n_draws: int = 4000,
                        max_speed_factor: float = 1.5, seed: int = 0, n_boot: int = 1000) -> ZeroCrossing:
    """The speed where the weighted polynomial fit of ``y(q)`` reaches zero (module docstring).

    Parameters
    ----------
    q_pa, y, y_sd : array_like, shape (k,)
        Dynamic pressures (Pa), measure, its sd (positive, finite); k >= degree + 1.
    air_density_kg_m3 : float
        To convert q to speed, U = sqrt(2 q / rho).
    degree : int
    n_boot : int
        Refits of the bootstrap over dwells (used with ``k >= 2 (degree + 1)``; 0: the covariance alone).
    """
    q = np.asarray(q_pa, dtype=float)
    yv = np.asarray(y, dtype=float)
    sd = np.asarray(y_sd, dtype=float)
    if q.size < degree + 1:
        raise ValueError(f"{q.size} points for a degree-{degree} fit")
    q_max = float(q.max())
    x = q / q_max
    xm = np.vander(x, degree + 1, increasing=True)
    w = 1.0 / sd ** 2
    a = xm.T @ (xm * w[:, None])
    cov = np.linalg.inv(a)
    coef = cov @ (xm.T @ (w * yv))
    dof = q.size - degree - 1
    chi2 = float(np.sum(w * (yv - xm @ coef) ** 2) / dof) if dof > 0 else math.nan
    if dof > 0 and chi2 > 1.0:
        cov = cov * chi2
    x_hi = max_speed_factor ** 2
    x_lo = float(x.min())

    def speed(xc: float) -> float:
        return math.sqrt(2.0 * xc * q_max / air_density_kg_m3) if math.isfinite(xc) else math.inf

    nominal = speed(_first_crossing(coef, x_lo, x_hi))
    rng = np.random.default_rng(seed)
    draws = rng.multivariate_normal(coef, cov, size=n_draws, method="svd")
    xs = _first_crossings(draws, x_lo, x_hi)
    speeds = np.where(np.isfinite(xs), np.sqrt(2.0 * np.where(np.isfinite(xs), xs, 0.0) * q_max / air_density_kg_m3),
                      np.inf)
    finite = np.isfinite(speeds)
    lo5, hi95, lo10 = (float(np.quantile(speeds, p, method="inverted_cdf")) for p in (0.05, 0.95, 0.10))
    if n_boot > 0 and q.size >= 2 * (degree + 1):
        xb = _bootstrap_crossings(xm, yv, w, n_boot, x_lo, x_hi, rng)
        if xb.size:
            sb = np.where(np.isfinite(xb), np.sqrt(2.0 * np.where(np.isfinite(xb), xb, 0.0) * q_max
                                                   / air_density_kg_m3), np.inf)
            b5, b95, b10 = (float(np.quantile(sb, p, method="inverted_cdf")) for p in (0.05, 0.95, 0.10))
            lo5, hi95, lo10 = min(lo5, b5), max(hi95, b95), min(lo10, b10)
    interval = (lo5, hi95) if math.isfinite(hi95) else None
    return ZeroCrossing(nominal if math.isfinite(nominal) else None, interval,
                        lo10 if math.isfinite(lo10) else None, coef, cov, chi2, float(finite.mean()))
