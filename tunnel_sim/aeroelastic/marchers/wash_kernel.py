"""The compiled external wash of a march: the incidence and a gust's rows in one pass.

One concept: :func:`wash_rows`, the normal velocity over U at the collocation points for every step of a
chunk, ``w = -alpha0 (1 + 2 u_g / U) - w_g / U`` (:meth:`tunnel_sim.aeroelastic.marchers.stepper.AeroelasticStepper.external_input`),
written element by element with the same IEEE operations in the same order as the array expression it
replaces, so the march sees the same bits, without the chunk-sized temporaries. Arrays in, arrays out.
"""

from __future__ import annotations

import numba

from tunnel_sim.arrays import Array

__all__ = ["wash_rows"]


@numba.njit(cache=True)
def wash_rows(alpha0_rad: float, speed_mps: float, gust_w_mps: Array, gust_u_mps: Array, out: Array) -> None:
    """Fill ``out`` (n_steps, p) with ``-alpha0 (1 + 2 u_g / U) - w_g / U``.

    Parameters
    ----------
    alpha0_rad : float
        Root angle of attack, rad.
    speed_mps : float
        The system's speed U, m/s (> 0).
    gust_w_mps, gust_u_mps : ndarray, shape (n_steps, c)
        Upward and streamwise gust, m/s, with ``c = p`` (one value per point), ``c = 1`` (the same for all
        points) or ``c = 0`` (the component is off).
    out : ndarray, shape (n_steps, p)
        The wash rows, over U (written).
    """
    n, p = out.shape
    base = -alpha0_rad
    cu = gust_u_mps.shape[1]
    cw = gust_w_mps.shape[1]
    for i in range(n):
        for j in range(p):
            w = base
            if cu:
                g = gust_u_mps[i, 0] if cu == 1 else gust_u_mps[i, j]
                w = w * (1.0 + 2.0 * g / speed_mps)
            if cw:
                g = gust_w_mps[i, 0] if cw == 1 else gust_w_mps[i, j]
                w = w - g / speed_mps
            out[i, j] = w
