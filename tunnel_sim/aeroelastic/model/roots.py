"""The aeroelastic roots: at one speed, over a speed grid, and those above a searched band (Section 2.5).

One concept: the eigenvalues of the discrete system, linear or linearised about the static equilibrium at
angle of attack with the tangent stiffness; ``lambda = ln(z) / dt`` gives damping rate and frequency.
:func:`roots_at_speed` sorts out the structural roots and their mode participation, :func:`root_sweep`
follows them over speeds (Figs. 7-9), :func:`unstable_roots_above` finds what a band-limited flutter search
(:mod:`tunnel_sim.aeroelastic.solvers.flutter`) leaves out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment
from threadpoolctl import threadpool_limits

from tunnel_sim.aeroelastic.model.static import StaticState, static_equilibrium
from tunnel_sim.aeroelastic.model.system import AeroelasticModel, AeroelasticSystem
from tunnel_sim.arrays import Array

__all__ = [
    "RootsAtSpeed",
    "linearise",
    "perturbation_system",
    "roots_about",
    "roots_at_speed",
    "RootSweep",
    "root_sweep",
    "growing_roots_above",
    "unstable_roots_above",
]


@dataclass(frozen=True)
class RootsAtSpeed:
    """All aeroelastic roots at one speed (about the static state when alpha0 != 0).

    Attributes
    ----------
    speed_mps : float
    z : ndarray, complex, shape (N,)
        Discrete roots.
    lam : ndarray, complex, shape (N,)
        Continuous roots ln(z)/dt, 1/s.
    structural : ndarray of int, shape (n,)
        Indices of the n structural roots (upper half plane), sorted by frequency.
    mode_participation : ndarray, shape (n, n)
        |q| of the eigenvector of each structural root, normalised to max 1 (row: root, column: mode).
    growth_rate_per_s : float
        max Re(lambda) over all roots.
    critical : int
        Index of the root with the largest Re(lambda).
    static : StaticState or None
        The static equilibrium linearised about.
    """

    speed_mps: float
    z: NDArray[np.complex128]
    lam: NDArray[np.complex128]
    structural: NDArray[np.int64]
    mode_participation: Array
    growth_rate_per_s: float
    critical: int
    static: StaticState | None


def linearise(
    model: AeroelasticModel, speed_mps: float, alpha0_rad: float, q_guess: Array | None
) -> tuple[AeroelasticSystem, StaticState | None]:
    """The discrete system at a speed and the static state to linearise about (None at alpha0 = 0)."""
    system = model.at_speed(speed_mps)
    static = None
    if alpha0_rad != 0.0 and model.structure.cubic is not None:
        static = static_equilibrium(system, alpha0_rad, q_guess=q_guess)
    return perturbation_system(system, static), static


def perturbation_system(system: AeroelasticSystem, static: StaticState | None) -> AeroelasticSystem:
    """The system itself, or the one the aerodynamic options linearise about (deformed lattice)."""
    options = system.model.aero_options
    return system if options is None else options.perturbation_system(system, static)


def roots_about(system: AeroelasticSystem, static: StaticState | None, vectors: bool = False):
    """Roots (and eigenvectors) of the system linearised about ``static``, on one BLAS thread.

    Multithreaded BLAS slows this mid-size eigensolve about tenfold on two cores.
    """
    with threadpool_limits(1):
        return system.eigenvalues(static.tangent_stiffness if static is not None else None, vectors=vectors)


def roots_at_speed(
    model: AeroelasticModel,
    speed_mps: float,
    alpha0_rad: float = 0.0,
    q_guess: Array | None = None,
) -> RootsAtSpeed:
    """Aeroelastic roots at one speed, about the static equilibrium at ``alpha0_rad``.

    With ``alpha0_rad == 0`` the static state is the flat plate and the structure's tangent is zero, so the
    in-plane root condition does not matter (the paper's remark in Section 4.1).
    """
    system, static = linearise(model, speed_mps, alpha0_rad, q_guess)
    z, vecs = roots_about(system, static, vectors=True)
    lam = system.continuous_roots(z)
    ns, n = model.aero.n_states, model.n_modes
    q_part = vecs[ns : ns + n, :]
    v_part = vecs[ns + n :, :]
    omega = model.structure.omega_rad_s[:, None]
    struct_norm = np.sqrt(np.sum(np.abs(omega * q_part) ** 2 + np.abs(v_part) ** 2, axis=0))
    aero_norm = np.linalg.norm(vecs[:ns, :], axis=0)
    ratio = struct_norm / np.maximum(aero_norm * np.max(omega), 1e-300)
    upper = np.flatnonzero(lam.imag > 0.0)
    chosen = upper[np.argsort(-ratio[upper])[:n]]
    chosen = chosen[np.argsort(lam[chosen].imag)]
    part = np.abs(q_part[:, chosen]).T
    part = part / np.maximum(part.max(axis=1, keepdims=True), 1e-300)
    g = lam.real.copy()
    critical = int(np.argmax(g))
    return RootsAtSpeed(float(speed_mps), z, lam, chosen.astype(np.int64), part, float(g[critical]), critical, static)


@dataclass(frozen=True)
class RootSweep:
    """Structural aeroelastic roots tracked over a speed grid (Figs. 7-9 and the root locus, Fig. 8).

    Attributes
    ----------
    speeds_mps : ndarray, shape (m,)
    lam : ndarray, complex, shape (m, n)
        Continuous root of each structural branch (column: branch, ordered by in-vacuo frequency).
    damping_ratio : ndarray, shape (m, n)
        ``-Re(lambda) / |lambda|``.
    frequency_hz : ndarray, shape (m, n)
        ``Im(lambda) / (2 pi)``.
    static_tip_deflection_m : ndarray, shape (m,)
        Tip deflection of the static state at each speed (0 at alpha0 = 0), m, if a tip evaluator is given.
    """

    speeds_mps: Array
    lam: NDArray[np.complex128]
    damping_ratio: Array
    frequency_hz: Array
    static_tip_deflection_m: Array


def root_sweep(
    model: AeroelasticModel,
    speeds_mps: Array,
    alpha0_rad: float = 0.0,
    tip_mode_values: Array | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> RootSweep:
    """Track the n structural roots over increasing speeds by nearest-neighbour assignment.

    Parameters
    ----------
    model : AeroelasticModel
    speeds_mps : ndarray, shape (m,)
        Increasing speeds, m/s.
    alpha0_rad : float
        Root angle of attack, rad.
    tip_mode_values : ndarray, shape (n,), optional
        Mode shapes at the tip (for the static tip deflection).
    progress : callable(i, m), optional
    """
    speeds = np.asarray(speeds_mps, dtype=float)
    n = model.n_modes
    lam_out = np.zeros((speeds.size, n), dtype=complex)
    tip = np.zeros(speeds.size)
    prev: NDArray[np.complex128] | None = None
    q_guess = None
    for i, u in enumerate(speeds):
        r = roots_at_speed(model, u, alpha0_rad, q_guess)
        if r.static is not None:
            q_guess = r.static.q
            if tip_mode_values is not None:
                tip[i] = float(tip_mode_values @ r.static.q)
        cand = r.lam[r.structural]
        if prev is None:
            lam_out[i] = cand
        else:
            cost = np.abs(prev[:, None] - cand[None, :]) / np.maximum(np.abs(prev[:, None]), 1e-9)
            rows, cols = linear_sum_assignment(cost)
            lam_out[i, rows] = cand[cols]
        prev = lam_out[i]
        if progress is not None:
            progress(i + 1, speeds.size)
    mag = np.maximum(np.abs(lam_out), 1e-300)
    return RootSweep(speeds, lam_out, -lam_out.real / mag, lam_out.imag / (2.0 * np.pi), tip)


def growing_roots_above(lam: NDArray[np.complex128], max_frequency_hz: float) -> list[tuple[float, float]]:
    """(frequency_hz, growth_rate_per_s) of the roots ``lam`` (1/s) at or above the band with Re > 0, fastest first."""
    out = lam[(lam.imag >= 2.0 * np.pi * max_frequency_hz) & (lam.real > 0.0)]
    out = out[np.argsort(-out.real)]
    return [(float(x.imag / (2.0 * np.pi)), float(x.real)) for x in out]


def unstable_roots_above(
    model: AeroelasticModel,
    speed_mps: float,
    max_frequency_hz: float,
    alpha0_rad: float = 0.0,
    static: StaticState | None = None,
) -> list[tuple[float, float]]:
    """The growing roots at or above ``max_frequency_hz`` that a band-limited search leaves out.

    Parameters
    ----------
    model : AeroelasticModel
    speed_mps : float
        Speed at which to look, m/s.
    max_frequency_hz : float
        Upper end of the searched band, Hz.
    alpha0_rad : float
        Root angle of attack, rad (the static state is recomputed when ``static`` is None and alpha0 != 0).
    static : StaticState, optional
        Static state to linearise about.

    Returns
    -------
    list of (frequency_hz, growth_rate_per_s)
        One entry per upper-half-plane root with ``Re(lambda) > 0``, by decreasing growth rate.
    """
    system = model.at_speed(speed_mps)
    if static is None and alpha0_rad != 0.0 and model.structure.cubic is not None:
        static = static_equilibrium(system, alpha0_rad)
    return growing_roots_above(system.continuous_roots(roots_about(system, static)), max_frequency_hz)
