"""Geometrically nonlinear time marching: the vortex lattice follows the deforming plate (option 2).

Aerodynamic option ``aero.geometric_nonlinear_march`` (full lattice, ``tunnel-sim lco`` and the theory's
LCO map; the tunnel node does not afford it). At every step:

- the plate rings, collocation points and their unit normals are put on the current surface
  ``z = Phi q`` (predicted at the new time, ``q + dt qdot``; the step's own solution then enters the flow
  tangency and the loads implicitly, linearly in the slopes);
- the wake is shed from the moving trailing edge: each wake spanwise line keeps the height the trailing
  edge had when it was shed and convects one ring a step (``U dt = d``), so the wake carries the history
  of the trailing edge's motion; the last (relaxed) horseshoe's legs run to +x infinity from its front;
- the influence of every plate and wake ring on the collocation points is rebuilt in 3-D
  (:func:`tunnel_sim.aero.moving.ring_normal_influence_compiled`);
- flow tangency ``(V_inf - v_body + v_ind) . n = 0`` gives ``K(t+1) G_p = (cos a z_x - sin a + z_t / U) / N``
  (N the normal's norm), the wake strengths follow Eqs. 8-10 as in the linear lattice, and the panel
  normal forces (Eq. 13) act along the current normals (transverse part ``n_z``).

The structure is the same implicit trapezoidal step with the exact cubic tangent as
:mod:`tunnel_sim.aeroelastic.marchers.marching`; within a step the aerodynamic force is affine in ``q^{t+1}``, so
Newton's Jacobian is exact. With zero deflection (flat geometry) every matrix is the linear lattice's
and the march equals the linear one.

Cost: one 3-D influence build (120 x 645 rings) and one 120 x 120 factorisation per step, about 10 ms on
this machine against about 0.1 ms for the linear full lattice: the 6 s LCO record at 52 m/s (11 800 steps)
takes about two minutes, and real time would need 0.5 ms a step, so the node cannot run it.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor, lu_solve

from tunnel_sim.aero.moving import ring_normal_influence_compiled
from tunnel_sim.aeroelastic.marchers.marching import MarchResult, MarchState, NewtonDivergence
from tunnel_sim.arrays import Array

__all__ = ["GeometricState", "march_geometric"]



class GeometricState:
    """Marching state: structure, ring strengths and the wake's shed heights.

    Attributes
    ----------
    q, v : ndarray (n,)
    g : ndarray (n_plate + n_wake,)
        Ring strengths over ``U d`` (plate, then wake rows).
    wake_z : ndarray (n_rows + 1, n_strips, 2)
        Height (m) of each wake spanwise line at the two strip edges (line 0 at the trailing edge).
    t_s : float
    """

    def __init__(self, q: Array, v: Array, g: Array, wake_z: Array, t_s: float = 0.0) -> None:
        self.q, self.v, self.g, self.wake_z, self.t_s = q, v, g, wake_z, t_s

    @classmethod
    def at_rest(cls, n_modes: int, lattice) -> "GeometricState":
        return cls(np.zeros(n_modes), np.zeros(n_modes), np.zeros(lattice.n_plate + lattice.n_wake),
                   np.zeros((lattice.n_wake_rows + 1, lattice.n_strips, 2)))


def march_geometric(
    system,
    options,
    state: GeometricState,
    n_steps: int,
    alpha0_rad: float,
    nonlinear: bool = True,
    tol: float = 1e-8,
    max_iter: int = 30,
) -> tuple[MarchResult, GeometricState]:
    """March the coupled system with the lattice on the moving plate.

    Parameters
    ----------
    system : AeroelasticSystem
        The full-lattice system at the speed (its structure, time step and dynamic pressure are used).
    options : AeroOptions
        Mode samples on the lattice and the flat vortex system (wake recursion, load matrices).
    state : GeometricState
    n_steps : int
    alpha0_rad : float
        Root angle of attack, rad.

    Returns
    -------
    (MarchResult, GeometricState)
        ``MarchResult.state`` carries only q, v (its s is the ring strengths).
    """
    model = system.model
    st = model.structure
    vs = options.vortex
    lat = vs.lattice
    smp = options.samples
    tr = options.transfer
    n, n_pl, n_w, ns, nr = st.n_modes, lat.n_plate, lat.n_wake, lat.n_strips, lat.n_wake_rows
    d = lat.grid_step_m
    dt, U = system.dt_s, system.speed_mps
    c2 = 2.0 / dt
    qd = system.dynamic_factor
    omega2 = st.omega_rad_s**2
    damp = 2.0 * st.damping_ratio * st.omega_rad_s
    ca, sa = np.cos(alpha0_rad), np.sin(alpha0_rad)
    l1, l0 = vs.L1[:, :n_pl], vs.L0[:, :n_pl]
    horse = np.zeros(n_w, bool)
    horse[(nr - 1) * ns:] = True
    xy_plate = lat.plate_rings_m / d
    xy_wake = lat.wake_rings_m / d
    xy_coll = lat.collocation_m / d
    te = lat.trailing_panel

    def f_nl(q):
        return st.nonlinear_force(q) if nonlinear else np.zeros(n)

    def k_nl(q):
        return st.nonlinear_tangent(q) if nonlinear else np.zeros((n, n))

    q, v, g = state.q.copy(), state.v.copy(), state.g.copy()
    wake_z = state.wake_z.copy()
    q_out = np.empty((n_steps, n))
    v_out = np.empty((n_steps, n))
    it_out = np.zeros(n_steps, dtype=np.int64)
    for k in range(n_steps):
        q_pred = q + dt * v
        # geometry at t+1 (predicted): plate rings, collocation points, normals
        z_rings = smp.rings @ q_pred  # (n_pl, 4)
        zx, zy = smp.colloc_dx @ q_pred, smp.colloc_dy @ q_pred
        norm = np.sqrt(1.0 + zx**2 + zy**2)
        normals = np.stack([-zx, -zy, np.ones(n_pl)], axis=1) / norm[:, None]
        pts = np.concatenate([xy_coll, (smp.colloc @ q_pred / d)[:, None]], axis=1)
        plate = np.concatenate([xy_plate, (z_rings / d)[..., None]], axis=2)
        # wake: shed heights convect one row; line 0 at the trailing edge now
        new_wake_z = np.empty_like(wake_z)
        new_wake_z[1:] = wake_z[:-1]
        new_wake_z[0, :, 0] = z_rings[te, 3]  # trailing vertices (P4 at y0, P3 at y1) of the last plate rings
        new_wake_z[0, :, 1] = z_rings[te, 2]
        zw = np.empty((n_w, 4))
        for r in range(nr):
            zw[r * ns:(r + 1) * ns, 0] = new_wake_z[r, :, 0]
            zw[r * ns:(r + 1) * ns, 1] = new_wake_z[r, :, 1]
            zw[r * ns:(r + 1) * ns, 2] = new_wake_z[r + 1, :, 1]
            zw[r * ns:(r + 1) * ns, 3] = new_wake_z[r + 1, :, 0]
        wake = np.concatenate([xy_wake, (zw / d)[..., None]], axis=2)
        k_pp = ring_normal_influence_compiled(pts, normals, plate, mirror=lat.mirror)
        k_pw = ring_normal_influence_compiled(pts, normals, wake, horse, mirror=lat.mirror)
        lu = lu_factor(k_pp)
        g_w1 = vs.wake_update(g)
        # flow tangency, affine in q1 (v1 = c2 (q1 - q) - v): w = (ca zx(q1) - sa + zt(q1) / U) / N
        a_q = (ca * smp.colloc_dx + (c2 / U) * tr.w_colloc) / norm[:, None]  # (n_pl, n)
        w_const = (-sa - (tr.w_colloc @ (c2 * q + v)) / U) / norm
        gp_q = lu_solve(lu, a_q)  # G_p1 = gp_q q1 + gp_0
        gp_0 = lu_solve(lu, w_const - k_pw @ g_w1)
        # transverse generalised force at mid-step, along the load-point normals
        zxl, zyl = smp.load_dx @ q_pred, smp.load_dy @ q_pred
        nz = 1.0 / np.sqrt(1.0 + zxl**2 + zyl**2)
        phi = qd * (nz[:, None] * tr.w_load)  # (n_pl, n)
        f_q = phi.T @ (l1 @ gp_q)
        f_0 = phi.T @ (l1 @ gp_0 + l0 @ g[:n_pl])
        q1 = q_pred.copy()
        for it in range(1, max_iter + 1):  # noqa: B007 - the count is stored per step below
            v1 = c2 * (q1 - q) - v
            r = ((v1 - v) / dt + 0.5 * damp * (v1 + v) + 0.5 * omega2 * (q1 + q) + 0.5 * (f_nl(q1) + f_nl(q))
                 - (f_q @ q1 + f_0))
            jac = np.diag(c2 / dt + 0.5 * c2 * damp + 0.5 * omega2) + 0.5 * k_nl(q1) - f_q
            dq = np.linalg.solve(jac, r)
            q1 = q1 - dq
            if np.linalg.norm(dq) <= tol * max(float(np.linalg.norm(q1)), 1e-300):
                break
        else:
            raise NewtonDivergence(f"geometric march: step {k} did not converge (U = {U:.2f} m/s)")
        if not np.all(np.isfinite(q1)):
            raise NewtonDivergence(f"geometric march: non-finite state at step {k} (U = {U:.2f} m/s)")
        v = c2 * (q1 - q) - v
        q = q1
        g = np.concatenate([gp_q @ q1 + gp_0, g_w1])
        wake_z = new_wake_z
        q_out[k], v_out[k], it_out[k] = q, v, it
    t = state.t_s + dt * np.arange(1, n_steps + 1)
    final = GeometricState(q.copy(), v.copy(), g.copy(), wake_z.copy(), float(t[-1]))
    return MarchResult(t, q_out, v_out, it_out, MarchState(g.copy(), q.copy(), v.copy(), float(t[-1]))), final
