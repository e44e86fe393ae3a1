"""Covariance-driven stochastic subspace identification (SSI-cov), Peeters & De Roeck (MSSP 1999).

One concept: output covariances -> block Hankel matrix -> observability matrix -> discrete poles and mode shapes,
for a range of model orders from one SVD. With ``y_t`` (c channels) the output of a linear system driven by
white noise, the lag covariances ``R_k = E[y_{t+k} y_t^T]`` factor as ``C A^(k-1) G``; the block Hankel matrix
``H[p, q] = R_(p+q+1)`` (p, q = 0 .. i-1) is the observability matrix times the controllability matrix, so its
leading left singular vectors give ``O = U_n S_n^(1/2)``, ``C = O[:c]`` and ``A = pinv(O_up) O_down``. Each
eigenvalue ``mu`` of ``A`` is a discrete pole; ``lambda = ln(mu) fs`` is the continuous one, with frequency
``|lambda| / 2 pi`` and damping ratio ``-Re(lambda) / |lambda|`` (negative for a growing mode: nothing here
discards those). The mode shape at the channels is ``C psi``.

The lag covariances are also given per block of the record (:func:`block_lag_covariances`): their mean is the
whole record's estimate, and resampling the blocks is the block bootstrap :mod:`analysis.prediction.uncertainty`
uses for the standard deviations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.inputs.recording import AnalysisInputError

__all__ = ["Poles", "block_lag_covariances", "block_hankel", "hankel_basis", "poles_at_order", "mac"]


@dataclass(frozen=True)
class Poles:
    """The physical poles of one model order (upper half plane only, one per conjugate pair).

    Attributes
    ----------
    order : int
        Model order n (state dimension).
    lam : ndarray, complex, shape (m,)
        Continuous poles, 1/s, ``Im > 0``, sorted by frequency.
    frequency_hz, damping_ratio : ndarray, shape (m,)
        ``|lambda| / 2 pi`` (Hz) and ``-Re(lambda) / |lambda|`` (negative: growing).
    shapes : ndarray, complex, shape (c, m)
        Mode shapes at the channels, unit norm per column.
    """

    order: int
    lam: np.ndarray
    frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    shapes: np.ndarray


def block_lag_covariances(y: np.ndarray, max_lag: int, n_blocks: int) -> np.ndarray:
    """Lag covariances of the record, per block of samples.

    Parameters
    ----------
    y : ndarray, shape (n, c)
        Zero-mean outputs.
    max_lag : int
        Largest lag k, samples.
    n_blocks : int
        Number of contiguous blocks the start times t are split into (the products ``y_(t+k) y_t^T`` may reach
        into the next block, so the blocks' mean is exactly the whole record's estimate).

    Returns
    -------
    ndarray, shape (n_blocks, max_lag + 1, c, c)
        ``R_b[k] = mean over t in block b of y_(t+k) y_t^T``, with t < n - max_lag.
    """
    y = np.asarray(y, dtype=float)
    n, c = y.shape
    m = n - max_lag
    if m < 4 * n_blocks or m < 2 * max_lag:
        raise AnalysisInputError(f"record too short for SSI-cov: {n} samples for lags up to {max_lag} in "
                                 f"{n_blocks} blocks")
    edges = np.linspace(0, m, n_blocks + 1).astype(int)
    counts = np.diff(edges).astype(float)
    out = np.empty((n_blocks, max_lag + 1, c, c))
    base = y[:m]
    for k in range(max_lag + 1):
        prod = y[k:k + m, :, None] * base[:, None, :]
        out[:, k] = np.add.reduceat(prod, edges[:-1], axis=0) / counts[:, None, None]
    return out


def block_hankel(lag_cov: np.ndarray, block_rows: int) -> np.ndarray:
    """Block Hankel matrix ``H[p, q] = R_(p+q+1)`` of the lag covariances.

    Parameters
    ----------
    lag_cov : ndarray, shape (L + 1, c, c)
        ``R_0 .. R_L`` with ``L >= 2 block_rows - 1``.
    block_rows : int
        i.

    Returns
    -------
    ndarray, shape (i c, i c)
    """
    i = block_rows
    c = lag_cov.shape[1]
    if lag_cov.shape[0] < 2 * i:
        raise ValueError(f"need lags up to {2 * i - 1}, have {lag_cov.shape[0] - 1}")
    h = np.empty((i * c, i * c))
    for p in range(i):
        for q in range(i):
            h[p * c:(p + 1) * c, q * c:(q + 1) * c] = lag_cov[p + q + 1]
    return h


def hankel_basis(hankel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left singular vectors and singular values of the Hankel matrix (one SVD serves every order)."""
    u, s, _ = np.linalg.svd(hankel)
    return u, s


def poles_at_order(u: np.ndarray, s: np.ndarray, order: int, n_channels: int, sample_rate_hz: float,
                   max_frequency_hz: float | None = None) -> Poles:
    """The poles and mode shapes of the model of order ``order`` from the Hankel's SVD.

    Real poles (no oscillation) and poles above ``max_frequency_hz`` (default 0.99 of Nyquist) are left out.
    """
    c = n_channels
    obs = u[:, :order] * np.sqrt(s[:order])[None, :]
    a, *_ = np.linalg.lstsq(obs[:-c], obs[c:], rcond=None)
    mu, psi = np.linalg.eig(a)
    with np.errstate(all="ignore"):
        lam = np.log(mu.astype(complex)) * sample_rate_hz
    f_hz = np.abs(lam) / (2.0 * np.pi)
    fmax = 0.99 * 0.5 * sample_rate_hz if max_frequency_hz is None else max_frequency_hz
    keep = np.isfinite(lam) & (lam.imag > 1e-9 * np.abs(lam)) & (f_hz > 0.0) & (f_hz < fmax)
    lam = lam[keep]
    shapes = obs[:c] @ psi[:, keep]
    norm = np.linalg.norm(shapes, axis=0)
    shapes = shapes / np.where(norm > 0, norm, 1.0)[None, :]
    order_idx = np.argsort(np.abs(lam))
    lam = lam[order_idx]
    shapes = shapes[:, order_idx]
    mag = np.abs(lam)
    return Poles(order, lam, mag / (2.0 * np.pi), -lam.real / mag, shapes)


def mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion between the columns of ``a`` (c, m) and ``b`` (c, k): shape (m, k), in [0, 1]."""
    num = np.abs(a.conj().T @ b) ** 2
    den = np.real(np.sum(a.conj() * a, axis=0))[:, None] * np.real(np.sum(b.conj() * b, axis=0))[None, :]
    return num / np.where(den > 0, den, 1.0)
