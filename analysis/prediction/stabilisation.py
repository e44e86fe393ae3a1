"""The stabilisation diagram: which poles recur over model orders, and the physical modes chosen from them.

One concept. A pole at order n is *stable* when a pole at order n - 2 lies within ``freq_tol`` (relative) in
frequency, ``damping_tol`` (absolute, so that small and negative dampings are judged alike) in damping, both
widened to ``relative_tol`` times ``|zeta|`` for heavily damped modes (whose poles wander more), and has
a mode-shape MAC above ``mac_min``. The stable poles are clustered by frequency (within ``freq_tol_cluster`` of
the cluster's median) and shape; a cluster found at ``min_fraction`` of the orders or more is a mode. Its
representative is the member at the median of its orders, so the order it is evaluated at is a typical one,
not the one that happens to fit the noise best. Poles of negative damping are kept like any other: past
flutter they are the ones that matter. Poles with ``|zeta| > max_abs_damping`` are left out (noise modes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from analysis.prediction.ssi import Poles, mac

__all__ = ["StabilisationSettings", "StablePole", "ModeCluster", "stabilisation_diagram", "cluster_modes"]


@dataclass(frozen=True)
class StabilisationSettings:
    """Criteria of the stabilisation diagram (defaults: common practice, Peeters & De Roeck 1999)."""

    freq_tol: float = 0.01
    damping_tol: float = 0.01
    mac_min: float = 0.95
    freq_tol_cluster: float = 0.03
    mac_min_cluster: float = 0.8
    min_fraction: float = 0.3
    relative_tol: float = 0.1
    max_abs_damping: float = 0.6


@dataclass(frozen=True)
class StablePole:
    """One pole of the diagram: order, frequency (Hz), damping ratio, shape (c,), stable flag."""

    order: int
    frequency_hz: float
    damping_ratio: float
    shape: np.ndarray
    stable: bool


@dataclass(frozen=True)
class ModeCluster:
    """A mode of the diagram: its representative pole and the orders it was stable at."""

    representative: StablePole
    orders: tuple[int, ...]
    frequency_spread_hz: float


def stabilisation_diagram(poles_by_order: list[Poles], settings: StabilisationSettings = StabilisationSettings()
                          ) -> list[StablePole]:
    """Every physical pole of every order, with its stability flag against the order below."""
    out: list[StablePole] = []
    prev: Poles | None = None
    for p in poles_by_order:
        for j in range(p.lam.size):
            f, z = float(p.frequency_hz[j]), float(p.damping_ratio[j])
            if abs(z) > settings.max_abs_damping:
                continue
            stable = False
            if prev is not None and prev.lam.size:
                df = np.abs(prev.frequency_hz - f) / f
                dz = np.abs(prev.damping_ratio - z)
                ftol = max(settings.freq_tol, settings.relative_tol * abs(z))
                ztol = max(settings.damping_tol, settings.relative_tol * abs(z))
                m = mac(p.shapes[:, j:j + 1], prev.shapes)[0]
                stable = bool(np.any((df < ftol) & (dz < ztol) & (m > settings.mac_min)))
            out.append(StablePole(p.order, f, z, p.shapes[:, j], stable))
        prev = p
    return out


def cluster_modes(diagram: list[StablePole], n_orders: int, settings: StabilisationSettings = StabilisationSettings()
                  ) -> list[ModeCluster]:
    """The modes: clusters of stable poles present at ``min_fraction`` of the ``n_orders`` orders or more.

    Returns
    -------
    list of ModeCluster
        Sorted by frequency; one pole per order in a cluster (the closest in frequency to the cluster's median).
    """
    stable = sorted((p for p in diagram if p.stable), key=lambda p: p.frequency_hz)
    clusters: list[list[StablePole]] = []
    for p in stable:
        placed = False
        for cl in clusters:
            f_med = float(np.median([q.frequency_hz for q in cl]))
            if abs(p.frequency_hz - f_med) / f_med < settings.freq_tol_cluster:
                ref = cl[len(cl) // 2].shape
                if mac(p.shape[:, None], ref[:, None])[0, 0] > settings.mac_min_cluster:
                    cl.append(p)
                    placed = True
                    break
        if not placed:
            clusters.append([p])
    out: list[ModeCluster] = []
    for cl in clusters:
        f_med = float(np.median([q.frequency_hz for q in cl]))
        by_order: dict[int, StablePole] = {}
        for q in cl:
            if q.order not in by_order or abs(q.frequency_hz - f_med) < abs(by_order[q.order].frequency_hz - f_med):
                by_order[q.order] = q
        if len(by_order) < max(2, settings.min_fraction * n_orders):
            continue
        orders = tuple(sorted(by_order))
        rep = by_order[orders[len(orders) // 2]]
        freqs = np.array([by_order[o].frequency_hz for o in orders])
        out.append(ModeCluster(rep, orders, float(freqs.max() - freqs.min())))
    out.sort(key=lambda m: m.representative.frequency_hz)
    # two clusters of one mode (shape and frequency alike): keep the one seen at more orders
    merged: list[ModeCluster] = []
    for m in out:
        if merged:
            last = merged[-1]
            f0, f1 = last.representative.frequency_hz, m.representative.frequency_hz
            same = (f1 - f0) / f0 < settings.freq_tol_cluster and mac(
                last.representative.shape[:, None], m.representative.shape[:, None])[0, 0] > settings.mac_min_cluster
            if same:
                if len(m.orders) > len(last.orders):
                    merged[-1] = m
                continue
        merged.append(m)
    return merged
