"""Following one aeroelastic root across speeds, and the speed where it crosses the unit circle.

A dense eigensolve of the full lattice's transition matrix (665 states) costs about thirty LU factorisations
of it. The flutter crossing needs only the one root that goes unstable: given that root at one speed (from a
dense solve), its value at a nearby speed is found by shifted inverse iteration from the predicted root
``z = exp(lambda d / U)`` (the continuous root ``lambda`` varies slowly; the discrete one moves because the step
``dt = d / U`` does), refined with Rayleigh-quotient shifts until the eigen-residual is at rounding level.
The crossing ``Re lambda(U) = 0`` of that root is then found by the secant method, each step limited so the
continuation cannot jump to another root.

Pure: arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lu_factor, lu_solve
from threadpoolctl import threadpool_limits

from tunnel_sim.aeroelastic.model.static import StaticState, static_equilibrium
from tunnel_sim.aeroelastic.model.system import AeroelasticModel
from tunnel_sim.arrays import Array

__all__ = ["TrackedRoot", "NotConverged", "refine_root", "track_crossing"]


class NotConverged(RuntimeError):
    """The inverse iteration or the crossing search did not converge (the caller falls back to dense solves)."""


@dataclass(frozen=True)
class TrackedRoot:
    """One root of the linearised system at one speed.

    Attributes
    ----------
    speed_mps : float
    lam : complex
        Continuous root ``ln(z) / dt``, 1/s.
    vector : ndarray, complex, shape (N,)
        Unit right eigenvector ``[s, q, qdot]``.
    static : StaticState or None
        Static state linearised about (None at alpha0 = 0).
    """

    speed_mps: float
    lam: complex
    vector: NDArray[np.complex128]
    static: StaticState | None


def refine_root(model: AeroelasticModel, speed_mps: float, alpha0_rad: float, lam_guess: complex,
                vector_guess: NDArray[np.complex128] | None = None, q_guess: Array | None = None,
                rtol: float = 1e-12, max_factorisations: int = 6) -> TrackedRoot:
    """The root of the system at ``speed_mps`` nearest the continuous root ``lam_guess``.

    Parameters
    ----------
    model : AeroelasticModel
    speed_mps : float
        Speed, m/s.
    alpha0_rad : float
        Root angle of attack, rad (the system is linearised about the static state when non-zero).
    lam_guess : complex
        Predicted continuous root, 1/s (e.g. the root at a nearby speed).
    vector_guess : ndarray, shape (N,), optional
        Starting vector (the eigenvector at a nearby speed).
    q_guess : ndarray, shape (n,), optional
        Starting guess of the static state.
    rtol : float
        Convergence: two successive estimates of the discrete root z agree to ``rtol`` relative.
    max_factorisations : int
        LU factorisations allowed (each with a new Rayleigh-quotient shift).

    Raises
    ------
    NotConverged
        If the residual is not reached.
    """
    system = model.at_speed(speed_mps)
    static = None
    if alpha0_rad != 0.0 and model.structure.cubic is not None:
        static = static_equilibrium(system, alpha0_rad, q_guess=q_guess)
    tm = system.transition_matrix(static.tangent_stiffness if static is not None else None)
    n_states = tm.shape[0]
    sigma = complex(np.exp(complex(lam_guess) * system.dt_s))
    if vector_guess is None:
        x = np.random.default_rng(0).standard_normal(n_states) + 0j
    else:
        x = np.asarray(vector_guess, dtype=complex).copy()
    x /= np.linalg.norm(x)
    eye = np.eye(n_states)
    with threadpool_limits(1):
        for _ in range(max_factorisations):
            lu = lu_factor(tm - sigma * eye, check_finite=False)
            z_prev = None
            for _ in range(4):
                y = lu_solve(lu, x, check_finite=False)
                # for an eigenvector x, y = x / (z - sigma): this estimate of z is exact there and, unlike the
                # Rayleigh quotient x^H T x, does not suffer from the states' very different scales
                z = sigma + 1.0 / complex(np.vdot(x, y))
                x = y / np.linalg.norm(y)
                if z_prev is not None and abs(z - z_prev) <= rtol * abs(z):
                    lam = complex(np.log(z) / system.dt_s)
                    return TrackedRoot(float(speed_mps), lam, x, static)
                z_prev = z
            sigma = z
    raise NotConverged(f"inverse iteration near lambda = {lam_guess:.6g} 1/s at {speed_mps:g} m/s did not converge")


def track_crossing(model: AeroelasticModel, alpha0_rad: float, start: TrackedRoot, bounds_mps: tuple[float, float],
                   tol_mps: float = 1e-7, max_step_mps: float = 1.0, max_evaluations: int = 40,
                   ) -> tuple[TrackedRoot, list[tuple[float, float]]]:
    """Follow ``start``'s root to the speed where its growth rate ``Re lambda`` is zero (secant method).

    Parameters
    ----------
    model : AeroelasticModel
    alpha0_rad : float
        Root angle of attack, rad.
    start : TrackedRoot
        The root at a speed near the crossing (e.g. from a dense eigensolve there).
    bounds_mps : (float, float)
        The crossing must lie in this interval, m/s.
    tol_mps : float
        Speed tolerance, m/s (the secant iteration stops when its step is below it).
    max_step_mps : float
        Largest change of speed per step, m/s (keeps the continuation on the same root).
    max_evaluations : int
        Roots evaluated at most.

    Returns
    -------
    (TrackedRoot, list of (float, float))
        The root at the crossing, and every (speed, Re lambda) evaluated, in order.

    Raises
    ------
    NotConverged
        If the crossing is not found in the bounds (or the continuation fails).
    """
    lo, hi = bounds_mps
    history = [(start.speed_mps, start.lam.real)]
    prev, cur = None, start

    def step_to(u: float, near: TrackedRoot) -> TrackedRoot:
        # the continuous root changes slowly with U: predict it by linear extrapolation from the last two
        lam = near.lam
        if prev is not None and prev.speed_mps != near.speed_mps:
            lam = near.lam + (near.lam - prev.lam) * (u - near.speed_mps) / (near.speed_mps - prev.speed_mps)
        q_guess = near.static.q if near.static is not None else None
        root = refine_root(model, u, alpha0_rad, lam, near.vector, q_guess)
        history.append((u, root.lam.real))
        return root

    # first step: a small move in the direction of the crossing (growth rate rises with the speed near flutter)
    u_next = cur.speed_mps - np.sign(cur.lam.real) * min(0.1, max_step_mps)
    for _ in range(max_evaluations):
        u_next = float(min(max(u_next, lo), hi))
        nxt = step_to(u_next, cur)
        prev, cur = cur, nxt
        g0, g1 = prev.lam.real, cur.lam.real
        if g1 == 0.0:
            return cur, history
        du = -g1 * (cur.speed_mps - prev.speed_mps) / (g1 - g0) if g1 != g0 else np.inf
        if not np.isfinite(du):
            raise NotConverged("the tracked root's growth rate does not change with the speed")
        if abs(du) < tol_mps:
            if abs(du) > 0.0:
                u_final = cur.speed_mps + du
                final = step_to(float(min(max(u_final, lo), hi)), cur)
                return final, history
            return cur, history
        if (cur.speed_mps <= lo and du < 0.0) or (cur.speed_mps >= hi and du > 0.0):
            raise NotConverged(f"the tracked root does not cross in [{lo:g}, {hi:g}] m/s")
        u_next = cur.speed_mps + float(np.clip(du, -max_step_mps, max_step_mps))
    raise NotConverged(f"no crossing within {max_evaluations} root evaluations")
