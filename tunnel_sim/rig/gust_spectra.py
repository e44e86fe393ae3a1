"""Free-stream turbulence: the gust spectra, their correlation functions and the generating kernels.

Spectra (one-sided, in spatial frequency ``kappa`` in cycles/m, integrating to sigma^2 over [0, inf)), with
``Omega = 2 pi kappa`` and ``b = Gamma(1/3) / (sqrt(pi) Gamma(5/6)) = 1.3390``:

- Dryden:      ``Phi_u = 2 pi sigma^2 (2L/pi) / (1 + (L Omega)^2)``,
               ``Phi_w = 2 pi sigma^2 (L/pi) (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2``;
- von Karman:  ``Phi_u = 2 pi sigma^2 (2L/pi) / (1 + (b L Omega)^2)^(5/6)``,
               ``Phi_w = 2 pi sigma^2 (L/pi) (1 + 8/3 (b L Omega)^2) / (1 + (b L Omega)^2)^(11/6)``.

Their correlation functions are closed-form (exponentials; Bessel K_{1/3}, K_{2/3}). The generator is a
symmetric moving average of white noise whose kernel is the square root of the exact spectrum of the
SAMPLED process (circulant embedding of the correlation at lags ``k d``): the generated sequence has the
correlation of the continuous field at the grid points to the kernel truncation (tail energy < 1e-10), and
the kernel is normalised so the variance is exactly sigma^2. The sampled sequence's spectrum is the
continuous one folded at the grid Nyquist ``1/(2d)`` (:func:`gust_psd_sampled_one_sided`). That is what the
lattice feels, since it samples the gust at its collocation points; a real panel would average wavelengths
shorter than 2d away instead. The folding matters only at high frequency: at 40 m/s it adds less than 2 %
below 63 Hz (von Karman; 120 Hz Dryden; these scale with U), so the gust forcing of the modes that flutter
(7.5-35 Hz) is the continuous spectrum's; modes near 190 Hz see up to ~15 % more (von Karman) than a
band-limited field would give them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import special

__all__ = [
    "VON_KARMAN_B",
    "gust_correlation",
    "gust_psd_one_sided",
    "gust_psd_temporal_one_sided",
    "gust_psd_sampled_one_sided",
    "gust_kernel",
    "gust_correlation_2d",
    "gust_kernel_2d",
    "GUST_COMPONENTS",
]

#: Von Karman constant b = Gamma(1/3) / (sqrt(pi) Gamma(5/6)) (the "1.339"), so that the integral scale is L.
VON_KARMAN_B: float = math.gamma(1.0 / 3.0) / (math.sqrt(math.pi) * math.gamma(5.0 / 6.0))

GUST_COMPONENTS = ("vertical", "streamwise")
_SPECTRA = ("dryden", "von_karman")


def _check(spectrum: str, component: str, length_scale_m: float) -> None:
    if spectrum not in _SPECTRA:
        raise ValueError(f"turbulence: spectrum {spectrum!r} is not one of {', '.join(_SPECTRA)}")
    if component not in GUST_COMPONENTS:
        raise ValueError(f"turbulence: component {component!r} is not one of {', '.join(GUST_COMPONENTS)}")
    if not (math.isfinite(length_scale_m) and length_scale_m > 0.0):
        raise ValueError(f"turbulence: length_scale_m must be positive and finite, got {length_scale_m!r}")


def gust_correlation(
    separation_m: ArrayLike, length_scale_m: float, spectrum: str, component: str
) -> NDArray[np.float64]:
    """Normalised correlation ``R(xi) / sigma^2`` of a gust component along x.

    Parameters
    ----------
    separation_m : array_like
        Streamwise separations xi, m (any shape; the absolute value is used).
    length_scale_m : float
        Longitudinal integral scale L, m.
    spectrum : {"dryden", "von_karman"}
    component : {"vertical", "streamwise"}
        ``"streamwise"`` is the longitudinal correlation f, ``"vertical"`` the transverse g = f + xi/2 f'.

    Returns
    -------
    ndarray
        Correlation coefficient, same shape as ``separation_m``; 1 at xi = 0.
    """
    _check(spectrum, component, length_scale_m)
    xi = np.abs(np.asarray(separation_m, dtype=float))
    if spectrum == "dryden":
        r = xi / length_scale_m
        f = np.exp(-r)
        return f if component == "streamwise" else (1.0 - 0.5 * r) * f
    zeta = xi / (VON_KARMAN_B * length_scale_m)
    c = 2.0 ** (2.0 / 3.0) / math.gamma(1.0 / 3.0)
    out = np.ones_like(zeta)
    pos = zeta > 0.0
    z = zeta[pos]
    k13 = special.kv(1.0 / 3.0, z)
    f = c * z ** (1.0 / 3.0) * k13
    if component == "streamwise":
        out[pos] = f
    else:
        out[pos] = f - 0.5 * c * z ** (4.0 / 3.0) * special.kv(2.0 / 3.0, z)
    return out


def gust_psd_one_sided(
    kappa_cyc_per_m: ArrayLike, sigma_mps: float, length_scale_m: float, spectrum: str, component: str
) -> NDArray[np.float64]:
    """Theoretical one-sided spatial PSD of a gust component (continuous field).

    Parameters
    ----------
    kappa_cyc_per_m : array_like
        Spatial frequency, cycles/m (>= 0).
    sigma_mps : float
        Standard deviation of the component, m/s (``intensity * U``).
    length_scale_m : float
        Longitudinal integral scale L, m.
    spectrum : {"dryden", "von_karman"}
    component : {"vertical", "streamwise"}

    Returns
    -------
    ndarray
        PSD, (m/s)^2 / (cycle/m), same shape as ``kappa_cyc_per_m``; its integral over [0, inf) is sigma^2.
    """
    _check(spectrum, component, length_scale_m)
    om = 2.0 * math.pi * np.asarray(kappa_cyc_per_m, dtype=float)
    L = length_scale_m
    s2 = 2.0 * math.pi * sigma_mps**2
    if spectrum == "dryden":
        x2 = (L * om) ** 2
        if component == "streamwise":
            return s2 * (2.0 * L / math.pi) / (1.0 + x2)
        return s2 * (L / math.pi) * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
    x2 = (VON_KARMAN_B * L * om) ** 2
    if component == "streamwise":
        return s2 * (2.0 * L / math.pi) / (1.0 + x2) ** (5.0 / 6.0)
    return s2 * (L / math.pi) * (1.0 + 8.0 / 3.0 * x2) / (1.0 + x2) ** (11.0 / 6.0)


def gust_psd_temporal_one_sided(
    f_hz: ArrayLike, speed_mps: float, intensity: float, length_scale_m: float, spectrum: str, component: str
) -> NDArray[np.float64]:
    """One-sided PSD in time of the gust a fixed point sees (frozen field convected at ``speed_mps``).

    ``S(f) = Phi(kappa = f / U) / U`` with sigma = intensity * U.

    Parameters
    ----------
    f_hz : array_like
        Frequency, Hz.
    speed_mps : float
        Tunnel speed U, m/s (> 0).
    intensity : float
        sigma / U.
    length_scale_m, spectrum, component
        As in :func:`gust_psd_one_sided`.

    Returns
    -------
    ndarray
        PSD, (m/s)^2 / Hz.
    """
    if not (math.isfinite(speed_mps) and speed_mps > 0.0):
        raise ValueError(f"turbulence: speed_mps must be positive, got {speed_mps!r}")
    kappa = np.asarray(f_hz, dtype=float) / speed_mps
    return gust_psd_one_sided(kappa, intensity * speed_mps, length_scale_m, spectrum, component) / speed_mps


def _embedding_size(spacing_m: float, length_scale_m: float) -> int:
    n = max(8192, int(math.ceil(200.0 * length_scale_m / spacing_m)))
    return min(1 << (n - 1).bit_length(), 1 << 22)


def gust_psd_sampled_one_sided(
    kappa_cyc_per_m: ArrayLike,
    sigma_mps: float,
    length_scale_m: float,
    spectrum: str,
    component: str,
    spacing_m: float,
) -> NDArray[np.float64]:
    """One-sided PSD of the field sampled on a grid of spacing ``spacing_m`` (the folded continuous PSD).

    ``S_d(kappa) = 2 d sigma^2 [R(0) + 2 sum_{k>=1} R(k d) cos(2 pi kappa k d)]`` for
    ``0 <= kappa <= 1 / (2 d)``; this is what a Welch estimate of the generated sequence converges to.

    Parameters
    ----------
    kappa_cyc_per_m : array_like
        Spatial frequency, cycles/m, in [0, 1/(2 d)].
    sigma_mps, length_scale_m, spectrum, component
        As in :func:`gust_psd_one_sided`.
    spacing_m : float
        Grid spacing d, m.

    Returns
    -------
    ndarray
        PSD, (m/s)^2 / (cycle/m).
    """
    kappa = np.asarray(kappa_cyc_per_m, dtype=float)
    if np.any(kappa < 0.0) or np.any(kappa > 0.5 / spacing_m * (1 + 1e-12)):
        raise ValueError(f"turbulence: kappa must lie in [0, {0.5 / spacing_m:g}] cycles/m")
    n_lag = _embedding_size(spacing_m, length_scale_m) // 2
    r = gust_correlation(np.arange(n_lag) * spacing_m, length_scale_m, spectrum, component)
    k = np.arange(1, n_lag)
    phase = 2.0 * math.pi * np.multiply.outer(kappa.ravel(), k * spacing_m)
    s = 2.0 * spacing_m * (r[0] + 2.0 * np.cos(phase) @ r[1:])
    return sigma_mps**2 * s.reshape(kappa.shape)


def gust_kernel(spacing_m: float, length_scale_m: float, spectrum: str, component: str,
                tail_energy: float = 1e-10) -> NDArray[np.float64]:
    """Symmetric moving-average kernel that turns unit white noise into the unit-variance sampled field.

    The kernel is the inverse DFT of the square root of the circulant-embedded spectrum of the
    correlation at lags ``k * spacing_m``, truncated where the energy left out is below ``tail_energy``
    and renormalised to unit energy (so the generated variance is exactly 1).

    Parameters
    ----------
    spacing_m : float
        Grid spacing d, m.
    length_scale_m, spectrum, component
        As in :func:`gust_correlation`.
    tail_energy : float
        Largest fraction of the kernel energy dropped by the truncation.

    Returns
    -------
    ndarray, shape (2 M + 1,)
        Kernel taps ``h_{-M} .. h_M`` (symmetric), with ``sum(h**2) == 1``.
    """
    if not (math.isfinite(spacing_m) and spacing_m > 0.0):
        raise ValueError(f"turbulence: spacing_m must be positive, got {spacing_m!r}")
    n = _embedding_size(spacing_m, length_scale_m)
    lags = np.minimum(np.arange(n), n - np.arange(n)) * spacing_m
    r = gust_correlation(lags, length_scale_m, spectrum, component)
    lam = np.fft.rfft(r).real
    lam = np.maximum(lam, 0.0)
    h = np.fft.irfft(np.sqrt(lam), n)
    # h is even about 0 (circular); keep |j| <= M with the tail energy below the threshold.
    energy = h[0] ** 2 + 2.0 * np.cumsum(h[1 : n // 2] ** 2)
    total = energy[-1]
    m = int(np.searchsorted(energy, total * (1.0 - tail_energy))) + 1
    m = min(m, n // 2 - 1)
    taps = np.concatenate([h[m:0:-1], h[: m + 1]])
    return taps / math.sqrt(np.sum(taps**2))


def gust_correlation_2d(
    dx_m: ArrayLike, dy_m: ArrayLike, length_scale_m: float, spectrum: str, component: str
) -> NDArray[np.float64]:
    """Normalised correlation of a gust component between points separated by (dx, dy) in the plate plane.

    Isotropic turbulence: ``R_ij = (f - g) r_i r_j / r^2 + g delta_ij``. The vertical component is
    transverse to every in-plane separation, ``R_ww = g(r)``; the streamwise one gives
    ``R_uu = (f dx^2 + g dy^2) / r^2``.

    Parameters
    ----------
    dx_m, dy_m : array_like, broadcastable
        Streamwise and spanwise separations, m.
    length_scale_m, spectrum, component
        As in :func:`gust_correlation`.

    Returns
    -------
    ndarray
        Correlation coefficient, broadcast shape; 1 at zero separation.
    """
    dx, dy = np.broadcast_arrays(np.asarray(dx_m, dtype=float), np.asarray(dy_m, dtype=float))
    r = np.hypot(dx, dy)
    g = gust_correlation(r, length_scale_m, spectrum, "vertical")
    if component == "vertical":
        return g
    f = gust_correlation(r, length_scale_m, spectrum, "streamwise")
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (f * dx**2 + g * dy**2) / r**2
    return np.where(r > 0.0, out, 1.0)


def gust_kernel_2d(spacing_m: float, length_scale_m: float, spectrum: str, component: str, n_lines: int,
                   tail_energy: float = 1e-10) -> NDArray[np.float64]:
    """Matrix moving-average kernel for ``n_lines`` spanwise lines spaced ``spacing_m`` (isotropic field).

    ``v_j(s) = sum_m sum_k H[m, j, k] n_k(s - m)`` with unit white noises ``n_k`` gives lines whose
    cross-correlation at lag (m d, (j - k) d) is :func:`gust_correlation_2d`. ``H(kappa)`` is the symmetric
    square root of the circulant-embedded cross-spectral matrix at each streamwise wavenumber; the taps
    are truncated where the energy left out is below ``tail_energy`` and each line renormalised to unit
    variance.

    Parameters
    ----------
    spacing_m : float
        Grid spacing d in x and y, m.
    length_scale_m, spectrum, component
        As in :func:`gust_correlation`.
    n_lines : int
        Number of spanwise lines.
    tail_energy : float
        Largest fraction of the energy dropped by the truncation.

    Returns
    -------
    ndarray, shape (2 M + 1, n_lines, n_lines)
        Taps for lags ``-M .. M``.
    """
    if not (math.isfinite(spacing_m) and spacing_m > 0.0):
        raise ValueError(f"turbulence: spacing_m must be positive, got {spacing_m!r}")
    if isinstance(n_lines, bool) or not isinstance(n_lines, (int, np.integer)) or n_lines < 1:
        raise ValueError(f"turbulence: n_lines must be a positive integer, got {n_lines!r}")
    _check(spectrum, component, length_scale_m)
    n = _embedding_size(spacing_m, length_scale_m)
    lags = np.minimum(np.arange(n), n - np.arange(n)) * spacing_m
    dy = np.arange(n_lines) * spacing_m
    r = gust_correlation_2d(lags[:, None], dy[None, :], length_scale_m, spectrum, component)  # (n, n_lines)
    spec = np.fft.rfft(r, axis=0).real  # (n/2+1, n_lines): S_l(kappa), l = |j - k|
    jk = np.abs(np.subtract.outer(np.arange(n_lines), np.arange(n_lines)))
    mats = spec[:, jk]  # (n/2+1, n_lines, n_lines), symmetric Toeplitz
    lam, vec = np.linalg.eigh(mats)
    root = np.einsum("fik,fk,fjk->fij", vec, np.sqrt(np.maximum(lam, 0.0)), vec)
    h = np.fft.irfft(root, n, axis=0)  # (n, n_lines, n_lines), even in the lag
    per_lag = np.sum(h**2, axis=(1, 2))
    energy = per_lag[0] + 2.0 * np.cumsum(per_lag[1 : n // 2])
    m = int(np.searchsorted(energy, energy[-1] * (1.0 - tail_energy))) + 1
    m = min(m, n // 2 - 1)
    taps = np.concatenate([h[m:0:-1], h[: m + 1]], axis=0)
    row_energy = np.sum(taps**2, axis=(0, 2))
    return taps / np.sqrt(row_energy)[None, :, None]
