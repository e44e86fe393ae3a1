"""Leading-edge vortex lift by Polhamus's leading-edge-suction analogy, per strip (aerodynamic option).

Polhamus (NASA TN D-3767, 1966): on a sharp-edged swept wing the flow separates at the leading edge and
the leading-edge suction of the attached (potential) solution is not lost but reappears, rotated normal to
the plate, as the lift of the leading-edge vortex. For a rigid wing

.. math::

    C_L = K_p \\sin\\alpha \\cos^2\\alpha + K_v \\cos\\alpha \\sin^2\\alpha, \\qquad
    K_v = (K_p - K_p^2 K_i) / \\cos\\Lambda,

with K_p the potential lift slope, K_i = dC_Di/dC_L^2 the induced-drag factor (full suction) and Lambda
the leading-edge sweep.

Here the suction is taken from the vortex-lattice solution itself, strip by strip. The streamwise
(axial) Kutta-Joukowski force on the bound vortex of panel i (line vortex ``g_i = G_i - G_upstream``,
spanwise extent ``dy_i``) in the body frame is ``-rho g_i dy_i W_i``, ``W_i`` the total normal velocity at
its midpoint (free stream plus induced; zero only at the collocation points). A thin plate carries no
axial pressure force, so the sum over a strip is minus its leading-edge suction:

.. math::

    T_s / (\\rho U^2 d^2) = \\sum_{i \\in s} g_i (dy_i / d) (W_i / U), \\qquad
    W_i / U = -w_i + (K_b G)_i,

with ``w`` the required normal wash of :mod:`tunnel_sim.aero.uvlm` at the load points (``dz/dx - alpha``
for a static shape) and ``K_b`` the influence of every ring (plate and wake, images included) on the load
points. The suction acts normal to the leading edge, so its magnitude is ``T_s / cos Lambda``; the
analogy puts that force normal to the plate, at the strip's leading-edge panel, on the side of the
potential loading (sign of the leading-edge line vortex). The vortex lift is quadratic in the state
(circulation times normal velocity): zero with zero slope at alpha = 0, and it is taken quasi-steady
(no vortex lag) when it enters the perturbation flutter.

Induced drag for K_i is computed independently, in the Trefftz plane, from the spanwise circulation at
the trailing edge; the identity above then checks the near-field per-strip suction.

All quantities are nondimensional as in :mod:`tunnel_sim.aero.uvlm` (forces over ``rho U^2 d^2``,
circulation over ``U d``, lengths over ``d``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tunnel_sim.aero.kernel import ring_w
from tunnel_sim.aero.lattice import build_lattice
from tunnel_sim.aero.uvlm import DiscreteVortexSystem, build_vortex_system
from tunnel_sim.config import AeroConfig, PlanformConfig
from tunnel_sim.arrays import Array

__all__ = [
    "LeadingEdgeVortexModel",
    "build_leading_edge_vortex",
    "DeltaWingCoefficients",
    "rigid_wing_coefficients",
    "polhamus_lift_coefficient",
    "trefftz_induced_drag",
    "delta_wing_planform",
    "rigid_delta_wing",
    "rigid_lift_coefficient",
]



def polhamus_lift_coefficient(alpha_rad: Array | float, k_p: float, k_v: float) -> Array:
    """Polhamus's lift curve ``C_L = K_p sin a cos^2 a + K_v cos a sin^2 a`` (sign-symmetric in alpha).

    Parameters
    ----------
    alpha_rad : float or ndarray
        Angle of attack, rad.
    k_p, k_v : float
        Potential and vortex lift constants (per rad).
    """
    a = np.asarray(alpha_rad, dtype=float)
    return k_p * np.sin(a) * np.cos(a) ** 2 + k_v * np.cos(a) * np.sin(a) * np.abs(np.sin(a))


@dataclass(frozen=True)
class LeadingEdgeVortexModel:
    """Per-strip leading-edge suction and its vortex lift on a vortex lattice.

    Attributes
    ----------
    system : DiscreteVortexSystem
    bound_influence : ndarray (n_plate, n_state)
        Normal velocity over U at the load (bound-vortex midpoint) points per unit ring strength G.
    line_vortex : ndarray (n_plate, n_plate)
        ``g = D G_p``: line vortex on each bound segment.
    strip_of_panel : ndarray (n_plate,) int
    leading_panel : ndarray (n_strips,) int
        Index of the leading-edge panel of each strip (where the vortex lift is applied).
    cos_sweep : float
        cos of the leading-edge sweep.
    application : str
        ``"leading_edge"``: each strip's vortex lift on its leading-edge panel; ``"strip_loading"``: spread
        over the strip's panels in proportion to the magnitude of their potential loading (the strip's centre
        of pressure when the loading has one sign), on the side of the strip's net loading.
    """

    system: DiscreteVortexSystem
    bound_influence: Array
    line_vortex: Array
    strip_of_panel: NDArray[np.int64]
    leading_panel: NDArray[np.int64]
    cos_sweep: float
    application: str = "leading_edge"

    @property
    def n_strips(self) -> int:
        return self.leading_panel.shape[0]

    def strip_suction(self, g_state: Array, w_load: Array) -> Array:
        """Leading-edge suction of each strip over ``rho U^2 d^2``, (n_strips,) (positive forward).

        Parameters
        ----------
        g_state : ndarray (n_state,)
            Ring strengths G (plate and wake) over ``U d``.
        w_load : ndarray (n_plate,)
            Required normal wash at the load points (``dz/dx - alpha`` for a static shape), over U.
        """
        n = self.system.n_plate
        normal_velocity = -np.asarray(w_load, float) + self.bound_influence @ g_state
        return self.strip_suction_from(g_state[:n], normal_velocity)

    def strip_suction_from(self, g_plate: Array, normal_velocity: Array) -> Array:
        """Strip suction (n_strips,) from plate ring strengths (n_plate,) and the total normal velocity over U
        at the load points (n_plate,) (for a lattice whose bound influence is computed elsewhere, e.g. on a
        deformed surface)."""
        lat = self.system.lattice
        g_line = self.line_vortex @ np.asarray(g_plate, float)
        per_panel = g_line * (lat.panel_width_m / lat.grid_step_m) * np.asarray(normal_velocity, float)
        return np.bincount(self.strip_of_panel, weights=per_panel, minlength=self.n_strips)

    def vortex_forces_from(self, g_plate: Array, normal_velocity: Array) -> Array:
        """Vortex-lift panel forces (n_plate,) from plate ring strengths and load-point normal velocity."""
        t = self.strip_suction_from(g_plate, normal_velocity)
        g_line = self.line_vortex @ np.asarray(g_plate, float)
        out = np.zeros(self.system.n_plate)
        if self.application == "leading_edge":
            out[self.leading_panel] = np.sign(g_line[self.leading_panel]) * np.abs(t) / self.cos_sweep
            return out
        lat = self.system.lattice
        loading = g_line * lat.panel_width_m  # potential panel loading (steady part), up to a constant
        strip_total = np.bincount(self.strip_of_panel, weights=loading, minlength=self.n_strips)
        # weights |loading| / sum |loading|: bounded when the strip's net loading passes through zero
        strip_abs = np.bincount(self.strip_of_panel, weights=np.abs(loading), minlength=self.n_strips)
        safe = np.where(strip_abs > 0.0, strip_abs, 1.0)
        weight = np.abs(loading) / safe[self.strip_of_panel]
        return weight * (np.sign(strip_total) * np.abs(t) / self.cos_sweep)[self.strip_of_panel]

    def vortex_panel_forces(self, g_state: Array, w_load: Array) -> Array:
        """Vortex-lift normal forces over ``rho U^2 d^2`` on the plate panels, (n_plate,) (nonzero only on the
        leading-edge panel of each strip): ``sign(g_LE) |T_s| / cos Lambda``."""
        n = self.system.n_plate
        normal_velocity = -np.asarray(w_load, float) + self.bound_influence @ g_state
        return self.vortex_forces_from(g_state[:n], normal_velocity)

    def steady_forces(self, w_colloc: Array, w_load: Array) -> tuple[Array, Array]:
        """Steady (wake-settled) potential and vortex-lift panel forces over ``rho U^2 d^2``.

        Parameters
        ----------
        w_colloc : ndarray (n_plate,)
            Required normal wash at the collocation points over U (the lattice's input).
        w_load : ndarray (n_plate,)
            The same wash at the load points.

        Returns
        -------
        (potential, vortex) : two ndarrays (n_plate,)
        """
        g = self.system.steady_state(w_colloc)
        return self.system.steady_load_matrix @ np.asarray(w_colloc, float), self.vortex_panel_forces(g, w_load)


def build_leading_edge_vortex(system: DiscreteVortexSystem, leading_edge_sweep_deg: float,
                              application: str = "leading_edge") -> LeadingEdgeVortexModel:
    """Precompute the bound-point influence and strip bookkeeping of a lattice.

    Parameters
    ----------
    system : DiscreteVortexSystem
    leading_edge_sweep_deg : float
        Leading-edge sweep Lambda, deg (|Lambda| < 90).
    application : {"leading_edge", "strip_loading"}
        Where each strip's vortex lift acts (see :class:`LeadingEdgeVortexModel`).
    """
    if application not in ("leading_edge", "strip_loading"):
        raise ValueError(f"application must be 'leading_edge' or 'strip_loading', got {application!r}")
    lat = system.lattice
    if not abs(leading_edge_sweep_deg) < 89.0:
        raise ValueError(f"leading-edge sweep must lie within (-89, 89) deg, got {leading_edge_sweep_deg!r}")
    d = lat.grid_step_m
    load = lat.load_points_m / d
    horse = np.zeros(lat.n_wake, bool)
    horse[(lat.n_wake_rows - 1) * lat.n_strips :] = True
    k_plate = ring_w(load, lat.plate_rings_m / d, mirror=lat.mirror)
    k_wake = ring_w(load, lat.wake_rings_m / d, semi_infinite=horse, mirror=lat.mirror)
    n = lat.n_plate
    line = np.eye(n)
    up = lat.upstream_panel
    has_up = up >= 0
    line[np.flatnonzero(has_up), up[has_up]] = -1.0
    leading = np.array([np.flatnonzero((lat.panel_strip == s) & (lat.panel_row == 0))[0] for s in range(lat.n_strips)])
    return LeadingEdgeVortexModel(
        system,
        np.hstack([k_plate, k_wake]),
        line,
        lat.panel_strip.astype(np.int64),
        leading.astype(np.int64),
        math.cos(math.radians(leading_edge_sweep_deg)),
        application,
    )


def trefftz_induced_drag(system: DiscreteVortexSystem, g_state: Array) -> tuple[float, float]:
    """Lift and induced drag over ``rho U^2 d^2`` from the trailing-edge circulation (Trefftz plane).

    The trailing vortex sheet is the set of streamwise line vortices at the strip edges (strength the jump
    of the strip circulation ``Gamma_s = G_TE(s)``), with images when the lattice has a reflection plane;
    ``D_i = -(rho / 2) sum_s Gamma_s w_s dy_s`` with ``w_s`` their 2-D downwash at mid-strip.

    Returns
    -------
    (lift, drag) : float, float
    """
    lat = system.lattice
    d = lat.grid_step_m
    gam = np.asarray(g_state, float)[lat.trailing_panel]
    y0, y1 = lat.strip_y_m[:, 0] / d, lat.strip_y_m[:, 1] / d
    edges = np.concatenate([y0, y1])
    strength = np.concatenate([-gam, gam])  # a ring has a -x leg at y0 and a +x leg at y1
    mid = 0.5 * (y0 + y1)
    w = np.sum(strength[None, :] / (2.0 * np.pi * (mid[:, None] - edges[None, :])), axis=1)
    if lat.mirror:
        w -= np.sum(strength[None, :] / (2.0 * np.pi * (mid[:, None] + edges[None, :])), axis=1)
    dy = y1 - y0
    return float(np.sum(gam * dy)), float(-0.5 * np.sum(gam * w * dy))


@dataclass(frozen=True)
class DeltaWingCoefficients:
    """Polhamus constants of a rigid flat lattice wing, from the lattice solution.

    Attributes
    ----------
    k_p : float
        Potential lift slope dC_L/d(alpha) of the lattice, per rad.
    k_v_strip : float
        Vortex-lift constant from the summed per-strip suction, ``sum |T_s| / cos Lambda`` over
        ``q S sin^2 alpha``.
    k_i : float
        Induced-drag factor C_Di / C_L^2 from the Trefftz plane.
    k_v_identity : float
        ``(K_p - K_p^2 K_i) / cos Lambda``, Polhamus's relation with the far-field K_i.
    aspect_ratio : float
        Full-span aspect ratio (twice the half-plate's when the lattice has a reflection plane).
    """

    k_p: float
    k_v_strip: float
    k_i: float
    k_v_identity: float
    aspect_ratio: float


def rigid_wing_coefficients(lev: LeadingEdgeVortexModel, semi_span_m: float) -> DeltaWingCoefficients:
    """K_p, K_v (two ways) and K_i of the rigid flat wing at unit small incidence (linear theory).

    Parameters
    ----------
    lev : LeadingEdgeVortexModel
    semi_span_m : float
        Semi-span b, m (for the aspect ratio).
    """
    sysm = lev.system
    lat = sysm.lattice
    n = lat.n_plate
    alpha = 1.0  # linear theory: every quantity scales with alpha or alpha^2
    w = np.full(n, -alpha)
    g = sysm.steady_state(w)
    scale = 2.0 * lat.grid_step_m**2 / lat.planform_area_m2  # nondimensional force -> coefficient on S
    c_l = scale * float(np.sum(sysm.steady_load_matrix @ w))
    c_v = scale * float(np.sum(np.abs(lev.vortex_panel_forces(g, w))))
    lift_t, drag_t = trefftz_induced_drag(sysm, g)
    k_i = (scale * drag_t) / (scale * lift_t) ** 2
    k_p = c_l / alpha
    aspect = (2.0 * semi_span_m) ** 2 / (2.0 * lat.planform_area_m2) if lat.mirror else semi_span_m**2 / lat.planform_area_m2
    return DeltaWingCoefficients(k_p, c_v / alpha**2, k_i, (k_p - k_p**2 * k_i) / lev.cos_sweep, aspect)


def delta_wing_planform(aspect_ratio: float, root_chord_m: float = 0.381) -> PlanformConfig:
    """Half-plate of the flat delta wing of a given full-span aspect ratio (trailing edge normal to the stream).

    A delta of root chord ``a`` and semi-span ``b`` has ``A = (2 b)^2 / (a b) = 4 b / a`` and leading-edge sweep
    ``Lambda = atan(a / b) = atan(4 / A)``; the paper's plate is ``A = 4`` (45 deg).

    Parameters
    ----------
    aspect_ratio : float
        Full-span aspect ratio A (the lattice's reflection plane makes the full wing), within the sweep range
        that :class:`tunnel_sim.config.PlanformConfig` accepts (sweep <= 80 deg, i.e. A >= 0.705).
    root_chord_m : float
        Root chord a, m.

    Returns
    -------
    PlanformConfig
        Tip chord 0, semi-span ``A a / 4``, sweep ``atan(4 / A)``; the clamp fraction is irrelevant here.
    """
    if not (math.isfinite(aspect_ratio) and aspect_ratio > 0.0):
        raise ValueError(f"aspect_ratio must be a positive number, got {aspect_ratio!r}")
    semi_span_m = aspect_ratio * root_chord_m / 4.0
    sweep_deg = math.degrees(math.atan2(root_chord_m, semi_span_m))
    return PlanformConfig(root_chord_m=root_chord_m, tip_chord_m=0.0, semi_span_m=semi_span_m,
                          leading_edge_sweep_deg=sweep_deg)


def rigid_delta_wing(aspect_ratio: float, panels_per_root_chord: int, aero: AeroConfig | None = None,
                     root_chord_m: float = 0.381) -> tuple[LeadingEdgeVortexModel, float]:
    """The per-strip vortex-lift model of a rigid flat full-span delta wing (lattice with a reflection plane).

    Parameters
    ----------
    aspect_ratio : float
        Full-span aspect ratio A.
    panels_per_root_chord : int
        Lattice density n (square grid of side a / n; the plate carries about n^2 A / 8 panels per half).
    aero : AeroConfig, optional
        Wake length and relaxation (default: the paper's); ``mirror`` and the density are set here.
    root_chord_m : float
        Root chord a, m (the coefficients do not depend on it).

    Returns
    -------
    (lev, semi_span_m) : LeadingEdgeVortexModel, float
        Pass both to :func:`rigid_wing_coefficients`.
    """
    planform = delta_wing_planform(aspect_ratio, root_chord_m)
    base = AeroConfig() if aero is None else aero
    aero_cfg = dataclasses.replace(base, mirror=True, panels_per_root_chord=int(panels_per_root_chord))
    lattice = build_lattice(planform, aero_cfg)
    system = build_vortex_system(lattice, aero_cfg.wake_relaxation)
    return build_leading_edge_vortex(system, planform.leading_edge_sweep_deg), planform.semi_span_m


def rigid_lift_coefficient(lev: LeadingEdgeVortexModel, alpha_rad: float) -> float:
    """Lift coefficient of the rigid flat wing at finite incidence with the per-strip vortex lift.

    Flow tangency ``sin(alpha)`` on the plate, the potential normal force carried by the chordwise flow
    ``cos(alpha)``, the strips' vortex lift normal to the plate, and lift = normal force times ``cos(alpha)``;
    for small alpha this is ``K_p sin a cos^2 a + K_v cos a sin^2 a`` with the lattice's constants.

    Parameters
    ----------
    lev : LeadingEdgeVortexModel
    alpha_rad : float
        Angle of attack, rad.

    Returns
    -------
    float
        C_L on the planform area (full span when the lattice has a reflection plane).
    """
    lat = lev.system.lattice
    w = np.full(lat.n_plate, -math.sin(alpha_rad))
    potential, vortex = lev.steady_forces(w, w)
    scale = 2.0 * lat.grid_step_m**2 / lat.planform_area_m2
    c_n = scale * (float(np.sum(potential)) * math.cos(alpha_rad) + float(np.sum(vortex)))
    return c_n * math.cos(alpha_rad)
