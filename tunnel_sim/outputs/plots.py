"""Plots of the theory (matplotlib, Agg backend): the paper's Figs. 7-13, 16 and 19 from computed data.

I/O is kept here, apart from the physics: every function takes computed arrays and a path and writes one
PNG.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

__all__ = ["plot_root_sweep", "plot_root_locus", "plot_lco_history", "plot_flutter_vs_alpha", "plot_lco_map"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_root_sweep(sweep, path: str | Path, title: str = "", flutter_speed_mps: float | None = None) -> Path:
    """Damping (Re lambda) and frequency of the structural roots versus speed (Figs. 7 and 9)."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
    for j in range(sweep.lam.shape[1]):
        ax1.plot(sweep.speeds_mps, sweep.lam[:, j].real, label=f"mode {j + 1}")
        ax2.plot(sweep.speeds_mps, sweep.frequency_hz[:, j])
    ax1.axhline(0.0, color="k", linewidth=0.8)
    if flutter_speed_mps is not None and np.isfinite(flutter_speed_mps):
        for ax in (ax1, ax2):
            ax.axvline(flutter_speed_mps, color="r", linestyle="--", linewidth=0.8)
    ax1.set_ylabel("Re(lambda), 1/s (aeroelastic damping)")
    ax1.set_ylim(max(ax1.get_ylim()[0], -60), ax1.get_ylim()[1])
    ax2.set_ylabel("frequency, Hz")
    ax2.set_xlabel("flow speed U, m/s")
    ax1.legend(fontsize=7, ncol=2)
    ax1.set_title(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_root_locus(sweep, path: str | Path, title: str = "", n_branches: int = 4) -> Path:
    """Root locus of the lowest structural roots in the continuous plane (Fig. 8)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 5))
    for j in range(min(n_branches, sweep.lam.shape[1])):
        lam = sweep.lam[:, j]
        ax.plot(lam.real, lam.imag / (2 * np.pi), ".-", markersize=3, label=f"mode {j + 1}")
        ax.plot(lam.real[0], lam.imag[0] / (2 * np.pi), "ko", markersize=4)
    ax.axvline(0.0, color="k", linewidth=0.8)
    ax.set_xlabel("Re(lambda), 1/s")
    ax.set_ylabel("Im(lambda) / 2 pi, Hz")
    ax.set_title(title or f"root locus, {sweep.speeds_mps[0]:.0f}-{sweep.speeds_mps[-1]:.0f} m/s (dots: lowest speed)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_lco_history(result, path: str | Path, title: str = "") -> Path:
    """Tip-deflection history and spectrum of a time-marched run (Figs. 12-13)."""
    plt = _plt()
    m = result.metrics
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6.5))
    ax1.plot(result.t_s, result.tip_over_h, linewidth=0.6)
    ax1.set_xlabel("t, s")
    ax1.set_ylabel("tip deflection / h")
    ax1.set_title(
        title
        or f"U = {result.speed_mps:.1f} m/s, alpha0 = {result.alpha0_deg:.1f} deg: "
        f"amplitude {m.amplitude_over_h:.2f} h, mean {m.mean_over_h:.2f} h, {m.frequency_hz:.2f} Hz"
    )
    ax2.semilogy(m.spectrum_hz, np.maximum(m.spectrum_over_h, 1e-6))
    ax2.set_xlim(0, max(5 * m.frequency_hz, 10) if np.isfinite(m.frequency_hz) else 200)
    ax2.set_xlabel("frequency, Hz")
    ax2.set_ylabel("amplitude spectrum / h")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_flutter_vs_alpha(
    alphas_deg: Sequence[float],
    curves: Mapping[str, tuple[Sequence[float], Sequence[float]]],
    path: str | Path,
    paper: Mapping[str, tuple[Sequence[float], Sequence[float]]] | None = None,
) -> Path:
    """Flutter speed and frequency versus angle of attack (Figs. 10-11); ``curves[label] = (U, f)``."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for label, (u, f) in curves.items():
        ax1.plot(alphas_deg, u, "o-", label=label)
        ax2.plot(alphas_deg, f, "o-", label=label)
    for label, (a, u) in (paper or {}).items():
        ax1.plot(a, u, "s--", mfc="none", label=f"paper: {label}")
    ax1.set_xlabel("alpha0, deg")
    ax1.set_ylabel("flutter speed, m/s")
    ax2.set_xlabel("alpha0, deg")
    ax2.set_ylabel("flutter frequency, Hz")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_lco_map(
    speeds_mps: Sequence[float],
    by_alpha: Mapping[float, tuple[Sequence[float], Sequence[float]]],
    path: str | Path,
) -> Path:
    """LCO amplitude and frequency versus speed for each angle (Figs. 16 and 19); ``by_alpha[a] = (A/h, f)``."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for alpha, (amp, freq) in sorted(by_alpha.items()):
        ax1.plot(speeds_mps, amp, "o-", markersize=3, label=f"{alpha:g} deg")
        ax2.plot(speeds_mps, freq, "o-", markersize=3, label=f"{alpha:g} deg")
    ax1.set_xlabel("U, m/s")
    ax1.set_ylabel("LCO amplitude (half peak-to-peak) / h")
    ax2.set_xlabel("U, m/s")
    ax2.set_ylabel("LCO frequency, Hz")
    ax1.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
