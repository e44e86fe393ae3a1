"""Time marching with the aerodynamic options (LCO about the deformed static shape, quasi-steady vortex lift).

The same implicit trapezoidal scheme as :mod:`tunnel_sim.aeroelastic.marchers.marching` (the equations of
:mod:`tunnel_sim.aeroelastic.model.system`), written in numpy so that an extra generalised force can enter each
step:

.. math::

    J q^{t+1} + \\tfrac12 f_{nl}(q^{t+1}) - \\tfrac12 Q_v(q^{t+1}) = M_q q^t + M_v \\dot q^t + C_Q s^t
    + D_1 w^{t+1} + D_0 w^t - \\tfrac12 f_{nl}(q^t) + \\tfrac12 Q_v(q^t),

``Q_v`` the quasi-static vortex lift (the vortex lift of the steady lattice solution for the instantaneous
shape, the same function whose derivative enters the perturbation flutter), taken at mid-step like the
lattice's loads. Newton's method with the exact cubic tangent and the vortex-lift tangent of the static
state (a quasi-Newton term, refreshed at the iterate when it converges slowly, e.g. during the transient
from rest; the iteration converges to the stated tolerance).

Deformed static lattice: the unsteady lattice is the one rebuilt on the static surface at this speed and
angle (geometry frozen at the static shape: the LCO is marched about it, not with a lattice that follows
the motion); its input is the exact normal wash of the static shape, ``w_ext = w_static - dPhi/dx q_0``,
so that the march's input equals the deformed lattice's wash at ``q = q_0``.

With both options off the result equals :func:`tunnel_sim.aeroelastic.marchers.marching.march` to round-off (a
test holds it); that numba marcher stays the production path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from tunnel_sim.aeroelastic.options.aero_options import central_jacobian
from tunnel_sim.aeroelastic.marchers.lco_response import disturb_first_mode, lco_result_of_march
from tunnel_sim.aeroelastic.marchers.marching import MarchResult, MarchState, NewtonDivergence
from tunnel_sim.arrays import Array

__all__ = ["march_with_force", "FrozenVortexLift", "frozen_vortex_lift", "simulate_lco_with_options"]



@dataclass(frozen=True)
class FrozenVortexLift:
    """Quasi-static vortex lift ``Q_v(q)`` on a lattice geometry frozen at ``q0`` (flat: q0 = 0).

    ``Q_v(q) = rho U^2 d^2 Phi_L^T [n_z * F_v(G(q), W(q))]``, ``G = G_s w_c(q)``, ``W = -w_l(q) + B_s G``,
    with the washes linear about the frozen shape: ``w_c(q) = w_c0 + dPhi/dx|_c (q - q0)`` (the same at the
    load points).
    """

    dynamic_factor_n: float
    q0: Array
    w_c0: Array
    w_l0: Array
    slope_c: Array
    slope_l: Array
    steady_gain: Array  # G_s (n_plate, n_plate)
    bound_steady: Array  # B_s (n_plate, n_plate)
    load_modes: Array  # n_z * Phi_L (n_plate, n)
    lev: object

    def __call__(self, q: Array) -> Array:
        dq = q - self.q0
        w_c = self.w_c0 + self.slope_c @ dq
        w_l = self.w_l0 + self.slope_l @ dq
        g = self.steady_gain @ w_c
        f = self.lev.vortex_forces_from(g, -w_l + self.bound_steady @ g)
        return self.dynamic_factor_n * (f @ self.load_modes)

    def tangent(self, q: Array) -> Array:
        """``dQ_v/dq`` by central differences, (n, n)."""
        return central_jacobian(self, q)


def frozen_vortex_lift(options, dynamic_factor_n: float, q0: Array, alpha0_rad: float) -> FrozenVortexLift:
    """The vortex-lift force of ``options`` on the geometry frozen at ``q0`` (flat when not deformed)."""
    from tunnel_sim.aero.deformed import deformed_steady_influence

    lat = options.vortex.lattice
    s = options.samples
    tr = options.transfer
    if options.deformed_static_lattice:
        sh = options.shape(q0)
        k_s, b_s = deformed_steady_influence(lat, sh, with_bound=True)
        gain = np.linalg.inv(k_s)
        ca, sa = np.cos(alpha0_rad), np.sin(alpha0_rad)
        norm_c = np.sqrt(1.0 + sh.dzdx_colloc**2 + sh.dzdy_colloc**2)
        norm_l = np.sqrt(1.0 + sh.dzdx_load**2 + sh.dzdy_load**2)
        w_c0 = -(ca * -sh.dzdx_colloc + sa) / norm_c
        w_l0 = -(ca * -sh.dzdx_load + sa) / norm_l
        n_z = 1.0 / norm_l
    else:
        gain = options.vortex.steady_matrix[: lat.n_plate]
        # flat: load-point normal velocity of the settled state per unit plate G, B G_s (G_s)_p^-1
        b_s = options.lev.bound_influence @ options.vortex.steady_matrix @ np.linalg.inv(gain)
        w_c0 = tr.dw_dx_colloc @ q0 - alpha0_rad
        w_l0 = s.load_dx @ q0 - alpha0_rad
        n_z = np.ones(lat.n_plate)
    return FrozenVortexLift(float(dynamic_factor_n), np.asarray(q0, float).copy(), w_c0, w_l0, tr.dw_dx_colloc,
                            s.load_dx, gain, b_s, n_z[:, None] * tr.w_load, options.lev)


def march_with_force(
    system,
    state: MarchState,
    n_steps: int,
    w_ext: Array,
    extra_force: Callable[[Array], Array] | None = None,
    extra_tangent: Array | None = None,
    nonlinear: bool = True,
    tol: float = 1e-4,
    max_iter: int = 30,
) -> MarchResult:
    """March ``n_steps`` of ``dt = d / U`` with a constant external wash and an optional extra force Q(q).

    Parameters
    ----------
    system : AeroelasticSystem
    state : MarchState
    n_steps : int
    w_ext : ndarray (n_plate,)
        Constant external normal wash over U (``-alpha0`` in the default model).
    extra_force : callable q -> (n,), optional
        Extra generalised force (N), taken at mid-step.
    extra_tangent : ndarray (n, n), optional
        Its (approximate) Jacobian, for Newton; when ``extra_force`` has a ``tangent(q)`` method, it is
        re-evaluated at the iterate after four iterations without convergence.
    nonlinear : bool
        Include the cubic force.
    tol : float
        Newton stops when the update is below ``tol`` relative to q (as :func:`march`).

    Returns
    -------
    MarchResult
    """
    model = system.model
    st = model.structure
    aero = model.aero
    n = st.n_modes
    ad = aero.Ad
    w = np.asarray(w_ext, float)
    cq, dq1, dq0 = system.cq, system.dq1, system.dq0
    bw = aero.B1 @ w + aero.B0 @ w
    dw = dq1 @ w + dq0 @ w
    jac_lin = system.jacobian_linear
    mq, mv = system.mq, system.mv
    b_q1, b_v1, b_q0, b_v0 = system.b_eq, system.b_ev, system.b0_eq, system.b0_ev
    c2 = 2.0 / system.dt_s
    t_extra = np.zeros((n, n)) if extra_tangent is None else np.asarray(extra_tangent)
    tangent_fn = getattr(extra_force, "tangent", None)

    def f_nl(q):
        return st.nonlinear_force(q) if nonlinear else np.zeros(n)

    def k_nl(q):
        return st.nonlinear_tangent(q) if nonlinear else np.zeros((n, n))

    def f_x(q):
        return extra_force(q) if extra_force is not None else np.zeros(n)

    s, q, v = state.s.copy(), state.q.copy(), state.v.copy()
    q_out = np.empty((n_steps, n))
    v_out = np.empty((n_steps, n))
    it_out = np.zeros(n_steps, dtype=np.int64)
    for k in range(n_steps):
        rhs = mq @ q + mv @ v + cq @ s + dw - 0.5 * f_nl(q) + 0.5 * f_x(q)
        q1 = q.copy()
        t_step = t_extra
        for it in range(1, max_iter + 1):
            r = jac_lin @ q1 + 0.5 * f_nl(q1) - 0.5 * f_x(q1) - rhs
            if it > 4 and tangent_fn is not None:  # far from the state the tangent was taken at: refresh it
                t_step = tangent_fn(q1)
            jac = jac_lin + 0.5 * k_nl(q1) - 0.5 * t_step
            dq = np.linalg.solve(jac, r)
            q1 = q1 - dq
            if np.linalg.norm(dq) <= tol * max(float(np.linalg.norm(q1)), 1e-300):
                break
        else:
            raise NewtonDivergence(f"option march: step {k} did not converge (U = {system.speed_mps:.2f} m/s)")
        if not np.all(np.isfinite(q1)):
            raise NewtonDivergence(f"option march: non-finite state at step {k} (U = {system.speed_mps:.2f} m/s)")
        v1 = c2 * (q1 - q) - v
        s = ad @ s + b_q1 @ q1 + b_v1 @ v1 + b_q0 @ q + b_v0 @ v + bw
        q, v = q1, v1
        q_out[k], v_out[k], it_out[k] = q, v, it
    t = state.t_s + system.dt_s * np.arange(1, n_steps + 1)
    return MarchResult(t, q_out, v_out, it_out, MarchState(s, q.copy(), v.copy(), float(t[-1])))


def simulate_lco_with_options(
    model,
    tip_mode_values: Array,
    thickness_m: float,
    speed_mps: float,
    alpha0_rad: float,
    duration_s: float = 6.0,
    window_s: float = 2.0,
    start: str = "rest",
    disturbance_over_h: float = 0.1,
    nonlinear: bool = True,
    point_mode_values: Array | None = None,
    point_m: Array | None = None,
):
    """:func:`tunnel_sim.aeroelastic.solvers.lco.simulate_lco` for a model with aerodynamic options (same contract,
    the response at ``point_m`` included).

    Raises
    ------
    ConfigError
        ``aero.deformed_static_lattice`` with the ROM (the reduced model is not rebuilt on the deformed
        surface; march the full lattice).
    """
    from tunnel_sim.aeroelastic.model.static import StaticDivergence, static_equilibrium
    from tunnel_sim.config import ConfigError

    options = model.aero_options
    if options.geometric_nonlinear_march:
        return _simulate_geometric(model, tip_mode_values, thickness_m, speed_mps, alpha0_rad, duration_s, window_s,
                                   start, disturbance_over_h, nonlinear, point_mode_values, point_m)
    if options.deformed_static_lattice and model.aero_name != "full":
        raise ConfigError("aero.deformed_static_lattice", "the LCO about the deformed static shape is marched with "
                          "the full lattice only (--model full); the ROM is not rebuilt on the deformed surface")
    if duration_s <= window_s:
        raise ValueError(f"duration ({duration_s} s) must exceed the analysis window ({window_s} s)")
    if start not in ("rest", "static"):
        raise ValueError(f"start must be 'rest' or 'static', got {start!r}")
    system = model.at_speed(speed_mps)
    n = model.n_modes
    try:
        static = static_equilibrium(system, alpha0_rad, nonlinear=nonlinear)
    except StaticDivergence:
        if options.deformed_static_lattice or start == "static":
            raise
        static = None
    static_tip = float(tip_mode_values @ static.q) / thickness_m if static is not None else float("nan")
    q0 = static.q if static is not None else np.zeros(n)
    marched = options.perturbation_system(system, static)
    if options.deformed_static_lattice:
        sh = options.shape(q0)
        norm_c = np.sqrt(1.0 + sh.dzdx_colloc**2 + sh.dzdy_colloc**2)
        w_static = -(np.cos(alpha0_rad) * -sh.dzdx_colloc + np.sin(alpha0_rad)) / norm_c
        w_ext = w_static - model.transfer.dw_dx_colloc @ q0
    else:
        w_ext = system.w_ext(alpha0_rad)
    force = tangent = None
    if options.leading_edge_vortex:
        force = frozen_vortex_lift(options, system.dynamic_factor, q0, alpha0_rad)
        tangent = force.tangent(q0)
    state = MarchState.at_rest(marched.model.aero.n_states, n)
    if start == "static":
        s_ss = marched.model.steady_aero_state(marched.model.transfer.dw_dx_colloc @ q0 + w_ext)
        state = MarchState(s_ss, q0.copy(), np.zeros(n))
    disturb_first_mode(state.q, tip_mode_values, disturbance_over_h, thickness_m)
    n_steps = int(np.ceil(duration_s / system.dt_s))
    res = march_with_force(marched, state, n_steps, w_ext, force, tangent, nonlinear=nonlinear)
    return lco_result_of_march(speed_mps, alpha0_rad, res.t_s, res.q, res.state, system.dt_s, res.newton_iterations,
                               tip_mode_values, thickness_m, None if static is None else static.q, static_tip,
                               window_s, point_mode_values, point_m)


def _simulate_geometric(model, tip_mode_values, thickness_m, speed_mps, alpha0_rad, duration_s, window_s, start,
                        disturbance_over_h, nonlinear, point_mode_values=None, point_m=None):
    """LCO with the lattice following the plate (``aero.geometric_nonlinear_march``), from rest."""
    from tunnel_sim.aeroelastic.marchers.geometric_march import GeometricState, march_geometric
    from tunnel_sim.aeroelastic.model.static import StaticDivergence, static_equilibrium
    from tunnel_sim.config import ConfigError

    options = model.aero_options
    if model.aero_name != "full":
        raise ConfigError("aero.geometric_nonlinear_march", "the geometrically nonlinear march needs the full lattice (--model full)")
    if options.leading_edge_vortex:
        raise ConfigError("aero.geometric_nonlinear_march", "is not combined with aero.leading_edge_vortex in the march")
    if start != "rest":
        raise ConfigError("aero.geometric_nonlinear_march", "the geometric march starts from rest (the paper's start)")
    if duration_s <= window_s:
        raise ValueError(f"duration ({duration_s} s) must exceed the analysis window ({window_s} s)")
    system = model.at_speed(speed_mps)
    static = None
    try:
        static = static_equilibrium(system, alpha0_rad, nonlinear=nonlinear)
        static_tip = float(tip_mode_values @ static.q) / thickness_m
    except StaticDivergence:
        static_tip = float("nan")
    state = GeometricState.at_rest(model.n_modes, options.vortex.lattice)
    disturb_first_mode(state.q, tip_mode_values, disturbance_over_h, thickness_m)
    n_steps = int(np.ceil(duration_s / system.dt_s))
    res, _ = march_geometric(system, options, state, n_steps, alpha0_rad, nonlinear=nonlinear)
    return lco_result_of_march(speed_mps, alpha0_rad, res.t_s, res.q, res.state, system.dt_s, res.newton_iterations,
                               tip_mode_values, thickness_m, None if static is None else static.q, static_tip,
                               window_s, point_mode_values, point_m)
