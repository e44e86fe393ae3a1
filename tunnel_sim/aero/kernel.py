"""Biot-Savart influence of straight vortex segments on a planar lattice (z = 0), vectorised.

Only the normal (z) velocity at points of the plane z = 0 is needed by a planar vortex lattice: for a
segment A -> B of unit circulation and a point P in the plane,

    w(P) = (1 / 4 pi) * r0 . (r1/|r1| - r2/|r2|) / (r1 x r2)_z,   r0 = B - A, r1 = P - A, r2 = P - B,

(Katz & Plotkin 2001, Eq. 10.115 restricted to the plane). Right-hand rule: a segment along +y induces
w < 0 (downwash) at points downstream (x larger) of it. A semi-infinite segment from A along +x gives

    w(P) = (1 / 4 pi) * (1 + r1_x / |r1|) / r1_y.

Numerical safety: when P lies on the segment's line (inside or outside the segment) the exact value is
singular (inside) or zero (outside); both are set to zero below a relative cut-off, ``|r1 x r2| <
CUTOFF * |r0|^2`` (distance to the line below ``CUTOFF * |r0|``). With a reflection plane at y = 0 every
segment gets an image: the mirrored segment with its circulation reversed (so the flow through y = 0 is
zero, the tunnel floor).

Lengths may be in any unit; the velocity is per unit circulation per unit length (1/length).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["CUTOFF", "segment_w", "semi_infinite_w", "ring_w", "assemble_rings"]

CUTOFF = 1e-10
_FOUR_PI = 4.0 * np.pi


def segment_w(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Normal velocity at planar points induced by unit-strength straight segments in the plane.

    Parameters
    ----------
    points : ndarray (p, 2)
        Field points (x, y).
    a, b : ndarray (s, 2)
        Segment start and end points (x, y); circulation positive from a to b (right-hand rule).

    Returns
    -------
    ndarray (p, s)
        z velocity per unit circulation (1 / length unit).
    """
    p = np.asarray(points, float)[:, None, :]
    a = np.asarray(a, float)[None, :, :]
    b = np.asarray(b, float)[None, :, :]
    r0 = b - a
    r1 = p - a
    r2 = p - b
    cross = r1[..., 0] * r2[..., 1] - r1[..., 1] * r2[..., 0]
    n1 = np.sqrt(np.einsum("psk,psk->ps", r1, r1))
    n2 = np.sqrt(np.einsum("psk,psk->ps", r2, r2))
    len2 = np.einsum("psk,psk->ps", r0, r0)
    bad = (np.abs(cross) <= CUTOFF * len2) | (n1 <= CUTOFF) | (n2 <= CUTOFF)
    with np.errstate(divide="ignore", invalid="ignore"):
        dot = (r0[..., 0] * (r1[..., 0] / n1 - r2[..., 0] / n2) + r0[..., 1] * (r1[..., 1] / n1 - r2[..., 1] / n2))
        w = dot / (_FOUR_PI * cross)
    w[bad] = 0.0
    return w


def semi_infinite_w(points: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Normal velocity induced by unit semi-infinite segments from ``a`` to x = +inf (along +x).

    Parameters
    ----------
    points : ndarray (p, 2)
        Field points (x, y).
    a : ndarray (s, 2)
        Start points of the segments.

    Returns
    -------
    ndarray (p, s)
        z velocity per unit circulation (1 / length unit).
    """
    r1 = np.asarray(points, float)[:, None, :] - np.asarray(a, float)[None, :, :]
    n1 = np.sqrt(np.einsum("psk,psk->ps", r1, r1))
    bad = (np.abs(r1[..., 1]) <= CUTOFF * np.maximum(n1, 1.0)) | (n1 <= CUTOFF)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = (1.0 + r1[..., 0] / n1) / (_FOUR_PI * r1[..., 1])
    w[bad] = 0.0
    return w


def _mirror(pts: np.ndarray) -> np.ndarray:
    out = np.array(pts, float, copy=True)
    out[..., 1] *= -1.0
    return out


def ring_w(
    points: np.ndarray,
    rings: np.ndarray,
    semi_infinite: np.ndarray | None = None,
    mirror: bool = False,
    chunk: int = 256,
) -> np.ndarray:
    """Influence matrix of closed vortex rings (or horseshoes) on planar points.

    Parameters
    ----------
    points : ndarray (p, 2)
        Field points (collocation points).
    rings : ndarray (r, 4, 2)
        Ring vertices P1..P4; the ring is P1 -> P2 -> P3 -> P4 -> P1.
    semi_infinite : ndarray (r,) bool, optional
        Rings that are horseshoes: segment P1 -> P2, then legs P2 -> +inf and +inf -> P1 along x
        (P3, P4 ignored).
    mirror : bool
        Add the image rings in the plane y = 0 (reflection plane).
    chunk : int
        Points processed per block (memory bound: chunk x 4 r doubles per temporary).

    Returns
    -------
    ndarray (p, r)
        z velocity at each point per unit ring circulation (1 / length unit).
    """
    pts = np.asarray(points, float)
    return assemble_rings(pts.shape[0], rings, lambda sl, a, b: segment_w(pts[sl], a, b),
                          lambda sl, a: semi_infinite_w(pts[sl], a), semi_infinite, mirror, chunk)


def assemble_rings(
    n_points: int,
    rings: np.ndarray,
    segment: Callable[[slice, np.ndarray, np.ndarray], np.ndarray],
    leg: Callable[[slice, np.ndarray], np.ndarray],
    semi_infinite: np.ndarray | None = None,
    mirror: bool = False,
    chunk: int = 256,
) -> np.ndarray:
    """Influence of unit vortex rings (or horseshoes) from a segment kernel: the ring bookkeeping, once.

    Parameters
    ----------
    n_points : int
        Number of field points p.
    rings : ndarray (r, 4, d)
        Ring vertices P1..P4 (d = 2: planar; d = 3: in space).
    segment : callable(sl, a, b) -> ndarray (len(sl), m)
        The influence on the points ``sl`` of unit straight segments a -> b, ``a, b`` of shape (m, d).
    leg : callable(sl, a) -> ndarray (len(sl), m)
        The influence on the points ``sl`` of unit semi-infinite legs from ``a`` (m, d) to +x infinity.
    semi_infinite : ndarray (r,) bool, optional
        Rings that are horseshoes: segment P1 -> P2, then legs P2 -> +inf and +inf -> P1 along x
        (P3, P4 ignored).
    mirror : bool
        Add the image rings in the plane y = 0 with reversed circulation.
    chunk : int
        Points processed per block (memory bound: chunk x 4 r per temporary).

    Returns
    -------
    ndarray (p, r)
    """
    rings = np.asarray(rings, float)
    n_r = rings.shape[0]
    horse = np.zeros(n_r, bool) if semi_infinite is None else np.asarray(semi_infinite, bool)
    starts = np.concatenate([rings[:, k] for k in range(4)])
    ends = np.concatenate([rings[:, (k + 1) % 4] for k in range(4)])
    weight = np.ones(4 * n_r)
    # horseshoes: only the bound segment (k = 0) stays finite
    for k in (1, 2, 3):
        weight[k * n_r : (k + 1) * n_r][horse] = 0.0
    hs_idx = np.flatnonzero(horse)
    out = np.zeros((n_points, n_r))
    images = [(False, 1.0)] + ([(True, -1.0)] if mirror else [])
    for lo in range(0, n_points, chunk):
        sl = slice(lo, min(lo + chunk, n_points))
        acc = np.zeros((sl.stop - sl.start, n_r))
        for is_image, sign in images:
            s = _mirror(starts) if is_image else starts
            e = _mirror(ends) if is_image else ends
            w = segment(sl, s, e) * weight
            acc += sign * w.reshape(acc.shape[0], 4, n_r).sum(axis=1)
            if hs_idx.size:
                p1 = rings[hs_idx, 0]
                p2 = rings[hs_idx, 1]
                if is_image:
                    p1, p2 = _mirror(p1), _mirror(p2)
                # leg P2 -> +inf (strength +1), leg +inf -> P1 (strength -1 from P1 to +inf)
                acc[:, hs_idx] += sign * (leg(sl, p2) - leg(sl, p1))
        out[sl] = acc
    return out
