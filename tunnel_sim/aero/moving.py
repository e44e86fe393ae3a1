"""Compiled 3-D normal-velocity influence of vortex rings, for a lattice that moves every step.

The same Biot-Savart law as :func:`tunnel_sim.aero.deformed.ring_normal_influence_3d` (finite segments,
horseshoe legs to +x infinity, images in y = 0 with reversed circulation, the same cut-off), in one numba
loop without temporaries: the geometrically nonlinear march rebuilds the plate and wake influence of the
whole lattice at every time step, so this is its cost (about 0.3 M segment evaluations a step for the
paper's 120 + 525 rings).
"""

from __future__ import annotations

import numba
import numpy as np

from tunnel_sim.aero.kernel import CUTOFF
from tunnel_sim.arrays import Array

__all__ = ["ring_normal_influence_compiled"]

_INV_FOUR_PI = 1.0 / (4.0 * np.pi)


@numba.njit(cache=True, fastmath=False)
def _segment_dot(px, py, pz, nx, ny, nz, ax, ay, az, bx, by, bz):  # pragma: no cover - compiled
    r0x, r0y, r0z = bx - ax, by - ay, bz - az
    r1x, r1y, r1z = px - ax, py - ay, pz - az
    r2x, r2y, r2z = px - bx, py - by, pz - bz
    cx = r1y * r2z - r1z * r2y
    cy = r1z * r2x - r1x * r2z
    cz = r1x * r2y - r1y * r2x
    c2 = cx * cx + cy * cy + cz * cz
    n1 = np.sqrt(r1x * r1x + r1y * r1y + r1z * r1z)
    n2 = np.sqrt(r2x * r2x + r2y * r2y + r2z * r2z)
    len2 = r0x * r0x + r0y * r0y + r0z * r0z
    if c2 <= (CUTOFF * len2) ** 2 or n1 <= CUTOFF or n2 <= CUTOFF:
        return 0.0
    dot = r0x * (r1x / n1 - r2x / n2) + r0y * (r1y / n1 - r2y / n2) + r0z * (r1z / n1 - r2z / n2)
    return (cx * nx + cy * ny + cz * nz) * dot * _INV_FOUR_PI / c2


@numba.njit(cache=True, fastmath=False)
def _semi_inf_dot(px, py, pz, nx, ny, nz, ax, ay, az):  # pragma: no cover - compiled
    # from a along +x to infinity: e x r = (0, -rz, ry)
    rx, ry, rz = px - ax, py - ay, pz - az
    ex2 = ry * ry + rz * rz
    nr = np.sqrt(rx * rx + ex2)
    scale = max(nr, 1.0)
    if ex2 <= (CUTOFF * scale) ** 2 or nr <= CUTOFF:
        return 0.0
    return (-rz * ny + ry * nz) * (1.0 + rx / nr) * _INV_FOUR_PI / ex2


@numba.njit(cache=True)
def _influence(points, normals, verts, horse, mirror, out):  # pragma: no cover - compiled
    n_p = points.shape[0]
    n_r = verts.shape[0]
    n_img = 2 if mirror else 1
    for i in range(n_p):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        for j in range(n_r):
            acc = 0.0
            for img in range(n_img):
                sy = 1.0 if img == 0 else -1.0
                sign = 1.0 if img == 0 else -1.0
                if horse[j]:
                    acc += sign * _segment_dot(px, py, pz, nx, ny, nz, verts[j, 0, 0], sy * verts[j, 0, 1], verts[j, 0, 2],
                                               verts[j, 1, 0], sy * verts[j, 1, 1], verts[j, 1, 2])
                    acc += sign * (_semi_inf_dot(px, py, pz, nx, ny, nz, verts[j, 1, 0], sy * verts[j, 1, 1], verts[j, 1, 2])
                                   - _semi_inf_dot(px, py, pz, nx, ny, nz, verts[j, 0, 0], sy * verts[j, 0, 1], verts[j, 0, 2]))
                else:
                    for k in range(4):
                        k2 = (k + 1) % 4
                        acc += sign * _segment_dot(px, py, pz, nx, ny, nz, verts[j, k, 0], sy * verts[j, k, 1], verts[j, k, 2],
                                                   verts[j, k2, 0], sy * verts[j, k2, 1], verts[j, k2, 2])
            out[i, j] = acc


def ring_normal_influence_compiled(points: Array, normals: Array, rings: Array, semi_infinite: Array | None = None,
                                   mirror: bool = False) -> Array:
    """Normal velocity at points along their normals per unit ring strength, (p, r).

    Parameters
    ----------
    points, normals : ndarray (p, 3)
    rings : ndarray (r, 4, 3)
    semi_infinite : ndarray (r,) bool, optional
        Horseshoes (P1 -> P2 and legs to +x infinity).
    mirror : bool
        Images in y = 0 with reversed circulation.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    nrm = np.ascontiguousarray(normals, dtype=np.float64)
    rg = np.ascontiguousarray(rings, dtype=np.float64)
    horse = np.zeros(rg.shape[0], np.bool_) if semi_infinite is None else np.ascontiguousarray(semi_infinite, dtype=np.bool_)
    out = np.empty((pts.shape[0], rg.shape[0]))
    _influence(pts, nrm, rg, horse, bool(mirror), out)
    return out
