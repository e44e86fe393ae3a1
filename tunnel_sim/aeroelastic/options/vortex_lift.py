"""The quasi-static leading-edge vortex lift as a force of the time march (flat lattice, varying wash).

The vortex lift of :mod:`tunnel_sim.aero.polhamus` (option ``aero.leading_edge_vortex``) is a function of the
steady lattice solution for the instantaneous normal wash. On the flat lattice the wash at the collocation
and load points is ``w_c = dPhi/dx|_c q + w_e`` and ``w_l = dPhi/dx|_l q + w_e``, with ``w_e`` the external
wash of the step (``-alpha0`` and the gusts, over U; the gust at a panel's load point is taken as at its
collocation point, a quarter and three quarters of the same panel, d/2 apart, far inside the turbulence's
correlation length). Everything the per-strip suction needs is then affine in ``q``:

.. math::

    g = D G_s w_c = L q + l_e, \\qquad W = -w_l + B G_s w_c = N q + n_e,

with ``G_s`` the steady plate circulation per unit wash, ``D`` the line-vortex difference, ``B`` the ring
influence at the load points (wake included), ``L = D G_s dPhi/dx|_c``, ``N = B G_s dPhi/dx|_c -
dPhi/dx|_l``, ``l_e = D G_s w_e``, ``n_e = (B G_s - I) w_e``. The strip suction ``T_s = sum_{i in s}
(dy_i / d) g_i W_i`` is quadratic in ``q``; the force and its exact tangent follow (see
:meth:`VortexLiftTerms.force_and_tangent`). The compiled marcher evaluates the same expressions
(:mod:`tunnel_sim.aeroelastic.options.vortex_lift_kernel`), so the tunnel node can march the option in real time.

The deformed-lattice option (``aero.deformed_static_lattice``) rebuilds the lattice about a static shape;
these terms are for the flat lattice only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tunnel_sim.arrays import Array

__all__ = ["VortexLiftTerms", "vortex_lift_terms", "STRIP_LOADING", "LEADING_EDGE"]

LEADING_EDGE = 0
"""Application code: each strip's vortex lift on its leading-edge panel."""
STRIP_LOADING = 1
"""Application code: spread over the strip in proportion to the magnitude of the potential loading."""


@dataclass(frozen=True)
class VortexLiftTerms:
    """The vortex lift ``Q_v(q, w_e)`` of the flat lattice, in the affine form the marcher evaluates.

    Attributes
    ----------
    line_q : ndarray (n_plate, n)
        ``L``: line-vortex strength over ``U d`` per unit modal coordinate.
    normal_q : ndarray (n_plate, n)
        ``N``: load-point normal velocity over U per unit modal coordinate.
    line_w, normal_w : ndarray (n_plate, n_plate)
        ``D G_s`` and ``B G_s - I``: the same per unit external wash (over U).
    width_over_d : ndarray (n_plate,)
        Spanwise extent of each bound vortex over the grid step.
    strip_of_panel : ndarray (n_plate,) int
    leading_panel : ndarray (n_strips,) int
    load_modes : ndarray (n_plate, n)
        Mode shapes at the load points, m per unit q (the generalised-force weights).
    inv_cos_sweep : float
        ``1 / cos Lambda``: the suction acts normal to the leading edge.
    application : int
        :data:`LEADING_EDGE` or :data:`STRIP_LOADING`.
    """

    line_q: Array
    normal_q: Array
    line_w: Array
    normal_w: Array
    width_over_d: Array
    strip_of_panel: NDArray[np.int64]
    leading_panel: NDArray[np.int64]
    load_modes: Array
    inv_cos_sweep: float
    application: int

    @property
    def n_strips(self) -> int:
        return int(self.leading_panel.shape[0])

    def external(self, w_ext_rows: Array) -> tuple[Array, Array]:
        """``(l_e, n_e)`` rows for external-wash rows ``w_ext_rows`` (m, n_plate) over U: two (m, n_plate)."""
        w = np.atleast_2d(np.asarray(w_ext_rows, dtype=float))
        return (np.ascontiguousarray(w @ self.line_w.T), np.ascontiguousarray(w @ self.normal_w.T))

    def force_and_tangent(self, dynamic_factor_n: float, q: Array, line_e: Array, normal_e: Array
                          ) -> tuple[Array, Array]:
        """Vortex-lift generalised force (N per unit q) and its tangent ``dQ_v/dq`` (numpy reference).

        Parameters
        ----------
        dynamic_factor_n : float
            ``rho U^2 d^2``, N.
        q : ndarray (n,)
            Modal coordinates.
        line_e, normal_e : ndarray (n_plate,)
            External parts ``l_e``, ``n_e`` of the step (one row of :meth:`external`).

        Returns
        -------
        force : ndarray (n,)
        tangent : ndarray (n, n)

        Notes
        -----
        ``sign`` has zero derivative almost everywhere; where a suction or a leading-edge line vortex is
        exactly zero (the flat plate at zero incidence) the one-sided slopes differ and the tangent returned
        is the mean of the two (zero), which is the vortex lift's own zero slope at zero incidence.
        """
        g = self.line_q @ q + line_e
        nv = self.normal_q @ q + normal_e
        per_panel = self.width_over_d * g * nv
        strips = self.n_strips
        t = np.bincount(self.strip_of_panel, weights=per_panel, minlength=strips)
        d_panel = self.width_over_d[:, None] * (nv[:, None] * self.line_q + g[:, None] * self.normal_q)
        dt = np.zeros((strips, q.shape[0]))
        np.add.at(dt, self.strip_of_panel, d_panel)
        if self.application == LEADING_EDGE:
            lead = self.leading_panel
            c = np.sign(g[lead]) * self.inv_cos_sweep
            out = c * np.abs(t)
            modes = self.load_modes[lead]
            force = out @ modes
            tangent = modes.T @ ((c * np.sign(t))[:, None] * dt)
            return dynamic_factor_n * force, dynamic_factor_n * tangent
        a = self.width_over_d * g  # potential loading, up to a constant
        s_abs = np.bincount(self.strip_of_panel, weights=np.abs(a), minlength=strips)
        s_tot = np.bincount(self.strip_of_panel, weights=a, minlength=strips)
        safe = np.where(s_abs > 0.0, s_abs, 1.0)[self.strip_of_panel]
        weight = np.abs(a) / safe
        sign_l = np.sign(s_tot)[self.strip_of_panel]
        mag = np.abs(t)[self.strip_of_panel]
        out = weight * sign_l * mag * self.inv_cos_sweep
        # d weight_i = (sign(a_i) da_i - weight_i dS_s) / S_s, da_i = (dy_i/d) L_i, dS_s = sum sign(a_j) da_j
        da = self.width_over_d[:, None] * self.line_q
        ds = np.zeros((strips, q.shape[0]))
        np.add.at(ds, self.strip_of_panel, np.sign(a)[:, None] * da)
        d_weight = (np.sign(a)[:, None] * da - weight[:, None] * ds[self.strip_of_panel]) / safe[:, None]
        d_out = (sign_l * self.inv_cos_sweep)[:, None] * (
            d_weight * mag[:, None] + (weight * np.sign(t)[self.strip_of_panel])[:, None] * dt[self.strip_of_panel])
        return dynamic_factor_n * (out @ self.load_modes), dynamic_factor_n * (self.load_modes.T @ d_out)


def vortex_lift_terms(options) -> VortexLiftTerms:
    """The march terms of an :class:`~tunnel_sim.aeroelastic.options.aero_options.AeroOptions` with the vortex lift on.

    Parameters
    ----------
    options : AeroOptions
        On the modal basis the march runs in (its ``transfer`` and ``samples``).

    Raises
    ------
    ValueError
        If the deformed-lattice option is on (these terms are for the flat lattice).
    """
    if options.deformed_static_lattice:
        raise ValueError("vortex_lift_terms: the march terms are for the flat lattice (deformed_static_lattice off)")
    lev = options.lev
    vortex = options.vortex
    lat = vortex.lattice
    n_plate = lat.n_plate
    steady = vortex.steady_matrix  # (n_state, n_plate): all ring strengths per unit wash
    gain = steady[:n_plate]
    bound = lev.bound_influence @ steady  # B G_s, (n_plate, n_plate)
    line_w = lev.line_vortex @ gain
    normal_w = bound - np.eye(n_plate)
    slope_c = options.transfer.dw_dx_colloc
    slope_l = options.samples.load_dx
    application = LEADING_EDGE if lev.application == "leading_edge" else STRIP_LOADING
    return VortexLiftTerms(
        np.ascontiguousarray(line_w @ slope_c),
        np.ascontiguousarray(bound @ slope_c - slope_l),
        np.ascontiguousarray(line_w),
        np.ascontiguousarray(normal_w),
        np.ascontiguousarray(np.broadcast_to(lat.panel_width_m / lat.grid_step_m, (n_plate,)), dtype=float),
        np.ascontiguousarray(lev.strip_of_panel, dtype=np.int64),
        np.ascontiguousarray(lev.leading_panel, dtype=np.int64),
        np.ascontiguousarray(options.transfer.w_load),
        float(1.0 / lev.cos_sweep),
        application,
    )
