"""Static aeroelastic equilibrium at a root angle of attack (Section 2.5).

Nonlinear structure, steady aerodynamics (the wake settled): find q with

.. math::

    \\omega^2 q + f_{nl}(q) = K_a q + k_w w_{ext}, \\qquad w_{ext} = -\\alpha_0 - w_g / U,

by Newton's method with the exact tangent, continuing in alpha0 when a full step fails. These are exactly
the fixed-point equations of the time-marching scheme, so marching below flutter settles on the same state
(the paper's way of finding it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tunnel_sim.aeroelastic.model.system import AeroelasticSystem
from tunnel_sim.arrays import Array
from tunnel_sim.structure.static import solve_static

__all__ = ["StaticState", "static_equilibrium", "StaticDivergence"]


class StaticDivergence(RuntimeError):
    """No static equilibrium was found (static divergence, or far outside the model's range)."""


@dataclass(frozen=True)
class StaticState:
    """A static aeroelastic equilibrium.

    Attributes
    ----------
    q : ndarray, shape (n,)
        Modal coordinates, m sqrt(kg).
    tangent_stiffness : ndarray, shape (n, n)
        Jacobian of the nonlinear structural force at q (for perturbation flutter).
    aero_state : ndarray, shape (ns,)
        Settled aerodynamic state for this equilibrium (to start a march from it).
    iterations : int
        Load steps the Newton solve needed (1 when the whole load converged at once).
    residual_norm : float
        Final residual, N (generalised).
    """

    q: Array
    tangent_stiffness: Array
    aero_state: Array
    iterations: int
    residual_norm: float


def static_equilibrium(
    system: AeroelasticSystem,
    alpha0_rad: float,
    q_guess: Array | None = None,
    nonlinear: bool = True,
    tol: float = 1e-11,
    max_iter: int = 60,
) -> StaticState:
    """Static aeroelastic equilibrium at angle of attack ``alpha0_rad`` and the system's speed.

    Parameters
    ----------
    system : AeroelasticSystem
        Discrete system at the speed of interest (its steady aerodynamics is used).
    alpha0_rad : float
        Root angle of attack, rad.
    q_guess : ndarray, shape (n,), optional
        Starting point (e.g. the solution at a nearby speed); zero by default.
    nonlinear : bool
        Include the cubic von Karman force; False gives the linear static deflection.

    Returns
    -------
    StaticState

    Raises
    ------
    StaticDivergence
        If Newton with continuation in alpha0 fails (linear static divergence or no equilibrium).
    """
    model = system.model
    if model.aero_options is not None:  # aerodynamic options: tunnel_sim.aeroelastic.options.aero_options
        return model.aero_options.static_equilibrium(system, alpha0_rad, q_guess, nonlinear, tol, max_iter)
    st = model.structure
    n = st.n_modes
    if not nonlinear:
        st = type(st)(st.omega_rad_s, st.damping_ratio, None)
    k_a, k_w = system.steady_aero_matrices()
    load = k_w @ system.w_ext(alpha0_rad)
    q0 = np.zeros(n) if q_guess is None else np.asarray(q_guess, dtype=float)
    q = None
    # Newton with backtracking (tunnel_sim.structure.solve_static), in more and more load steps if it fails
    for n_steps in (1, 4, 16, 64):
        try:
            q = solve_static(st.omega_rad_s, st.nonlinear_force, st.nonlinear_tangent, load, n_load_steps=n_steps,
                             q_start=q0, rtol=tol, max_iter=max_iter, linear_stiffness=system.stiffness - k_a)
        except (RuntimeError, np.linalg.LinAlgError):
            continue
        if np.all(np.isfinite(q)):
            break
        q = None
    if q is None:
        raise StaticDivergence(
            f"no static equilibrium at U = {system.speed_mps:.2f} m/s, alpha0 = {np.degrees(alpha0_rad):.3f} deg "
            "(Newton failed in up to 64 load steps): static divergence or out of the model's range"
        )
    res_norm = float(np.linalg.norm((system.stiffness - k_a) @ q + st.nonlinear_force(q) - load))
    total_iters = n_steps
    w_ext = system.w_ext(alpha0_rad)
    s_ss = model.steady_aero_state(model.transfer.dw_dx_colloc @ q + w_ext)
    return StaticState(q, st.nonlinear_tangent(q), s_ss, total_iters, res_norm)
