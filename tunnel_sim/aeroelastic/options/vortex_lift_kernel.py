"""The compiled evaluation of the vortex-lift force and its tangent inside the time march.

The same expressions as :meth:`tunnel_sim.aeroelastic.options.vortex_lift.VortexLiftTerms.force_and_tangent` (the
numpy reference, held equal by a test), written as loops for :func:`tunnel_sim.aeroelastic.marchers.kernels.march_kernel`.
:func:`pack_vortex_lift` packs the terms into the tuple the kernel takes; :func:`no_vortex_lift` is the
empty tuple of the same types (vortex lift off, one compiled signature for both).
"""

from __future__ import annotations

import numba
import numpy as np

from tunnel_sim.arrays import Array

__all__ = ["pack_vortex_lift", "no_vortex_lift", "vortex_lift_eval"]


def pack_vortex_lift(terms, dynamic_factor_n: float, w_ext_rows: Array, w_ext_prev: Array) -> tuple:
    """The kernel's vortex-lift tuple for one march.

    Parameters
    ----------
    terms : VortexLiftTerms
    dynamic_factor_n : float
        ``rho U^2 d^2`` of the system, N.
    w_ext_rows : ndarray (m, n_plate)
        External wash rows of the march (m = 1 when constant), over U.
    w_ext_prev : ndarray (n_plate,)
        External wash at the initial time.

    Returns
    -------
    tuple
        ``(line_q, normal_q, width_over_d, strip_of_panel, leading_panel, load_modes, inv_cos_sweep,
        application, dynamic_factor_n, line_e, normal_e)``; ``line_e``/``normal_e`` have row 0 for the
        initial time and row ``k + 1`` for the end of step ``k`` (or two rows when the wash is constant).
    """
    rows = np.vstack([np.asarray(w_ext_prev, float)[None, :], np.atleast_2d(np.asarray(w_ext_rows, float))])
    line_e, normal_e = terms.external(rows)
    return (terms.line_q, terms.normal_q, terms.width_over_d, terms.strip_of_panel, terms.leading_panel,
            terms.load_modes, float(terms.inv_cos_sweep), int(terms.application), float(dynamic_factor_n),
            line_e, normal_e)


def no_vortex_lift() -> tuple:
    """The vortex-lift tuple with nothing in it (same element types as :func:`pack_vortex_lift`)."""
    e2 = np.zeros((0, 0))
    ei = np.zeros(0, dtype=np.int64)
    return (e2, e2, np.zeros(0), ei, ei, e2, 1.0, 0, 0.0, e2, e2)


@numba.njit(cache=True, fastmath=True)
def _suction(line_q, normal_q, width, strip_of, line_e, normal_e, row, q, g, nv, t, dt, want_tangent) -> None:
    """Line vortices ``g = L q + l_e``, normal velocities ``nv = N q + n_e`` (n_plate,), the strip suctions
    ``t`` (n_strips,) and, when asked, their derivatives ``dt`` (n_strips, n), in place."""
    n = q.shape[0]
    t[:] = 0.0
    for i in range(line_q.shape[0]):
        acc_g = line_e[row, i]
        acc_n = normal_e[row, i]
        for j in range(n):
            acc_g += line_q[i, j] * q[j]
            acc_n += normal_q[i, j] * q[j]
        g[i] = acc_g
        nv[i] = acc_n
        t[strip_of[i]] += width[i] * acc_g * acc_n
    dt[:, :] = 0.0
    if want_tangent:
        for i in range(line_q.shape[0]):
            s = strip_of[i]
            for j in range(n):
                dt[s, j] += width[i] * (nv[i] * line_q[i, j] + g[i] * normal_q[i, j])


@numba.njit(cache=True, fastmath=True)
def _leading_edge_force(lead, modes, inv_cos, qd, g, t, dt, force, tangent, want_tangent) -> None:
    """Each strip's ``sign(g_LE) |T_s| / cos Lambda`` on its leading-edge panel: force and tangent added."""
    n = force.shape[0]
    for s in range(lead.shape[0]):
        p = lead[s]
        c = np.sign(g[p]) * inv_cos
        out = c * abs(t[s])
        cs = c * np.sign(t[s])
        for k in range(n):
            force[k] += qd * out * modes[p, k]
            if want_tangent:
                for j in range(n):
                    tangent[k, j] += qd * modes[p, k] * cs * dt[s, j]


@numba.njit(cache=True, fastmath=True)
def _strip_loading_force(line_q, width, strip_of, modes, inv_cos, qd, g, t, dt, force, tangent,
                         want_tangent) -> None:
    """Each strip's vortex lift spread over its panels like ``|potential loading|``: force and tangent added."""
    n = force.shape[0]
    n_strips = t.shape[0]
    s_abs = np.zeros(n_strips)
    s_tot = np.zeros(n_strips)
    ds = np.zeros((n_strips, n))
    for i in range(line_q.shape[0]):
        a = width[i] * g[i]
        s_abs[strip_of[i]] += abs(a)
        s_tot[strip_of[i]] += a
        if want_tangent:
            for j in range(n):
                ds[strip_of[i], j] += np.sign(a) * width[i] * line_q[i, j]
    d_out = np.empty(n)
    for i in range(line_q.shape[0]):
        s = strip_of[i]
        a = width[i] * g[i]
        safe = s_abs[s] if s_abs[s] > 0.0 else 1.0
        weight = abs(a) / safe
        sign_l = np.sign(s_tot[s]) * inv_cos
        mag = abs(t[s])
        for k in range(n):
            force[k] += qd * weight * sign_l * mag * modes[i, k]
        if want_tangent:
            for j in range(n):
                d_w = (np.sign(a) * width[i] * line_q[i, j] - weight * ds[s, j]) / safe
                d_out[j] = sign_l * (d_w * mag + weight * np.sign(t[s]) * dt[s, j])
            for k in range(n):
                for j in range(n):
                    tangent[k, j] += qd * modes[i, k] * d_out[j]


@numba.njit(cache=True, fastmath=True)
def vortex_lift_eval(lev, q: Array, row: int, force: Array, tangent: Array, want_tangent: bool) -> None:
    """Vortex-lift generalised force (N) at ``q`` with the external wash of row ``row``, and its tangent.

    Parameters
    ----------
    lev : tuple
        From :func:`pack_vortex_lift`.
    q : ndarray (n,)
    row : int
        Row of ``line_e``/``normal_e`` (0: initial time, k + 1: end of step k).
    force : ndarray (n,)
        Output.
    tangent : ndarray (n, n)
        Output (``dQ_v/dq``) when ``want_tangent``.
    want_tangent : bool
    """
    line_q, normal_q, width, strip_of, lead, modes, inv_cos, application, qd, line_e, normal_e = lev
    n = q.shape[0]
    n_plate = line_q.shape[0]
    n_strips = lead.shape[0]
    g = np.empty(n_plate)
    nv = np.empty(n_plate)
    t = np.zeros(n_strips)
    dt = np.zeros((n_strips, n))
    _suction(line_q, normal_q, width, strip_of, line_e, normal_e, row, q, g, nv, t, dt, want_tangent)
    force[:] = 0.0
    if want_tangent:
        tangent[:, :] = 0.0
    if application == 0:
        _leading_edge_force(lead, modes, inv_cos, qd, g, t, dt, force, tangent, want_tangent)
    else:
        _strip_loading_force(line_q, width, strip_of, modes, inv_cos, qd, g, t, dt, force, tangent, want_tangent)
