"""The packed arguments of the compiled marcher: named tuples numba takes as they are (no numba here).

:class:`MarchMatrices` holds the constant arrays of one discrete system (built once per
:class:`tunnel_sim.aeroelastic.model.system.AeroelasticSystem`, cached there), with :class:`SplitPropagator`
(``A_d``) and :class:`PackedCubic` (the cubic tensor, from :func:`pack_cubic`) inside it;
:class:`NewtonSettings`, :class:`MarchDrive` (the external input) and :class:`MarchHistory` (the outputs,
filled in place) are the per-call arguments of :func:`tunnel_sim.aeroelastic.marchers.kernels.march_kernel`. Kept apart
from the kernels so that building a system (e.g. for a flutter search) does not load numba.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from tunnel_sim.arrays import Array

__all__ = [
    "PackedCubic",
    "pack_cubic",
    "SplitPropagator",
    "MarchMatrices",
    "NewtonSettings",
    "MarchDrive",
    "input_terms",
    "INPUT_TERMS_MAX_STEPS",
    "MarchHistory",
]


class PackedCubic(NamedTuple):
    """A fully symmetric cubic tensor packed for the marcher (see :func:`pack_cubic`).

    Attributes
    ----------
    gp : ndarray, shape (m, m)
        ``Gp[k, l] = G[i_k, j_k, s_l, t_l] (2 - delta_{s_l t_l})``, m = n(n+1)/2.
    pair_i, pair_j : ndarray of int, shape (m,)
        The index pairs ``i <= j``.
    """

    gp: Array
    pair_i: NDArray[np.int64]
    pair_j: NDArray[np.int64]


def pack_cubic(cubic: Array) -> PackedCubic:
    """Packed form of a fully symmetric cubic tensor for the marcher.

    ``H[o, r] = sum_{s,t} G[o, r, s, t] q_s q_t`` is symmetric in (o, r), and the sum over (s, t) is over a
    symmetric product, so with the n(n+1)/2 index pairs ``k = (i <= j)``,
    ``H_k = sum_l Gp[k, l] q_{s_l} q_{t_l}`` with ``Gp[k, l] = G[i_k, j_k, s_l, t_l] (2 - delta_{s_l t_l})``:
    a (m, m) matrix-vector product, m = n(n+1)/2 (55 for 10 modes), instead of n^4 multiplications.

    Parameters
    ----------
    cubic : ndarray, shape (n, n, n, n)

    Returns
    -------
    PackedCubic
        ``(gp, pair_i, pair_j)``, shapes (m, m), (m,), (m,).
    """
    n = cubic.shape[0]
    iu, ju = np.triu_indices(n)
    mult = np.where(iu == ju, 1.0, 2.0)
    gp = cubic[iu, ju][:, iu, ju] * mult[None, :]
    return PackedCubic(np.ascontiguousarray(gp), iu.astype(np.int64), ju.astype(np.int64))


class SplitPropagator(NamedTuple):
    """A square matrix as dense rows (for a BLAS product) plus sparse rows in CSR form.

    Attributes
    ----------
    dense_rows : ndarray of int, shape (k,)
    dense : ndarray, shape (k, ns)
    sparse_rows : ndarray of int, shape (ns - k,)
    data, indices, indptr : CSR arrays of the sparse rows (int64 indices)
    """

    dense_rows: NDArray[np.int64]
    dense: Array
    sparse_rows: NDArray[np.int64]
    data: Array
    indices: NDArray[np.int64]
    indptr: NDArray[np.int64]

    @classmethod
    def from_matrix(cls, a: Array, dense_fraction: float = 0.1) -> "SplitPropagator":
        """Rows with more than ``dense_fraction`` of their entries non-zero are stored dense."""
        a = np.asarray(a, dtype=np.float64)
        nnz = np.count_nonzero(a, axis=1)
        is_dense = nnz > dense_fraction * a.shape[1]
        dense_rows = np.flatnonzero(is_dense).astype(np.int64)
        sparse_rows = np.flatnonzero(~is_dense).astype(np.int64)
        csr = sparse.csr_matrix(a[sparse_rows])
        csr.eliminate_zeros()
        return cls(
            dense_rows,
            np.ascontiguousarray(a[dense_rows]),
            sparse_rows,
            np.ascontiguousarray(csr.data, dtype=np.float64),
            csr.indices.astype(np.int64),
            csr.indptr.astype(np.int64),
        )


class MarchMatrices(NamedTuple):
    """The constant arrays of one discrete aeroelastic system, packed for :func:`march_kernel`.

    The per-step equation is ``J q1 + f(q1)/2 = [mq, mv] [q0, v0] + cq s0 + dq1 w1 + dq0 w0 - f(q0)/2``
    and the aerodynamic update ``s1 = A_d s0 + [b_eq, b_ev] [q1, v1] + [b0_eq, b0_ev] [q0, v0] + B1 w1 + B0 w0``
    (see :class:`tunnel_sim.aeroelastic.model.system.AeroelasticSystem`). All arrays are C-contiguous float64 or int64.

    Attributes
    ----------
    propagator : SplitPropagator
        ``A_d``, (ns, ns).
    cq : ndarray, shape (n, ns)
    dq1, dq0 : ndarray, shape (n, np)
    b_rows : ndarray of int, shape (r,)
        The aerodynamic states the input drives (rows of B1, B0 with a non-zero entry).
    b1, b0 : ndarray, shape (r, np)
        Those rows of the aerodynamic input matrices.
    qv_rows : ndarray of int, shape (r2,)
        The aerodynamic states the structure's motion drives (rows of ``[b_eq, b_ev]`` or
        ``[b0_eq, b0_ev]`` with a non-zero entry: the lattice's bound circulation, 120 of 645).
    b_qv, b0_qv : ndarray, shape (r2, 2n)
        Those rows of ``[b_eq, b_ev]`` and ``[b0_eq, b0_ev]``, acting on ``[q, v]``.
    has_prev : bool
        The aerodynamics depends on ``w^t`` too (the ``b0``, ``dq0`` and ``b0_qv`` terms are used).
    jac_lin : ndarray, shape (n, n)
        Linear part J of the per-step Jacobian.
    mqv : ndarray, shape (n, 2n)
        ``[mq, mv]``.
    cubic : PackedCubic
        The cubic tensor (zeros for a linear structure).
    dt : float
        Time step, s.
    input_t : ndarray, shape (np, c)
        The input matrices side by side, transposed, for :func:`input_terms`: ``[b1.T | dq1.T]`` (c = r + n),
        and ``[b1.T | dq1.T | b0.T | dq0.T]`` (c = 2 (r + n)) with ``has_prev``.
    """

    propagator: SplitPropagator
    cq: Array
    dq1: Array
    dq0: Array
    b_rows: NDArray[np.int64]
    b1: Array
    b0: Array
    qv_rows: NDArray[np.int64]
    b_qv: Array
    b0_qv: Array
    has_prev: bool
    jac_lin: Array
    mqv: Array
    cubic: PackedCubic
    dt: float
    input_t: Array


class NewtonSettings(NamedTuple):
    """How a march solves its steps: with the cubic force by Newton (``nonlinear``), else one linear solve.

    Attributes
    ----------
    nonlinear : bool
    tol : float
        Newton stops when its update is below ``tol`` relative to q.
    max_iter : int
        Newton iterations allowed per step.
    """

    nonlinear: bool
    tol: float
    max_iter: int


class MarchDrive(NamedTuple):
    """The external input of a march (normal velocity over U at the collocation points).

    Attributes
    ----------
    w_ext : ndarray, shape (1, np) or (n_steps, np)
        Constant, or one row per step (the value at the step's end).
    w_ext_prev : ndarray, shape (np,)
        The input at the initial time.
    constant : bool
        ``w_ext`` has one row, used at every step.
    input_rows : ndarray, shape (n_steps + 1, c), or (0, c)
        The input matrices applied to the initial input (row 0) and to each step's (row k + 1),
        :func:`input_terms`; no rows: the kernel computes the terms from ``w_ext`` itself (a constant
        input once, a march longer than :data:`INPUT_TERMS_MAX_STEPS` step by step).
    """

    w_ext: Array
    w_ext_prev: Array
    constant: bool
    input_rows: Array


#: Longest march (steps) whose input terms are computed at once (:func:`input_terms`): the node's chunks
#: (at most 4096 steps) are; a longer march computes them step by step, so its memory stays that of its wash.
INPUT_TERMS_MAX_STEPS = 4096


def input_terms(mats: MarchMatrices, w_ext: Array, w_ext_prev: Array) -> Array:
    """The input matrices applied to every step's input of a march at once: one matrix product.

    Parameters
    ----------
    mats : MarchMatrices
        The system's packed arrays (``input_t``: ``[b1.T | dq1.T (| b0.T | dq0.T)]``).
    w_ext : ndarray, shape (n_steps, np)
        The external normal velocity over U at the collocation points, one row per step (its end).
    w_ext_prev : ndarray, shape (np,)
        The input at the initial time (the ``w^t`` of step 0).

    Returns
    -------
    ndarray, shape (n_steps + 1, c)
        Row 0: ``w_ext_prev @ input_t`` (zeros without ``has_prev``: not read); row k + 1: ``w_ext[k] @ input_t``.
        Step k's terms are then
        ``B1 w_k + B0 w_{k-1}`` = columns ``[0, r)`` of row k + 1 plus columns ``[r + n, 2 r + n)`` of row k,
        and ``dq1 w_k + dq0 w_{k-1}`` = columns ``[r, r + n)`` of row k + 1 plus ``[2 r + n, 2 (r + n))`` of
        row k (the ``w_{k-1}`` parts only with ``has_prev``).

    Notes
    -----
    The input does not depend on the state, so the terms of a whole march (the node's 100 ms block: 205 steps) are
    known before it starts. One product over all the steps lets BLAS reuse each matrix row across steps, where the
    step loop read all of ``B1`` (the lattice's 120 x 120) once per step. Measured per block of 205 steps (one BLAS
    thread, as ``tunnel-sim`` runs): the full lattice's kernel 3.0-3.1 -> 2.6-2.7 ms plus this product (0.13 ms);
    the ROM's 0.65-0.71 -> 0.51-0.59 ms plus it (0.03 ms). The sums are the same ones in another order, so the march
    agrees with the step loop's terms to rounding, not bit for bit; a given input still gives the same bits every
    time. The rows take ``c / np`` of the wash's own memory again (1.08 on the lattice, 0.28 on the ROM): the march
    uses them up to :data:`INPUT_TERMS_MAX_STEPS` steps.
    """
    w1 = np.ascontiguousarray(w_ext, dtype=np.float64)
    rows = np.empty((w1.shape[0] + 1, mats.input_t.shape[1]))
    np.matmul(w1, mats.input_t, out=rows[1:])
    if mats.has_prev:  # only the w^t part of step 0 reads row 0
        rows[0] = np.asarray(w_ext_prev, dtype=np.float64) @ mats.input_t
    else:
        rows[0] = 0.0
    return rows


class MarchHistory(NamedTuple):
    """The outputs of a march, filled in place by :func:`march_kernel` (its length is ``q.shape[0]``).

    Attributes
    ----------
    q, v : ndarray, shape (n_steps, n)
        Modal coordinates and velocities at the end of each step.
    iterations : ndarray of int, shape (n_steps,)
        Newton iterations of each step (0 for a linear step).
    s : ndarray, shape (ns,)
        The aerodynamic state after the last step done.
    """

    q: Array
    v: Array
    iterations: NDArray[np.int64]
    s: Array
