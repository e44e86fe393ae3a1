"""An independent steady vortex-lattice (horseshoe) solver, kept as a peer reference for the lift slope.

Classic Falkner/Katz-Plotkin horseshoe lattice on a *chord-fraction* grid (Ns spanwise strips, each cut in
Nc equal fractions of its local chord), both halves of the wing modelled explicitly (no image trick), its own
3D Biot-Savart (not :mod:`tunnel_sim.aero.kernel`). It shares no code and no lattice with the unsteady model,
so agreement of the two converged lift slopes checks the lattice and the kernel. Converged for the paper's
AR 4 delta: 3.3510 /rad (40 x 20 per half), 3.3511 (60 x 30).
"""

from __future__ import annotations

import numpy as np

__all__ = ["peer_lift_slope"]


def _segment_velocity(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3D velocity at points p (n,3) of unit segments a->b (m,3); returns (n, m, 3)."""
    r1 = p[:, None, :] - a[None, :, :]
    r2 = p[:, None, :] - b[None, :, :]
    r0 = b - a
    cr = np.cross(r1, r2)
    c2 = np.einsum("nmk,nmk->nm", cr, cr)
    n1 = np.linalg.norm(r1, axis=-1)
    n2 = np.linalg.norm(r2, axis=-1)
    dot = np.einsum("mk,nmk->nm", r0, r1 / n1[..., None] - r2 / n2[..., None])
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(c2 > 1e-20, dot / (4 * np.pi * c2), 0.0)
    return cr * f[..., None]


def peer_lift_slope(x_le, x_te, semi_span: float, n_span: int, n_chord: int, far: float = 1e4) -> float:
    """Lift-curve slope (per rad) of the full symmetric wing with planform edges x_le(y), x_te(y), |y| <= b.

    Horseshoes: bound segment on the panel quarter chord, legs to x = far (long finite legs).
    """
    yb = np.linspace(-semi_span, semi_span, 2 * n_span + 1)
    bound_a, bound_b, coll, area = [], [], [], []
    for y0, y1 in zip(yb[:-1], yb[1:]):
        ym = 0.5 * (y0 + y1)
        for i in range(n_chord):
            f0, f1 = i / n_chord, (i + 1) / n_chord
            def xat(y, f):
                return x_le(abs(y)) + f * (x_te(abs(y)) - x_le(abs(y)))
            fq = f0 + 0.25 * (f1 - f0)
            bound_a.append([xat(y0, fq), y0, 0.0])
            bound_b.append([xat(y1, fq), y1, 0.0])
            coll.append([xat(ym, f0 + 0.75 * (f1 - f0)), ym, 0.0])
            c0 = xat(y0, f1) - xat(y0, f0)
            c1 = xat(y1, f1) - xat(y1, f0)
            area.append(0.5 * (c0 + c1) * (y1 - y0))
    A = np.array(bound_a)
    B = np.array(bound_b)
    P = np.array(coll)
    farA = A.copy()
    farA[:, 0] = far
    farB = B.copy()
    farB[:, 0] = far
    w = (_segment_velocity(P, farA, A) + _segment_velocity(P, A, B) + _segment_velocity(P, B, farB))[..., 2]
    gam = np.linalg.solve(w, -np.ones(P.shape[0]))  # unit angle of attack, U = 1
    lift = np.sum(gam * (B[:, 1] - A[:, 1]))  # rho U Gamma dy with rho = U = 1
    return float(2.0 * lift / np.sum(area))
