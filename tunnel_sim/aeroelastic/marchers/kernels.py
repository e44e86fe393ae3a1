"""The compiled (numba) kernels of the nonlinear time marcher.

:func:`march_kernel` marches the discrete aeroelastic system from its packed arguments
(:mod:`tunnel_sim.aeroelastic.model.march_arguments`), optionally with the vortex-lift force of
:mod:`tunnel_sim.aeroelastic.options.vortex_lift_kernel`; :mod:`tunnel_sim.aeroelastic.marchers.marching` prepares them.
Arrays in, arrays out.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from tunnel_sim.aeroelastic.model.march_arguments import MarchDrive, MarchHistory, MarchMatrices, NewtonSettings
from tunnel_sim.aeroelastic.options.vortex_lift_kernel import vortex_lift_eval
from tunnel_sim.arrays import Array

__all__ = ["march_kernel"]


@numba.njit(cache=True, fastmath=True)
def _cubic_h(gp: Array, pi: NDArray[np.int64], pj: NDArray[np.int64], q: Array, h: Array) -> None:
    """h[o, r] = sum_{s,t} G[o, r, s, t] q_s q_t, from the packed tensor (see :func:`pack_cubic`)."""
    m = pi.shape[0]
    prod = np.empty(m)
    for l in range(m):
        prod[l] = q[pi[l]] * q[pj[l]]
    for k in range(m):
        acc = 0.0
        row = gp[k]
        for l in range(m):
            acc += row[l] * prod[l]
        h[pi[k], pj[k]] = acc
        h[pj[k], pi[k]] = acc


@numba.njit(cache=True, fastmath=True)
def _matvec(a: Array, x: Array, out: Array) -> None:
    """out = a @ x for small dense matrices (no BLAS call overhead)."""
    for i in range(a.shape[0]):
        acc = 0.0
        for j in range(a.shape[1]):
            acc += a[i, j] * x[j]
        out[i] = acc


@numba.njit(cache=True, fastmath=True)
def _dense_rows_times(rows: NDArray[np.int64], dense: Array, x: Array, out: Array) -> None:
    """``out[rows[k]] = dense[k] @ x`` for every k, four rows at a time.

    The four rows share one pass over ``x``; each row's sum is accumulated in the same order as a single
    row's (the same bits, measured), but the 120 x 645 bound rows of the lattice stream from the cache
    once per four rows' worth of ``x`` loads: 11 -> 9.6 us a step.
    """
    nd = rows.shape[0]
    nx = x.shape[0]
    k = 0
    while k + 4 <= nd:
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        r0 = dense[k]
        r1 = dense[k + 1]
        r2 = dense[k + 2]
        r3 = dense[k + 3]
        for j in range(nx):
            xj = x[j]
            a0 += r0[j] * xj
            a1 += r1[j] * xj
            a2 += r2[j] * xj
            a3 += r3[j] * xj
        out[rows[k]] = a0
        out[rows[k + 1]] = a1
        out[rows[k + 2]] = a2
        out[rows[k + 3]] = a3
        k += 4
    while k < nd:
        acc = 0.0
        row = dense[k]
        for j in range(nx):
            acc += row[j] * x[j]
        out[rows[k]] = acc
        k += 1


@numba.njit(cache=True, fastmath=True)
def _propagate(
    dense_rows: NDArray[np.int64],
    dense: Array,
    sparse_rows: NDArray[np.int64],
    data: Array,
    indices: NDArray[np.int64],
    indptr: NDArray[np.int64],
    x: Array,
    out: Array,
) -> None:
    """out = A_d @ x with A_d split into dense rows and sparse rows (CSR).

    The vortex propagator has 120 dense rows (the bound circulation) and 525 rows of the wake shift
    with one or two entries each; a ROM's propagator is all dense.
    """
    # explicit loops, not a BLAS call: for these sizes they are as fast and a threaded BLAS would spin a
    # second core for nothing
    if x.shape[0] >= 64:
        _dense_rows_times(dense_rows, dense, x, out)
    else:  # a ROM's few short rows: the plain loop (a shared pass gains nothing there)
        for k in range(dense_rows.shape[0]):
            acc = 0.0
            row = dense[k]
            for j in range(x.shape[0]):
                acc += row[j] * x[j]
            out[dense_rows[k]] = acc
    for r in range(sparse_rows.shape[0]):
        acc = 0.0
        for k in range(indptr[r], indptr[r + 1]):
            acc += data[k] * x[indices[k]]
        out[sparse_rows[r]] = acc


@numba.njit(cache=True, fastmath=True)
def _input(b_rows: NDArray[np.int64], b1: Array, b0: Array, dq1: Array, dq0: Array, w1: Array, w0: Array,
           has_prev: bool, bw: Array, dw: Array) -> None:
    """Input terms of a step: ``bw[b_rows] = b1 w1 (+ b0 w0)``, ``dw = dq1 w1 (+ dq0 w0)``, in place.

    Used for a constant input (once per march) and in a march too long for its terms to be computed at once
    (:func:`tunnel_sim.aeroelastic.model.march_arguments.input_terms`), step by step. Only the driven rows of the
    aerodynamic state are computed (the others stay zero), without temporaries.
    """
    if not has_prev:  # the lattice: its 120 x 120 rows four at a time (the same sums, fewer passes)
        _dense_rows_times(b_rows, b1, w1, bw)
    for r in range(b_rows.shape[0] if has_prev else 0):
        acc = 0.0
        for j in range(w1.shape[0]):
            acc += b1[r, j] * w1[j]
        if has_prev:
            acc0 = 0.0
            for j in range(w0.shape[0]):
                acc0 += b0[r, j] * w0[j]
            acc += acc0
        bw[b_rows[r]] = acc
    for i in range(dw.shape[0]):
        acc = 0.0
        for j in range(w1.shape[0]):
            acc += dq1[i, j] * w1[j]
        if has_prev:
            acc0 = 0.0
            for j in range(w0.shape[0]):
                acc0 += dq0[i, j] * w0[j]
            acc += acc0
        dw[i] = acc


@numba.njit(cache=True)
def _take_input(b_rows: NDArray[np.int64], has_prev: bool, input_rows: Array, k: int, bw: Array, dw: Array) -> None:
    """Step ``k``'s input terms from the input rows of the whole march, in place (the layout of
    :func:`tunnel_sim.aeroelastic.model.march_arguments.input_terms`)."""
    nr = b_rows.shape[0]
    n = dw.shape[0]
    now = input_rows[k + 1]
    for r in range(nr):
        bw[b_rows[r]] = now[r]
    for i in range(n):
        dw[i] = now[nr + i]
    if has_prev:
        before = input_rows[k]
        for r in range(nr):
            bw[b_rows[r]] += before[nr + n + r]
        for i in range(n):
            dw[i] += before[2 * nr + n + i]


@numba.njit(cache=True)
def _step_input(b_rows: NDArray[np.int64], b1: Array, b0: Array, dq1: Array, dq0: Array, has_prev: bool,
                w_ext: Array, w_ext_prev: Array, constant: bool, input_rows: Array, k: int, bw: Array,
                dw: Array) -> None:
    """Step ``k``'s input terms, in place: from the input rows of the whole march when it has them
    (:func:`~tunnel_sim.aeroelastic.model.march_arguments.input_terms`), else from step k's wash rows here (a
    constant input: row 0 with the initial input, once; a long march: step by step, bounded memory).

    The arrays come one by one, as the kernel's other per-step helpers take them (not the named tuples).
    """
    if input_rows.shape[0]:
        _take_input(b_rows, has_prev, input_rows, k, bw, dw)
    elif constant or w_ext.shape[0] > k:
        w1 = w_ext[0] if constant else w_ext[k]
        w0 = w_ext_prev if k == 0 else w_ext[k - 1]
        _input(b_rows, b1, b0, dq1, dq0, w1, w0, has_prev, bw, dw)


@numba.njit(cache=True)
def _solve_small(a: Array, b: Array, work: Array, x: Array) -> bool:
    """Solve a x = b (n x n, n small) by Gaussian elimination with partial pivoting; False if singular."""
    n = b.shape[0]
    for i in range(n):
        for j in range(n):
            work[i, j] = a[i, j]
        x[i] = b[i]
    for k in range(n):
        p = k
        big = abs(work[k, k])
        for i in range(k + 1, n):
            if abs(work[i, k]) > big:
                big = abs(work[i, k])
                p = i
        if big == 0.0 or not np.isfinite(big):
            return False
        if p != k:
            for j in range(n):
                tmp = work[k, j]
                work[k, j] = work[p, j]
                work[p, j] = tmp
            tmp = x[k]
            x[k] = x[p]
            x[p] = tmp
        inv = 1.0 / work[k, k]
        for i in range(k + 1, n):
            f = work[i, k] * inv
            if f != 0.0:
                for j in range(k + 1, n):
                    work[i, j] -= f * work[k, j]
                x[i] -= f * x[k]
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for j in range(i + 1, n):
            acc -= work[i, j] * x[j]
        x[i] = acc / work[i, i]
    return True


# The step's helpers take plain arrays, read from the packed arguments once per march, and few of them: a
# field read from a named tuple, or an array handed to a helper inlined at the IR level, costs a reference
# count (two atomic operations) per step, and a helper that takes a dozen arrays costs a tenth of a ROM step.
# They are compiled without fast-math, as the loop they came from, so the march gives the same bits.


@numba.njit(cache=True)
def _join(q: Array, v: Array, qv: Array) -> None:
    """``qv = [q, v]``."""
    n = q.shape[0]
    for i in range(n):
        qv[i] = q[i]
        qv[n + i] = v[i]


@numba.njit(cache=True)
def _add_load(rhs: Array, cq_s: Array, dw: Array, f0: Array) -> None:
    """``rhs += cq s + dw - f0 / 2``: the aerodynamic and cubic terms of the step's right-hand side."""
    for i in range(rhs.shape[0]):
        rhs[i] += cq_s[i] + dw[i] - 0.5 * f0[i]


@numba.njit(cache=True)
def _predict(dt: float, q: Array, v: Array, v_prev: Array, q1: Array) -> None:
    """Newton's start: ``q + dt v + dt^2/2 a`` with a from the last velocity change (third-order error)."""
    for i in range(q.shape[0]):
        q1[i] = q[i] + dt * v[i] + 0.5 * dt * (v[i] - v_prev[i])


@numba.njit(cache=True)
def _residual_tangent(jac_lin: Array, h: Array, f1: Array, rhs: Array, res: Array, jac: Array) -> None:
    """Newton's residual and tangent from ``res = J q1``, ``f1 = f(q1)``, ``h = G : q1 q1``, in place:
    ``res += f1 / 2 - rhs``, ``jac = J + 3/2 h``."""
    n = res.shape[0]
    for i in range(n):
        res[i] += 0.5 * f1[i] - rhs[i]
        for j in range(n):
            jac[i, j] = jac_lin[i, j] + 1.5 * h[i, j]


@numba.njit(cache=True)
def _newton_update(q1: Array, dq: Array, tol: float) -> bool:
    """``q1 -= dq``; True when the update is below ``tol`` relative to the largest ``|q1|``."""
    scale = 0.0
    step = 0.0
    for i in range(q1.shape[0]):
        q1[i] -= dq[i]
        scale = max(scale, abs(q1[i]))
        step = max(step, abs(dq[i]))
    return step <= tol * (scale + 1e-30)


@numba.njit(cache=True)
def _converged_force(f1: Array, h_dq: Array, f0: Array) -> None:
    """f at the converged iterate, ``f0 = f1 - 3 h dq``: the last evaluation plus its tangent times the final
    update (exact to second order in an update already below the tolerance)."""
    for i in range(f0.shape[0]):
        f0[i] = f1[i] - 3.0 * h_dq[i]


@numba.njit(cache=True)
def _close_step(c2: float, q1: Array, q: Array, v: Array, v_prev: Array, qv1: Array) -> bool:
    """Close the trapezoidal step: ``v1 = c2 (q1 - q) - v``, ``qv1 = [q1, v1]``; then ``v_prev = v``,
    ``q, v = q1, v1``. False if the new state is not finite."""
    n = q.shape[0]
    finite = True
    for i in range(n):
        vi = c2 * (q1[i] - q[i]) - v[i]
        qv1[i] = q1[i]
        qv1[n + i] = vi
        if not (np.isfinite(q1[i]) and np.isfinite(vi)):
            finite = False
        v_prev[i] = v[i]
        q[i] = q1[i]
        v[i] = vi
    return finite


@numba.njit(cache=True)
def _add_aero_inputs(qv_rows: NDArray[np.int64], b_qv: Array, b0_qv: Array, has_prev: bool, qv0: Array, qv1: Array,
                     bw: Array, tmp_s: Array, s_new: Array) -> None:
    """The structure's and the input's terms of the aerodynamic update, in place:
    ``s_new += b_qv qv1 + bw (+ b0_qv qv0)``.

    ``b_qv``, ``b0_qv`` hold only the rows ``qv_rows`` the structure drives (the lattice's 120 bound rows of
    645); ``tmp_s`` is zero on the other rows (the caller zeroes it once), so they add ``0 + bw`` as before.
    """
    ns = s_new.shape[0]
    every_row = qv_rows.shape[0] == ns  # a ROM: the plain product
    if every_row:
        _matvec(b_qv, qv1, tmp_s)
    else:
        _rows_matvec(qv_rows, b_qv, qv1, tmp_s)
    for i in range(ns):
        s_new[i] += tmp_s[i] + bw[i]
    if has_prev:
        if every_row:
            _matvec(b0_qv, qv0, tmp_s)
        else:
            _rows_matvec(qv_rows, b0_qv, qv0, tmp_s)
        for i in range(ns):
            s_new[i] += tmp_s[i]


@numba.njit(cache=True, fastmath=True)
def _rows_matvec(rows: NDArray[np.int64], a: Array, x: Array, out: Array) -> None:
    """``out[rows[k]] = a[k] @ x`` (the other entries of ``out`` untouched)."""
    for k in range(rows.shape[0]):
        acc = 0.0
        for j in range(a.shape[1]):
            acc += a[k, j] * x[j]
        out[rows[k]] = acc


@numba.njit(cache=True)
def _copy(src: Array, dst: Array) -> None:
    """``dst = src`` element by element."""
    for i in range(dst.shape[0]):
        dst[i] = src[i]


@numba.njit(cache=True)
def _add_vortex_lift(fv1: Array, tv: Array, res: Array, jac: Array) -> None:
    """The vortex lift at the new time level in Newton's residual and tangent: ``res -= fv1 / 2``,
    ``jac -= tv / 2``."""
    n = res.shape[0]
    for i in range(n):
        res[i] -= 0.5 * fv1[i]
        for j in range(n):
            jac[i, j] -= 0.5 * tv[i, j]


@numba.njit(cache=True, nogil=True)  # the node computes turbulence pages on another thread meanwhile
def march_kernel(mats: MarchMatrices, newton: NewtonSettings, s: Array, q: Array, v: Array, drive: MarchDrive,
                 lev: tuple, out: MarchHistory) -> int:
    """March ``n_steps = out.q.shape[0]`` steps from ``(s, q, v)`` (not modified), filling ``out``.

    ``lev`` is the vortex-lift tuple (:func:`tunnel_sim.aeroelastic.options.vortex_lift_kernel.pack_vortex_lift`;
    :func:`~tunnel_sim.aeroelastic.options.vortex_lift_kernel.no_vortex_lift` for none): when it is not empty its
    force enters at mid-step like the cubic one, ``-1/2 (Q_v(q^t, w^t) + Q_v(q^{t+1}, w^{t+1}))``, with its
    exact tangent in Newton's.

    Returns the number of steps done (< n_steps if Newton failed or the state went non-finite); ``out.s``
    is the aerodynamic state after them.
    """
    prop, cq, dq1, dq0, b_rows, b1, b0, qv_rows, b_qv, b0_qv, has_prev, jac_lin, mqv, cubic, dt, _ = mats
    a_dense_rows, a_dense, a_sparse_rows, a_data, a_indices, a_indptr = prop
    gp, pair_i, pair_j = cubic
    nonlinear, tol, max_iter = newton
    w_ext, w_ext_prev, constant, input_rows = drive
    q_out, v_out, it_out, s_out = out
    n_steps = q_out.shape[0]
    n = q.shape[0]
    ns = s.shape[0]
    c2 = 2.0 / dt
    h = np.zeros((n, n))
    jac = np.empty((n, n))
    work = np.empty((n, n))
    f0 = np.zeros(n)
    f1 = np.zeros(n)
    res = np.empty(n)
    dq = np.empty(n)
    rhs = np.empty(n)
    tmp_n = np.empty(n)
    qv0 = np.empty(2 * n)
    qv1 = np.empty(2 * n)
    s_new = np.empty(ns)
    tmp_s = np.zeros(ns)  # the rows the structure does not drive stay zero (_add_aero_inputs)
    q1 = np.empty(n)
    mode_rows = np.arange(n)
    wide_cq = ns >= 64
    lev_on = lev[0].shape[0] > 0
    fv0 = np.zeros(n)
    fv1 = np.zeros(n)
    tv = np.zeros((n, n))
    q = q.copy()
    v = v.copy()
    s = s.copy()
    v_prev = v.copy()
    if nonlinear:
        _cubic_h(gp, pair_i, pair_j, q, h)
        _matvec(h, q, f0)
    bw = np.zeros(ns)
    dw = np.empty(n)
    _step_input(b_rows, b1, b0, dq1, dq0, has_prev, w_ext, w_ext_prev, constant, input_rows, 0, bw, dw)
    if lev_on:
        vortex_lift_eval(lev, q, 0, fv0, tv, False)
    iterate = nonlinear or lev_on
    done = n_steps
    for k in range(n_steps):
        row_end = 1 if constant else k + 1  # the vortex lift's wash row at the step's end (row 0: the start)
        if not constant and k > 0:
            _step_input(b_rows, b1, b0, dq1, dq0, has_prev, w_ext, w_ext_prev, constant, input_rows, k, bw, dw)
        # the structure's equation: J q1 + f(q1)/2 = [mq, mv] [q, v] + cq s + dw - f(q)/2
        _join(q, v, qv0)
        _matvec(mqv, qv0, rhs)
        if wide_cq:
            _dense_rows_times(mode_rows, cq, s, tmp_n)  # cq s, four modes at a time
        else:
            _matvec(cq, s, tmp_n)
        _add_load(rhs, tmp_n, dw, f0)
        if lev_on:
            for i in range(n):
                rhs[i] += 0.5 * fv0[i]
        iters = 0
        if iterate:  # Newton with the exact tangent
            _predict(dt, q, v, v_prev, q1)
            iters = -1
            for it in range(max_iter):
                if nonlinear:
                    _cubic_h(gp, pair_i, pair_j, q1, h)
                    _matvec(h, q1, f1)
                _matvec(jac_lin, q1, res)
                _residual_tangent(jac_lin, h, f1, rhs, res, jac)
                if lev_on:
                    vortex_lift_eval(lev, q1, row_end, fv1, tv, True)
                    _add_vortex_lift(fv1, tv, res, jac)
                if not _solve_small(jac, res, work, dq):
                    break
                if _newton_update(q1, dq, tol):
                    iters = it + 1
                    break
            if iters > 0 and nonlinear:
                _matvec(h, dq, tmp_n)
                _converged_force(f1, tmp_n, f0)
            if iters > 0 and lev_on:
                vortex_lift_eval(lev, q1, row_end, fv0, tv, False)
        elif not _solve_small(jac_lin, rhs, work, q1):
            iters = -1
        if iters < 0:
            done = k
            break
        finite = _close_step(c2, q1, q, v, v_prev, qv1)
        # the aerodynamic update: s = A_d s + [b_eq, b_ev] qv1 + bw (+ [b0_eq, b0_ev] qv0)
        _propagate(a_dense_rows, a_dense, a_sparse_rows, a_data, a_indices, a_indptr, s, s_new)
        _add_aero_inputs(qv_rows, b_qv, b0_qv, has_prev, qv0, qv1, bw, tmp_s, s_new)
        _copy(s_new, s)
        if not finite:
            done = k
            break
        q_out[k] = q
        v_out[k] = v
        it_out[k] = iters
    s_out[:] = s
    return done
