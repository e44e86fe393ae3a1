"""Nonlinear time marching of the discrete aeroelastic system (Section 4.2).

Each step solves the implicit trapezoidal equations of :mod:`tunnel_sim.aeroelastic.model.system` for
``q^{t+1}`` by Newton's method with the exact tangent of the cubic force, so the large angle-of-attack
transient (static deflections of ~20 h) is marched stably; an explicit treatment of the cubic term would
put its stiffness outside the stability region. The loop is compiled with numba (:mod:`tunnel_sim.aeroelastic.marchers.kernels`): a step of the ROM costs
microseconds, a step of the full lattice is dominated by one (645 x 645) matrix-vector product.

Of the aerodynamic options (:mod:`tunnel_sim.aeroelastic.options.aero_options`) the marcher carries the flat
lattice's quasi-static vortex lift (``aero.leading_edge_vortex``, :mod:`tunnel_sim.aeroelastic.options.vortex_lift`),
so the tunnel node can fly it; the lattice rebuilt about a static shape and the lattice that follows the
plate are marched by :mod:`tunnel_sim.aeroelastic.marchers.option_march` and refused here with a one-line reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tunnel_sim.aeroelastic.marchers.kernels import march_kernel
from tunnel_sim.aeroelastic.model.march_arguments import (
    INPUT_TERMS_MAX_STEPS,
    MarchDrive,
    MarchHistory,
    NewtonSettings,
    input_terms,
)
from tunnel_sim.aeroelastic.model.system import AeroelasticSystem
from tunnel_sim.aeroelastic.options.vortex_lift_kernel import no_vortex_lift, pack_vortex_lift
from tunnel_sim.arrays import Array

__all__ = ["MarchState", "MarchResult", "march", "NewtonDivergence"]


class NewtonDivergence(RuntimeError):
    """The implicit step did not converge (the state left the range where the model holds)."""


@dataclass
class MarchState:
    """State of the coupled system between steps.

    Attributes
    ----------
    s : ndarray, shape (ns,)
        Aerodynamic state (nondimensional, e.g. Gamma / (U d)).
    q : ndarray, shape (n,)
        Modal coordinates, m sqrt(kg).
    v : ndarray, shape (n,)
        Modal velocities, m sqrt(kg) / s.
    t_s : float
        Simulation time, s.
    """

    s: Array
    q: Array
    v: Array
    t_s: float = 0.0

    @classmethod
    def at_rest(cls, n_aero_states: int, n_modes: int) -> "MarchState":
        """Flat plate at rest with no circulation."""
        return cls(np.zeros(n_aero_states), np.zeros(n_modes), np.zeros(n_modes), 0.0)

    def copy(self) -> "MarchState":
        return MarchState(self.s.copy(), self.q.copy(), self.v.copy(), self.t_s)


@dataclass
class MarchResult:
    """Recorded history of a march.

    Attributes
    ----------
    t_s : ndarray, shape (n_steps,)
        Times of the recorded states (end of each step), s.
    q : ndarray, shape (n_steps, n)
    v : ndarray, shape (n_steps, n)
    newton_iterations : ndarray of int, shape (n_steps,)
    state : MarchState
        Final state (continue marching from it).
    """

    t_s: Array
    q: Array
    v: Array
    newton_iterations: NDArray[np.int64]
    state: MarchState


def march(
    system: AeroelasticSystem,
    state: MarchState,
    n_steps: int,
    w_ext: Array,
    nonlinear: bool = True,
    w_ext_prev: Array | None = None,
    tol: float = 1e-4,
    max_iter: int = 20,
) -> MarchResult:
    """March the coupled system ``n_steps`` steps of ``dt = d / U`` from ``state``.

    Parameters
    ----------
    system : AeroelasticSystem
        The discrete system at the current speed.
    state : MarchState
        Initial state (not modified).
    n_steps : int
        Number of steps.
    w_ext : ndarray, shape (np,) or (n_steps, np)
        External normal velocity over U at the collocation points (``system.w_ext(alpha0, gust)``):
        constant, or one row per step (the value at the end of the step, ``t + dt``).
    nonlinear : bool
        Include the cubic von Karman force (needs ``structure.cubic``).
    w_ext_prev : ndarray, shape (np,), optional
        External input at the initial time (used by aerodynamics with a ``w^t`` term, e.g. a ROM with
        static correction); defaults to the first row of ``w_ext``.
    tol : float
        Newton stops when its update is below ``tol`` relative to q. With the exact tangent the iteration
        converges quadratically, so the error left after that update is of order ``tol^2`` (1e-8). Measured
        on the 52.2 m/s, 3 deg LCO: 1.3 iterations per step, and the amplitude differs from a 1e-7 tolerance
        (2 iterations) by 1e-6 relative, far below the lattice's discretisation error.
    max_iter : int
        Newton iterations allowed per step.

    Returns
    -------
    MarchResult
        History (end of each step) and the final state.

    Raises
    ------
    NewtonDivergence
        If a step fails to converge or the state turns non-finite; the message says at which time.
    """
    model = system.model
    options = model.aero_options
    if options is not None:  # only the flat lattice's vortex lift is marched here (tunnel_sim.aeroelastic.options.aero_options)
        options.require_compiled_march("the numba marcher (the tunnel node)")
    st = model.structure
    n = st.n_modes
    if nonlinear and st.cubic is None:
        raise ValueError("nonlinear marching needs the structure's cubic tensor (structure.cubic is None)")
    n_points = model.transfer.w_colloc.shape[0]
    w = np.ascontiguousarray(np.atleast_2d(np.asarray(w_ext, dtype=np.float64)))
    constant = w.shape[0] == 1
    if not constant and w.shape[0] != n_steps:
        raise ValueError(f"w_ext has {w.shape[0]} rows; expected 1 or n_steps = {n_steps}")
    if w.shape[1] != n_points:
        raise ValueError(f"w_ext has {w.shape[1]} columns; expected {n_points} collocation points")
    w_prev = w[0].copy() if w_ext_prev is None else np.ascontiguousarray(w_ext_prev, dtype=np.float64)
    out = MarchHistory(np.empty((n_steps, n)), np.empty((n_steps, n)), np.zeros(n_steps, dtype=np.int64),
                       np.empty(model.aero.n_states))
    c = np.ascontiguousarray
    lev = (pack_vortex_lift(options.march_terms, system.dynamic_factor, w, w_prev)
           if options is not None and options.leading_edge_vortex else no_vortex_lift())
    mats = system.march_matrices
    if constant or n_steps > INPUT_TERMS_MAX_STEPS:  # the kernel computes the terms from w itself
        input_rows = np.empty((0, mats.input_t.shape[1]))
    else:
        input_rows = input_terms(mats, w, w_prev)
    done = march_kernel(
        mats,
        NewtonSettings(bool(nonlinear), float(tol), int(max_iter)),
        c(state.s, dtype=np.float64),
        c(state.q, dtype=np.float64),
        c(state.v, dtype=np.float64),
        MarchDrive(w, w_prev, constant, input_rows),
        lev,
        out,
    )
    q_out, v_out, it_out, s_out = out
    t = state.t_s + system.dt_s * np.arange(1, n_steps + 1)
    if done < n_steps:
        raise NewtonDivergence(
            f"implicit step failed at t = {t[done]:.4f} s (step {done} of {n_steps}, U = {system.speed_mps:.2f} m/s): "
            "Newton did not converge or the state became non-finite"
        )
    final = MarchState(s_out, q_out[-1].copy(), v_out[-1].copy(), float(t[-1])) if n_steps else state.copy()
    return MarchResult(t, q_out, v_out, it_out, final)
