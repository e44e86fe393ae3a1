"""The vortex lattice on a deformed (static) plate surface: 3-D Biot-Savart, normals and load directions.

Aerodynamic option ``aero.deformed_static_lattice``. The planar lattice of :mod:`tunnel_sim.aero.lattice`
is lifted onto the surface ``z(x, y)`` of a static plate shape: every ring vertex, collocation point and
load point moves to its height z (the wake leaves the deformed trailing edge and runs streamwise at the
trailing-edge height, as the flat lattice's wake runs in the plate plane); the flow tangency is imposed
along the deformed unit normals ``n = (-z_x, -z_y, 1) / |.|`` and the panel normal forces act along them.

Boundary condition (the input of :mod:`tunnel_sim.aero.uvlm` generalised): ``K G = w`` with
``K_ij = v_j(P_i) . n_i`` (the normal velocity at collocation point i of ring j, per unit strength) and
``w = -V_inf . n / U``, ``V_inf = U (cos alpha, 0, sin alpha)`` in the root (body) frame. For a flat plate
and small angles ``w = dz/dx - alpha``: the linear model. The load-point normal component ``n_z`` scales
the transverse generalised force (the in-plane components of the normal force do work only on in-plane
displacements, which the transverse modal model does not carry).

Everything here is pure geometry and linear algebra on arrays; lengths in any consistent unit (the
caller divides by d).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tunnel_sim.aero.kernel import CUTOFF, assemble_rings
from tunnel_sim.aero.lattice import VortexLattice
from tunnel_sim.aero.uvlm import DiscreteVortexSystem, build_vortex_system
from tunnel_sim.arrays import Array

__all__ = [
    "segment_velocity_3d",
    "semi_infinite_velocity_3d",
    "ring_normal_influence_3d",
    "DeformedShape",
    "deformed_vortex_system",
    "unit_normals",
    "deformed_steady_influence",
]

_FOUR_PI = 4.0 * np.pi


def segment_velocity_3d(points: Array, a: Array, b: Array) -> Array:
    """Velocity induced at points by unit straight vortex segments a -> b (Biot-Savart, Katz & Plotkin 10.115).

    Parameters
    ----------
    points : ndarray (p, 3)
    a, b : ndarray (s, 3)

    Returns
    -------
    ndarray (p, s, 3)
        Velocity per unit circulation (1 / length). Zero within a relative cut-off of the segment's line.
    """
    p = np.asarray(points, float)[:, None, :]
    a = np.asarray(a, float)[None, :, :]
    b = np.asarray(b, float)[None, :, :]
    r0, r1, r2 = b - a, p - a, p - b
    cross = np.cross(r1, r2)
    cross2 = np.einsum("psk,psk->ps", cross, cross)
    n1 = np.sqrt(np.einsum("psk,psk->ps", r1, r1))
    n2 = np.sqrt(np.einsum("psk,psk->ps", r2, r2))
    len2 = np.einsum("psk,psk->ps", r0, r0)
    bad = (cross2 <= (CUTOFF * len2) ** 2) | (n1 <= CUTOFF) | (n2 <= CUTOFF)
    with np.errstate(divide="ignore", invalid="ignore"):
        dot = np.einsum("psk,psk->ps", r0, r1 / n1[..., None] - r2 / n2[..., None])
        v = cross * (dot / (_FOUR_PI * cross2))[..., None]
    v[bad] = 0.0
    return v


def semi_infinite_velocity_3d(points: Array, a: Array, direction: Array) -> Array:
    """Velocity of unit semi-infinite vortices from ``a`` to infinity along the unit vector ``direction``.

    Parameters
    ----------
    points : ndarray (p, 3)
    a : ndarray (s, 3)
    direction : ndarray (3,)

    Returns
    -------
    ndarray (p, s, 3)
    """
    e = np.asarray(direction, float)
    r = np.asarray(points, float)[:, None, :] - np.asarray(a, float)[None, :, :]
    ex = np.cross(np.broadcast_to(e, r.shape), r)
    ex2 = np.einsum("psk,psk->ps", ex, ex)
    nr = np.sqrt(np.einsum("psk,psk->ps", r, r))
    bad = (ex2 <= (CUTOFF * np.maximum(nr, 1.0)) ** 2) | (nr <= CUTOFF)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = ex * ((1.0 + (r @ e) / nr) / (_FOUR_PI * ex2))[..., None]
    v[bad] = 0.0
    return v


def ring_normal_influence_3d(
    points: Array,
    normals: Array,
    rings: Array,
    semi_infinite: Array | None = None,
    mirror: bool = False,
    chunk: int = 64,
) -> Array:
    """Normal velocity at points (along their normals) induced by unit vortex rings in 3-D.

    Parameters
    ----------
    points, normals : ndarray (p, 3)
    rings : ndarray (r, 4, 3)
        Vertices P1..P4 (ring P1 -> P2 -> P3 -> P4 -> P1).
    semi_infinite : ndarray (r,) bool, optional
        Horseshoes: P1 -> P2, then legs from P2 and P1 to +x infinity (P3, P4 ignored).
    mirror : bool
        Add image rings in y = 0 with reversed circulation.

    Returns
    -------
    ndarray (p, r)
    """
    pts = np.asarray(points, float)
    nrm = np.asarray(normals, float)
    ex = np.array([1.0, 0.0, 0.0])

    def segment(sl: slice, a: Array, b: Array) -> Array:
        return np.einsum("psk,pk->ps", segment_velocity_3d(pts[sl], a, b), nrm[sl])

    def leg(sl: slice, a: Array) -> Array:
        return np.einsum("psk,pk->ps", semi_infinite_velocity_3d(pts[sl], a, ex), nrm[sl])

    return assemble_rings(pts.shape[0], rings, segment, leg, semi_infinite, mirror, chunk)


def unit_normals(dz_dx: Array, dz_dy: Array) -> Array:
    """Unit upward normals ``(-z_x, -z_y, 1) / sqrt(1 + z_x^2 + z_y^2)`` of a surface z(x, y), (p, 3)."""
    zx, zy = np.asarray(dz_dx, float), np.asarray(dz_dy, float)
    n = np.stack([-zx, -zy, np.ones_like(zx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


@dataclass(frozen=True)
class DeformedShape:
    """Heights and slopes of a static plate shape at the lattice's points (m and m/m).

    Attributes
    ----------
    z_plate_rings : ndarray (n_plate, 4)
        z at the plate ring vertices (vertices behind the trailing edge take the trailing-edge height).
    z_wake_rings : ndarray (n_wake, 4)
        z at the wake ring vertices (the trailing-edge height of their strip edge).
    z_colloc, dzdx_colloc, dzdy_colloc : ndarray (n_plate,)
    z_load, dzdx_load, dzdy_load : ndarray (n_plate,)
        At the load points (the influence at the load points is taken on the straight bound segment,
        at the mean height of its ends, see ``_bound_midpoint_z``).
    """

    z_plate_rings: Array
    z_wake_rings: Array
    z_colloc: Array
    dzdx_colloc: Array
    dzdy_colloc: Array
    z_load: Array
    dzdx_load: Array
    dzdy_load: Array


def _bound_midpoint_z(shape: DeformedShape) -> Array:
    """Height of the load points on their (straight) deformed bound segments, (n_plate,).

    The surface height at the load point differs from the mean of the segment's end heights by the
    curvature term; off the segment line its own line vortex would induce a spurious 1/distance velocity.
    """
    return 0.5 * (shape.z_plate_rings[:, 0] + shape.z_plate_rings[:, 1])


def deformed_vortex_system(
    lattice: VortexLattice, shape: DeformedShape, wake_relaxation: float
) -> tuple[DiscreteVortexSystem, Array]:
    """The discrete vortex system of the lattice lifted onto a static shape.

    The wake recursion, load matrices (force magnitudes) and nondimensionalisation are those of the flat
    lattice (:func:`tunnel_sim.aero.uvlm.build_vortex_system`); the influence matrices are the 3-D
    normal-velocity influences on the deformed surface.

    Parameters
    ----------
    lattice : VortexLattice
    shape : DeformedShape
    wake_relaxation : float

    Returns
    -------
    system : DiscreteVortexSystem
    bound_influence : ndarray (n_plate, n_state)
        Normal velocity (along the load-point normals) at the load points per unit G, for the
        leading-edge suction of :mod:`tunnel_sim.aero.polhamus`.
    """
    d = lattice.grid_step_m
    flat = build_vortex_system(lattice, wake_relaxation)

    def lift(xy: Array, z: Array) -> Array:
        return np.concatenate([np.asarray(xy, float) / d, (np.asarray(z, float) / d)[..., None]], axis=-1)

    coll = lift(lattice.collocation_m, shape.z_colloc)
    load = lift(lattice.load_points_m, _bound_midpoint_z(shape))
    n_coll = unit_normals(shape.dzdx_colloc, shape.dzdy_colloc)
    n_load = unit_normals(shape.dzdx_load, shape.dzdy_load)
    plate = lift(lattice.plate_rings_m, shape.z_plate_rings)
    wake = lift(lattice.wake_rings_m, shape.z_wake_rings)
    horse = np.zeros(lattice.n_wake, bool)
    horse[(lattice.n_wake_rows - 1) * lattice.n_strips :] = True
    k_pp = ring_normal_influence_3d(coll, n_coll, plate, mirror=lattice.mirror)
    k_pw = ring_normal_influence_3d(coll, n_coll, wake, semi_infinite=horse, mirror=lattice.mirror)
    b_pp = ring_normal_influence_3d(load, n_load, plate, mirror=lattice.mirror)
    b_pw = ring_normal_influence_3d(load, n_load, wake, semi_infinite=horse, mirror=lattice.mirror)
    k_inv = np.linalg.inv(k_pp)
    system = DiscreteVortexSystem(
        lattice=lattice,
        wake_relaxation=float(wake_relaxation),
        K_pp=k_pp,
        K_pw=k_pw,
        L1=flat.L1,
        L0=flat.L0,
        K_pp_inv=k_inv,
        K_pp_inv_K_pw=k_inv @ k_pw,
    )
    return system, np.hstack([b_pp, b_pw])


def deformed_steady_influence(lattice: VortexLattice, shape: DeformedShape, with_bound: bool = False) -> tuple[Array, Array | None]:
    """Steady (wake-settled) influence on the deformed surface: ``K_pp + K_pw E`` (n_plate, n_plate).

    With the wake settled every wake ring of a strip carries the trailing-edge ring's strength, so the
    strip's wake telescopes into one horseshoe (the first wake segment and two legs to +x infinity): 15
    horseshoes instead of 525 rings, the same matrix as the full wake's ``K_pp + K_pw E``.

    Returns
    -------
    k_steady : ndarray (n_plate, n_plate)
    bound_steady : ndarray (n_plate, n_plate) or None
        The same at the load points along their normals (``with_bound``).
    """
    d = lattice.grid_step_m
    ns = lattice.n_strips

    def lift(xy: Array, z: Array) -> Array:
        return np.concatenate([np.asarray(xy, float) / d, (np.asarray(z, float) / d)[..., None]], axis=-1)

    plate = lift(lattice.plate_rings_m, shape.z_plate_rings)
    first_wake = lift(lattice.wake_rings_m[:ns], shape.z_wake_rings[:ns])
    horse = np.ones(ns, bool)
    te = lattice.trailing_panel

    def influence(points: Array, normals: Array) -> Array:
        k = ring_normal_influence_3d(points, normals, plate, mirror=lattice.mirror)
        k_w = ring_normal_influence_3d(points, normals, first_wake, semi_infinite=horse, mirror=lattice.mirror)
        k[:, te] += k_w
        return k

    coll = lift(lattice.collocation_m, shape.z_colloc)
    k_s = influence(coll, unit_normals(shape.dzdx_colloc, shape.dzdy_colloc))
    b_s = None
    if with_bound:
        load = lift(lattice.load_points_m, _bound_midpoint_z(shape))
        b_s = influence(load, unit_normals(shape.dzdx_load, shape.dzdy_load))
    return k_s, b_s
