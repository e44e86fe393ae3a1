"""Flutter: the speed where the least stable aeroelastic root crosses |z| = 1 (Sections 2.5, 4.1).

One concept: the flutter crossing. The growth rate ``g(U) = max Re(lambda)`` of the roots
(:mod:`tunnel_sim.aeroelastic.model.roots`) is continuous in U, so the crossing is bracketed on a grid and refined
by Brent's method to a stated speed tolerance, not read off the grid; on the full lattice the critical root
is followed instead (:mod:`tunnel_sim.aeroelastic.solvers.root_tracking`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from tunnel_sim.aeroelastic.solvers.root_tracking import NotConverged, refine_root, track_crossing
from tunnel_sim.aeroelastic.model.roots import linearise, perturbation_system, roots_about
from tunnel_sim.aeroelastic.model.static import StaticDivergence, StaticState
from tunnel_sim.aeroelastic.model.system import AeroelasticModel
from tunnel_sim.arrays import Array

__all__ = [
    "FlutterPoint",
    "growth_rate",
    "find_flutter",
    "find_flutter_refined",
    "find_flutter_tracked",
]


@dataclass(frozen=True)
class FlutterPoint:
    """The flutter crossing.

    Attributes
    ----------
    speed_mps : float
        Flutter speed, m/s (nan if no crossing in the searched range).
    frequency_hz : float
        Frequency of the critical root at flutter, Hz.
    speed_tolerance_mps : float
        Tolerance of the root-crossing search, m/s.
    mode_participation : ndarray, shape (n,)
        |q| of the critical eigenvector, normalised to max 1 (which in-vacuo modes make up the flutter mode).
    static : StaticState or None
        Static equilibrium at the flutter speed (None at alpha0 = 0).
    searched_mps : tuple of float
        (lowest, highest) speed searched.
    status : str
        ``"found"``; ``"stable"`` (no crossing in the range); ``"unstable_at_lowest"``;
        ``"static_divergence"`` (no static equilibrium beyond the last speed in ``searched_mps``).
    growth_rates : list of (float, float)
        Every (speed, max Re lambda) evaluated, in order (with root tracking: Re lambda of the tracked root).
    roots_at_flutter : ndarray, complex, or None
        All continuous roots at the flutter speed, 1/s, when a dense solve there was made anyway.
    """

    speed_mps: float
    frequency_hz: float
    speed_tolerance_mps: float
    mode_participation: Array
    static: StaticState | None
    searched_mps: tuple[float, float]
    status: str = "found"
    growth_rates: list[tuple[float, float]] = field(default_factory=list)
    roots_at_flutter: NDArray[np.complex128] | None = None


def growth_rate(
    model: AeroelasticModel,
    speed_mps: float,
    alpha0_rad: float = 0.0,
    q_guess: Array | None = None,
    max_frequency_hz: float | None = None,
) -> tuple[float, StaticState | None]:
    """Largest real part of the aeroelastic roots (1/s) at one speed, and the static state used.

    ``max_frequency_hz`` restricts the maximum to roots below that frequency (e.g. to follow the
    bending-torsion flutter at zero structural damping, where a high mode is marginally unstable).

    Raises
    ------
    StaticDivergence
        If no static equilibrium exists at this speed and angle.
    """
    system, static = linearise(model, speed_mps, alpha0_rad, q_guess)
    z = roots_about(system, static)
    lam = system.continuous_roots(z)
    if max_frequency_hz is not None:
        lam = lam[np.abs(lam.imag) < 2.0 * np.pi * max_frequency_hz]
    return float(np.max(lam.real)), static


def find_flutter(
    model: AeroelasticModel,
    alpha0_rad: float = 0.0,
    speed_range_mps: tuple[float, float] = (5.0, 150.0),
    grid_step_mps: float = 2.0,
    tol_mps: float = 1e-3,
    progress: Callable[[float], None] | None = None,
    max_frequency_hz: float | None = None,
) -> FlutterPoint:
    """Find the lowest flutter speed in a range: bracket on a grid, refine by Brent's method.

    Parameters
    ----------
    model : AeroelasticModel
    alpha0_rad : float
        Root angle of attack, rad (perturbation about the static state when non-zero).
    speed_range_mps : (float, float)
        Search range, m/s. With ``grid_step_mps >= hi - lo`` the range itself is taken as the bracket
        (e.g. a narrow bracket found with the ROM, refined with the full model).
    grid_step_mps : float
        Bracketing grid step, m/s; a crossing and recrossing inside one step would be missed.
    tol_mps : float
        Speed tolerance of the refined crossing, m/s.
    progress : callable(speed), optional
        Called with each speed evaluated.
    max_frequency_hz : float, optional
        Consider only roots below this frequency (see :func:`growth_rate`).

    Returns
    -------
    FlutterPoint
        ``speed_mps`` is nan when the system is stable over the whole range or unstable at its low end
        (see ``status``).
    """
    lo, hi = float(speed_range_mps[0]), float(speed_range_mps[1])
    if not 0.0 < lo < hi:
        raise ValueError(f"speed range must satisfy 0 < lo < hi, got {speed_range_mps!r}")
    n_grid = max(1, int(np.ceil((hi - lo) / grid_step_mps - 1e-9)))
    grid = np.linspace(lo, hi, n_grid + 1)
    history: list[tuple[float, float]] = []
    statics: dict[float, StaticState | None] = {}

    def g_of(u: float) -> float:
        guess = None
        known = [k for k, v in statics.items() if v is not None]
        if known:
            guess = statics[min(known, key=lambda k: abs(k - u))].q
        g, static = growth_rate(model, u, alpha0_rad, guess, max_frequency_hz)
        statics[u] = static
        history.append((u, g))
        if progress is not None:
            progress(u)
        return g

    nan = float("nan")
    empty = np.zeros(model.n_modes)
    prev_u = None
    for u in grid:
        try:
            g = g_of(float(u))
        except StaticDivergence:
            status = "static_divergence" if prev_u is not None else "static_divergence_at_lowest"
            return FlutterPoint(nan, nan, tol_mps, empty, None, (lo, float(u)), status, history)
        if g > 0.0:
            if prev_u is None:
                return FlutterPoint(nan, nan, tol_mps, empty, statics[float(u)], (lo, hi), "unstable_at_lowest", history)
            u_f = brentq(g_of, prev_u, float(u), xtol=tol_mps, rtol=4 * np.finfo(float).eps)
            g_of(u_f)
            static = statics[u_f]
            system = perturbation_system(model.at_speed(u_f), static)
            z, vecs = roots_about(system, static, vectors=True)
            lam = system.continuous_roots(z)
            re = lam.real.copy()
            if max_frequency_hz is not None:
                re[np.abs(lam.imag) >= 2.0 * np.pi * max_frequency_hz] = -np.inf
            crit = int(np.argmax(re))
            ns, n = model.aero.n_states, model.n_modes
            part = np.abs(vecs[ns : ns + n, crit])
            return FlutterPoint(
                float(u_f),
                float(abs(lam[crit].imag) / (2.0 * np.pi)),
                tol_mps,
                part / max(part.max(), 1e-300),
                static,
                (lo, hi),
                "found",
                history,
            )
        prev_u = float(u)
    return FlutterPoint(nan, nan, tol_mps, empty, None, (lo, hi), "stable", history)


def find_flutter_refined(
    model: AeroelasticModel,
    guide: AeroelasticModel,
    alpha0_rad: float = 0.0,
    speed_range_mps: tuple[float, float] = (5.0, 150.0),
    grid_step_mps: float = 2.0,
    half_width_mps: float = 4.0,
    tol_mps: float = 1e-3,
    progress: Callable[[float], None] | None = None,
    max_frequency_hz: float | None = None,
    track: bool = True,
) -> tuple[FlutterPoint, FlutterPoint]:
    """Flutter of an expensive model (the full lattice), bracketed with a cheap one (the ROM).

    The cheap ``guide`` scans the whole range; the expensive ``model`` then searches only
    ``guide speed +/- half_width_mps`` (and falls back to the whole range if the crossing is not there):
    with ``track`` (default) by following its critical root from the guide's flutter speed
    (:func:`find_flutter_tracked`: two dense eigensolves), else, or when tracking fails, by Brent's method
    on the growth rate (a dense eigensolve per speed).

    Returns
    -------
    (FlutterPoint, FlutterPoint)
        The refined result of ``model`` and the guide's.
    """
    rough = find_flutter(guide, alpha0_rad, speed_range_mps, grid_step_mps, tol_mps, None, max_frequency_hz)
    if rough.status == "found":
        lo = max(speed_range_mps[0], rough.speed_mps - half_width_mps)
        hi = min(speed_range_mps[1], rough.speed_mps + half_width_mps)
        if track:
            try:
                tracked = find_flutter_tracked(model, alpha0_rad, rough.speed_mps, (lo, hi), tol_mps, max_frequency_hz,
                                               None if rough.static is None else rough.static.q)
            except (NotConverged, StaticDivergence):
                tracked = None
            if tracked is not None:
                return tracked, rough
        fine = find_flutter(model, alpha0_rad, (lo, hi), hi - lo, tol_mps, progress, max_frequency_hz)
        if fine.status == "found":
            return fine, rough
    return find_flutter(model, alpha0_rad, speed_range_mps, grid_step_mps, tol_mps, progress, max_frequency_hz), rough


def find_flutter_tracked(
    model: AeroelasticModel,
    alpha0_rad: float,
    start_mps: float,
    bounds_mps: tuple[float, float],
    tol_mps: float = 1e-3,
    max_frequency_hz: float | None = None,
    q_guess: Array | None = None,
) -> FlutterPoint | None:
    """Flutter near ``start_mps`` by following the critical root (one dense solve to start, one to check).

    The dense eigenvalues at ``start_mps`` name the critical root (largest growth rate in the band); it is
    followed by inverse iteration to the speed where its growth rate is zero
    (:func:`tunnel_sim.aeroelastic.solvers.root_tracking.track_crossing`, to ``tol_mps / 1000``). A dense solve there
    checks that no other root of the band grows faster (the lowest crossing is this root's); if one does,
    None is returned and the caller uses the dense search.

    Parameters
    ----------
    model : AeroelasticModel
    alpha0_rad : float
        Root angle of attack, rad.
    start_mps : float
        Speed near the crossing (the ROM's flutter speed), m/s.
    bounds_mps : (float, float)
        Interval the crossing must lie in, m/s.
    tol_mps : float
        Reported speed tolerance, m/s (the crossing is converged 1000 times tighter).
    max_frequency_hz : float, optional
        Consider only roots below this frequency.
    q_guess : ndarray, shape (n,), optional
        Starting guess of the static state at ``start_mps``.

    Raises
    ------
    NotConverged, StaticDivergence
        When the root cannot be followed (the caller falls back to the dense search).
    """
    band = np.inf if max_frequency_hz is None else 2.0 * np.pi * max_frequency_hz
    system, static = linearise(model, start_mps, alpha0_rad, q_guess)
    lam = system.continuous_roots(roots_about(system, static))  # roots only: the vector comes by inverse iteration
    re = np.where(np.abs(lam.imag) < band, lam.real, -np.inf)
    crit = int(np.argmax(re))
    lam_c = complex(lam[crit].real, abs(lam[crit].imag))  # follow the upper-half-plane member of the pair
    start = refine_root(model, float(start_mps), alpha0_rad, lam_c, None, None if static is None else static.q)
    root, history = track_crossing(model, alpha0_rad, start, bounds_mps, tol_mps=1e-3 * tol_mps)
    system = model.at_speed(root.speed_mps)
    lam_f = system.continuous_roots(roots_about(system, root.static))
    in_band = lam_f[np.abs(lam_f.imag) < band]
    scale = max(abs(root.lam), 1.0)
    if in_band.size == 0 or np.min(np.abs(in_band - root.lam)) > 1e-6 * scale:
        return None  # the tracked root is not among the dense roots: do not trust it
    if float(np.max(in_band.real)) > max(abs(root.lam.real), 1e-9 * scale):
        return None  # another root of the band is already growing: it crossed first
    ns, n = model.aero.n_states, model.n_modes
    part = np.abs(root.vector[ns : ns + n])
    return FlutterPoint(float(root.speed_mps), float(abs(root.lam.imag) / (2.0 * np.pi)), tol_mps,
                        part / max(part.max(), 1e-300), root.static, (float(bounds_mps[0]), float(bounds_mps[1])),
                        "found", history, lam_f)
