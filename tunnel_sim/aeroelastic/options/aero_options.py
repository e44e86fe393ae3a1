"""Switchable aerodynamic options in the static equilibrium and the perturbation flutter.

``aero.leading_edge_vortex`` (Polhamus vortex lift per strip, :mod:`tunnel_sim.aero.polhamus`) and
``aero.deformed_static_lattice`` (the lattice on the static surface, :mod:`tunnel_sim.aero.deformed`) both
change the steady generalised aerodynamic force ``Q_a(q)``, which is then no longer the linear
``K_a q + k_w w_ext`` of the default model. The static equilibrium

.. math::

    \\omega^2 q + f_{nl}(q) = Q_a(q)

is solved by a fixed point on the correction ``dQ(q) = Q_a(q) - K_a q - k_w w_ext``: each pass solves the
default (linear-aerodynamics) equilibrium with the frozen correction as an extra load, by the project's
Newton solver, until the modal state changes by less than ``aero.deformed_static_tolerance`` relative to its
size. This is the "iterate shape and loads to convergence" of the deformed option.

Perturbation flutter about that state:

- deformed lattice: the full unsteady lattice is rebuilt on the static surface (geometry frozen in the
  perturbation: the moving-lattice terms belong to the geometrically nonlinear march, which is not
  implemented), with the transverse generalised force scaled by the load-point normal's z component;
- vortex lift: quasi-steady (no vortex lag), its stiffness ``-d Q_v / d q`` at the static state (central
  differences) is added to the structure's tangent.

With both options off nothing here is used (the default path is the paper's linear model). The LCO march
with the options is :mod:`tunnel_sim.aeroelastic.marchers.option_march`. The compiled marcher of the tunnel node
carries the flat lattice's vortex lift (:attr:`AeroOptions.march_terms`); for the two geometric options
:meth:`AeroOptions.require_compiled_march` says plainly that it does not, instead of silently marching the
linear model.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tunnel_sim.aero.deformed import DeformedShape, deformed_steady_influence, deformed_vortex_system
from tunnel_sim.aero.polhamus import LeadingEdgeVortexModel, build_leading_edge_vortex
from tunnel_sim.aero.transfer import ModalTransfer
from tunnel_sim.aero.uvlm import DiscreteVortexSystem
from tunnel_sim.arrays import Array

__all__ = ["AeroOptions", "build_aero_options", "OptionStaticDivergence", "active_options",
           "GEOMETRIC_MARCH_NOT_COMPILED", "DEFORMED_LATTICE_NOT_COMPILED", "central_jacobian"]

DEFORMED_LATTICE_NOT_COMPILED = (
    "the lattice rebuilt about the static shape is a new lattice for every speed and angle (a shape/load "
    "iteration and a new 645-state vortex system each), and the tunnel's speed and angle change continuously; "
    "it is modelled in tunnel-sim static, flutter and lco and in the theory, not in the compiled marcher"
)
GEOMETRIC_MARCH_NOT_COMPILED = (
    "the lattice that follows the plate rebuilds its influence matrices every step (about 19 ms a step, some "
    "0.03x real time at 52 m/s), which the real-time node cannot afford; it is modelled in tunnel-sim lco and "
    "the theory"
)



def central_jacobian(f, q: Array, relative_step: float = 1e-6) -> Array:
    """``df/dq`` (n, n) by central differences with the step ``relative_step`` of ``|q|`` (at least of 1e-6).

    Parameters
    ----------
    f : callable (n,) -> (n,)
    q : ndarray (n,)
    relative_step : float
    """
    n = q.shape[0]
    h = relative_step * max(float(np.linalg.norm(q)), 1e-6)
    out = np.empty((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        out[:, k] = (f(q + e) - f(q - e)) / (2.0 * h)
    return out


class OptionStaticDivergence(RuntimeError):
    """The shape/load fixed point of the aerodynamic options did not converge."""


def active_options(aero_cfg) -> list[str]:
    """Names of the aerodynamic options switched on in an :class:`~tunnel_sim.config.AeroConfig`."""
    return [k for k in ("leading_edge_vortex", "deformed_static_lattice", "geometric_nonlinear_march") if getattr(aero_cfg, k)]


@dataclass(frozen=True)
class _ModeSamples:
    """Mode shapes (per unit q) sampled where the deformed lattice needs heights and slopes."""

    rings: Array  # (n_plate, 4, n)
    wake: Array  # (n_wake, 4, n)
    colloc: Array
    colloc_dx: Array
    colloc_dy: Array
    load: Array
    load_dx: Array
    load_dy: Array


@dataclass(frozen=True)
class AeroOptions:
    """The options of one configuration and everything they precompute (speed independent).

    Attributes
    ----------
    leading_edge_vortex, deformed_static_lattice, geometric_nonlinear_march : bool
    tolerance : float
        Relative convergence of the shape/load fixed point.
    vortex : DiscreteVortexSystem
        The flat lattice's vortex system.
    lev : LeadingEdgeVortexModel
        Per-strip suction bookkeeping on the flat lattice.
    transfer : ModalTransfer
        Flat-lattice mode samples (the default model's).
    samples : _ModeSamples
    """

    leading_edge_vortex: bool
    deformed_static_lattice: bool
    tolerance: float
    vortex: DiscreteVortexSystem
    lev: LeadingEdgeVortexModel
    transfer: ModalTransfer
    samples: _ModeSamples
    geometric_nonlinear_march: bool = False
    max_passes: int = 80

    def require_compiled_march(self, what: str = "the compiled marcher") -> None:
        """Raise :class:`~tunnel_sim.config.ConfigError` naming the key when an option is on that the compiled
        marcher does not carry (the deformed static lattice, the geometric march); the vortex lift passes."""
        from tunnel_sim.config import ConfigError

        if self.geometric_nonlinear_march:
            raise ConfigError("aero.geometric_nonlinear_march", f"{what}: {GEOMETRIC_MARCH_NOT_COMPILED}")
        if self.deformed_static_lattice:
            raise ConfigError("aero.deformed_static_lattice", f"{what}: {DEFORMED_LATTICE_NOT_COMPILED}")

    @cached_property
    def march_terms(self):
        """The vortex lift in the affine form the compiled marcher evaluates
        (:class:`~tunnel_sim.aeroelastic.options.vortex_lift.VortexLiftTerms`; flat lattice, computed once)."""
        from tunnel_sim.aeroelastic.options.vortex_lift import vortex_lift_terms

        return vortex_lift_terms(self)

    def in_basis(self, basis: Array) -> "AeroOptions":
        """The same options on modal coordinates ``p`` with ``q = basis p`` (e.g. the modes loaded by the
        accelerometer's mass, :mod:`tunnel_sim.rig.added_mass`).

        Parameters
        ----------
        basis : ndarray (n, n)
        """
        x = np.asarray(basis, dtype=float)
        tr = self.transfer
        transfer = dataclasses.replace(tr, w_colloc=tr.w_colloc @ x, dw_dx_colloc=tr.dw_dx_colloc @ x,
                                       w_load=tr.w_load @ x)
        samples = _ModeSamples(*(getattr(self.samples, f.name) @ x for f in dataclasses.fields(self.samples)))
        return dataclasses.replace(self, transfer=transfer, samples=samples)

    # ------------------------------------------------------------------ geometry
    def shape(self, q: Array) -> DeformedShape:
        """Heights and slopes of the static shape ``z = Phi q`` at the lattice points."""
        s = self.samples
        return DeformedShape(s.rings @ q, s.wake @ q, s.colloc @ q, s.colloc_dx @ q, s.colloc_dy @ q,
                             s.load @ q, s.load_dx @ q, s.load_dy @ q)

    # ------------------------------------------------------------------ steady loads
    def steady_panel_forces(self, q: Array, alpha0_rad: float) -> tuple[Array, Array, Array]:
        """Steady potential and vortex-lift panel forces over ``rho U^2 d^2`` and the load-point ``n_z``.

        Returns
        -------
        potential, vortex, n_z : ndarrays (n_plate,)
        """
        lat = self.vortex.lattice
        n = lat.n_plate
        if self.deformed_static_lattice:
            sh = self.shape(q)
            k_s, b_s = deformed_steady_influence(lat, sh, with_bound=self.leading_edge_vortex)
            ca, sa = np.cos(alpha0_rad), np.sin(alpha0_rad)
            norm_c = np.sqrt(1.0 + sh.dzdx_colloc**2 + sh.dzdy_colloc**2)
            norm_l = np.sqrt(1.0 + sh.dzdx_load**2 + sh.dzdy_load**2)
            w_c = -(ca * -sh.dzdx_colloc + sa) / norm_c  # -V.n / U
            w_l = -(ca * -sh.dzdx_load + sa) / norm_l
            g_p = np.linalg.solve(k_s, w_c)
            potential = (lat.panel_width_m / lat.grid_step_m) * (self.lev.line_vortex @ g_p)
            n_z = 1.0 / norm_l
            vortex = np.zeros(n)
            if self.leading_edge_vortex:
                vortex = self.lev.vortex_forces_from(g_p, -w_l + b_s @ g_p)
            return potential, vortex, n_z
        tr = self.transfer
        w_c = tr.dw_dx_colloc @ q - alpha0_rad
        potential = self.vortex.steady_load_matrix @ w_c
        vortex = np.zeros(n)
        if self.leading_edge_vortex:
            w_l = self.samples.load_dx @ q - alpha0_rad
            vortex = self.lev.vortex_panel_forces(self.vortex.steady_state(w_c), w_l)
        return potential, vortex, np.ones(n)

    def steady_generalised_force(self, dynamic_factor_n: float, q: Array, alpha0_rad: float,
                                 vortex_only: bool = False) -> Array:
        """Steady generalised aerodynamic force Q_a(q), N (per unit modal coordinate), shape (n,)."""
        potential, vortex, n_z = self.steady_panel_forces(q, alpha0_rad)
        f = vortex if vortex_only else potential + vortex
        return dynamic_factor_n * ((n_z * f) @ self.transfer.w_load)

    # ------------------------------------------------------------------ static equilibrium
    def static_equilibrium(self, system, alpha0_rad: float, q_guess: Array | None = None, nonlinear: bool = True,
                           tol: float = 1e-11, max_iter: int = 60):
        """Static equilibrium with the options' steady loads (same contract as
        :func:`tunnel_sim.aeroelastic.model.static.static_equilibrium`)."""
        from tunnel_sim.aeroelastic.model.static import StaticDivergence, StaticState, static_equilibrium

        model = system.model
        base = dataclasses.replace(model, aero_options=None)
        base_system = base.at_speed(system.speed_mps)
        st = model.structure if nonlinear else type(model.structure)(model.structure.omega_rad_s, model.structure.damping_ratio, None)
        k_a, k_w = base_system.steady_aero_matrices()
        w_ext = base_system.w_ext(alpha0_rad)
        qd = system.dynamic_factor

        def correction(q: Array) -> Array:
            return self.steady_generalised_force(qd, q, alpha0_rad) - (k_a @ q + k_w @ w_ext)

        start = static_equilibrium(base_system, alpha0_rad, q_guess, nonlinear, tol, max_iter)
        q = start.q
        passes = 0
        for passes in range(1, self.max_passes + 1):  # noqa: B007 - the count is reported below
            extra = correction(q)
            q_new = _static_with_extra_load(base_system, st, alpha0_rad, extra, q, tol, max_iter)
            step = float(np.linalg.norm(q_new - q))
            q = q_new
            if step <= self.tolerance * max(float(np.linalg.norm(q)), 1e-30):
                break
        else:
            raise StaticDivergence(
                f"aerodynamic options: the shape/load iteration did not converge in {self.max_passes} passes at "
                f"U = {system.speed_mps:.2f} m/s, alpha0 = {np.degrees(alpha0_rad):.3f} deg"
            )
        tangent = st.nonlinear_tangent(q)
        if self.leading_edge_vortex:
            tangent = tangent - self._vortex_stiffness(qd, q, alpha0_rad)
        resid = (system.stiffness @ q + st.nonlinear_force(q) - self.steady_generalised_force(qd, q, alpha0_rad))
        s_ss = base.steady_aero_state(model.transfer.dw_dx_colloc @ q + w_ext)
        return StaticState(q, tangent, s_ss, passes, float(np.linalg.norm(resid)))

    def _vortex_stiffness(self, qd: float, q: Array, alpha0_rad: float) -> Array:
        """``d Q_v / d q`` at q by central differences (step 1e-6 of the state's scale), (n, n)."""
        return central_jacobian(lambda x: self.steady_generalised_force(qd, x, alpha0_rad, vortex_only=True), q)

    # ------------------------------------------------------------------ perturbation system
    def perturbation_system(self, system, static):
        """The discrete system to linearise about ``static``: with the deformed option and the full lattice,
        the unsteady lattice rebuilt on the static surface; otherwise ``system`` itself."""
        model = system.model
        if not self.deformed_static_lattice or static is None or model.aero_name != "full":
            return system
        sh = self.shape(static.q)
        vs, _ = deformed_vortex_system(self.vortex.lattice, sh, self.vortex.wake_relaxation)
        n_z = 1.0 / np.sqrt(1.0 + sh.dzdx_load**2 + sh.dzdy_load**2)
        tr = dataclasses.replace(model.transfer, w_load=model.transfer.w_load * n_z[:, None])
        deformed = dataclasses.replace(model, aero=vs.as_state_space(), transfer=tr,
                                       steady_panel_gain=vs.steady_load_matrix, aero_options=None)
        return deformed.at_speed(system.speed_mps)


def _static_with_extra_load(system, structure, alpha0_rad: float, extra: Array, q_start: Array, tol: float,
                            max_iter: int) -> Array:
    """Default static equilibrium with an extra constant generalised load (N), Newton from ``q_start``."""
    from tunnel_sim.aeroelastic.model.static import StaticDivergence
    from tunnel_sim.structure.static import solve_static

    k_a, k_w = system.steady_aero_matrices()
    load = k_w @ system.w_ext(alpha0_rad) + extra
    for n_steps in (1, 4, 16):
        try:
            q = solve_static(structure.omega_rad_s, structure.nonlinear_force, structure.nonlinear_tangent, load,
                             n_load_steps=n_steps, q_start=q_start, rtol=tol, max_iter=max_iter,
                             linear_stiffness=system.stiffness - k_a)
        except (RuntimeError, np.linalg.LinAlgError):
            continue
        if np.all(np.isfinite(q)):
            return q
    raise StaticDivergence(
        f"aerodynamic options: no static equilibrium at U = {system.speed_mps:.2f} m/s, "
        f"alpha0 = {np.degrees(alpha0_rad):.3f} deg"
    )


def build_aero_options(aero_cfg, planform, vortex: DiscreteVortexSystem, transfer: ModalTransfer, evaluator) -> AeroOptions | None:
    """The options of a configuration, or None when both are off (the default linear model).

    Parameters
    ----------
    aero_cfg : AeroConfig
    planform : PlanformConfig
    vortex : DiscreteVortexSystem
        The flat lattice's system.
    transfer : ModalTransfer
    evaluator : callable
        ``StructuralModel.evaluate`` (points (p, 2) m -> mode shapes with ``w, dw_dx, dw_dy``).
    """
    if not active_options(aero_cfg):
        return None
    lat = vortex.lattice
    lev = build_leading_edge_vortex(vortex, planform.leading_edge_sweep_deg, aero_cfg.vortex_lift_application)
    a, b = planform.root_chord_m, planform.semi_span_m
    tan_le = np.tan(np.radians(planform.leading_edge_sweep_deg))
    x_te_tip = b * tan_le + planform.tip_chord_m

    def clip(xy: Array) -> Array:
        xy = np.array(xy, float, copy=True)
        x_le = xy[:, 1] * tan_le
        x_te = a + xy[:, 1] * (x_te_tip - a) / b
        xy[:, 0] = np.clip(xy[:, 0], x_le, x_te)
        return xy

    n_pl, n_w = lat.n_plate, lat.n_wake
    ring_pts = clip(lat.plate_rings_m.reshape(-1, 2))
    wake_pts = clip(lat.wake_rings_m.reshape(-1, 2))
    ev_r = evaluator(ring_pts)
    ev_w = evaluator(wake_pts)
    ev_c = evaluator(lat.collocation_m)
    ev_l = evaluator(lat.load_points_m)
    n = transfer.n_modes
    samples = _ModeSamples(
        np.asarray(ev_r.w).reshape(n_pl, 4, n),
        np.asarray(ev_w.w).reshape(n_w, 4, n),
        np.asarray(ev_c.w), np.asarray(ev_c.dw_dx), np.asarray(ev_c.dw_dy),
        np.asarray(ev_l.w), np.asarray(ev_l.dw_dx), np.asarray(ev_l.dw_dy),
    )
    return AeroOptions(bool(aero_cfg.leading_edge_vortex), bool(aero_cfg.deformed_static_lattice),
                       float(aero_cfg.deformed_static_tolerance), vortex, lev, transfer, samples,
                       bool(aero_cfg.geometric_nonlinear_march))
