"""Modes followed across the dwells of one angle, by frequency and mode shape; the critical mode and the one
it coalesces with.

One concept. The dwells are taken in speed order; each dwell's modes are assigned to the tracks (the modes seen
so far) by the Hungarian algorithm on the cost ``|df| / f + (1 - MAC) / 2`` against each track's latest mode,
an assignment allowed only within ``freq_tol`` in frequency plus three combined frequency sds (the gate of a
tracker: a heavily damped mode scatters more) and above ``mac_min`` in MAC, and made only when cheaper than
``birth_cost``, the cost of starting a new track (10 % in frequency, or a MAC of 0.8); a mode left over
starts a new track. The *critical* track is, of those seen at two dwells or more with their mean frequency in
``band_hz`` (above first bending, holding the mode that goes unstable), the one with the lowest damping at its
last dwell, among those seen at half as many dwells as the most seen one or more. A second mode of one dwell within
``split_tol`` of a mode already assigned there is a split of it (the diagram's two poles for one mode) and is
dropped, so it cannot start a track of its own. Tracks that never share a dwell and continue one another (a mode
lost at some dwells and found again) are joined. Its *partner* for the flutter margin is the track whose frequency gap to it shrinks fastest with
dynamic pressure (bending-torsion coalescence), else the nearest in frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from analysis.prediction.identify import DwellIdentification, IdentifiedMode
from analysis.prediction.ssi import mac

__all__ = ["ModeTrack", "track_modes", "critical_track", "coalescing_partner", "fill_track"]


@dataclass(frozen=True)
class ModeTrack:
    """One mode followed over the dwells (of one angle, sorted by speed).

    Attributes
    ----------
    speeds_mps, dynamic_pressure_pa : ndarray, shape (k,)
        Every dwell's speed and q (the track may be absent from some).
    modes : tuple of (IdentifiedMode or None), length k
        The track's mode at each dwell (None where not identified).
    """

    speeds_mps: np.ndarray
    dynamic_pressure_pa: np.ndarray
    modes: tuple[IdentifiedMode | None, ...]

    @property
    def present(self) -> np.ndarray:
        """Bool mask, shape (k,): the dwells where the mode was identified."""
        return np.array([m is not None for m in self.modes])

    def values(self, name: str) -> np.ndarray:
        """An attribute of the modes per dwell (NaN where absent), shape (k,)."""
        return np.array([getattr(m, name) if m is not None else math.nan for m in self.modes], dtype=float)

    @property
    def mean_frequency_hz(self) -> float:
        f = self.values("frequency_hz")
        return float(np.nanmean(f)) if np.any(np.isfinite(f)) else math.nan


def track_modes(dwells: Sequence[DwellIdentification], freq_tol: float = 0.15, mac_min: float = 0.5,
                split_tol: float = 0.12, birth_cost: float = 0.1) -> list[ModeTrack]:
    """Follow the modes across ``dwells`` (sorted here by speed); tracks sorted by mean frequency."""
    ds = sorted(dwells, key=lambda d: d.speed_mps)
    k = len(ds)
    tracks: list[list[IdentifiedMode | None]] = []
    last: list[IdentifiedMode] = []
    for i, d in enumerate(ds):
        modes = list(d.modes)
        assigned: dict[int, int] = {}
        if tracks and modes:
            # a column per track, then one "new track" column per mode at the birth cost: a mode is joined to a
            # track only when that is cheaper than starting one (else the solver forces every possible pair)
            cost = np.full((len(modes), len(tracks) + len(modes)), 1e6)
            cost[np.arange(len(modes)), len(tracks) + np.arange(len(modes))] = birth_cost
            for a, m in enumerate(modes):
                for b, t in enumerate(last):
                    df = abs(m.frequency_hz - t.frequency_hz) / t.frequency_hz
                    mc = float(mac(m.shape[:, None], t.shape[:, None])[0, 0]) if m.shape.size == t.shape.size else 0.0
                    if _within_gate(m, t, freq_tol) and mc > mac_min:
                        cost[a, b] = df + 0.5 * (1.0 - mc)
            rows, cols = linear_sum_assignment(cost)
            assigned = {int(r): int(c) for r, c in zip(rows, cols) if c < len(tracks) and cost[r, c] < 1e6}
        taken = {b: modes[a] for a, b in assigned.items()}
        for a, m in enumerate(modes):
            if a in assigned:
                b = assigned[a]
                tracks[b][i] = m
                last[b] = m
            elif any(abs(m.frequency_hz - t.frequency_hz) / t.frequency_hz < split_tol for t in taken.values()):
                continue  # a split of a mode already assigned at this dwell, not a new mode
            else:
                row: list[IdentifiedMode | None] = [None] * k
                row[i] = m
                tracks.append(row)
                last.append(m)
    tracks = _merge_continuations(tracks, freq_tol, mac_min)
    speeds = np.array([d.speed_mps for d in ds])
    q = np.array([d.dynamic_pressure_pa for d in ds])
    out = [ModeTrack(speeds, q, tuple(t)) for t in tracks]
    out.sort(key=lambda t: t.mean_frequency_hz)
    return out


def _within_gate(a: IdentifiedMode, b: IdentifiedMode, freq_tol: float) -> bool:
    """``a`` may be ``b`` one dwell on: frequencies within ``freq_tol`` of ``b``'s plus 3 combined sds (a heavily
    damped mode's frequency scatters by more than a lightly damped one's)."""
    sd = math.hypot(a.frequency_hz_sd, b.frequency_hz_sd) if math.isfinite(a.frequency_hz_sd + b.frequency_hz_sd) else 0.0
    return abs(a.frequency_hz - b.frequency_hz) < freq_tol * b.frequency_hz + 3.0 * sd


def _merge_continuations(tracks: list[list[IdentifiedMode | None]], freq_tol: float, mac_min: float
                         ) -> list[list[IdentifiedMode | None]]:
    """Join tracks that never share a dwell when one continues the other (its first mode within ``freq_tol`` and
    above ``mac_min`` of the other's last), closest pair first: one mode lost and found again at a later dwell."""
    tracks = [list(t) for t in tracks]
    while True:
        best = None
        for a, ta in enumerate(tracks):
            ia = [i for i, m in enumerate(ta) if m is not None]
            for b, tb in enumerate(tracks):
                ib = [i for i, m in enumerate(tb) if m is not None]
                if a == b or not ia or not ib or ia[-1] >= ib[0]:
                    continue
                m0, m1 = ta[ia[-1]], tb[ib[0]]
                df = abs(m1.frequency_hz - m0.frequency_hz) / m0.frequency_hz
                mc = float(mac(m0.shape[:, None], m1.shape[:, None])[0, 0]) if m0.shape.size == m1.shape.size else 0.0
                if _within_gate(m1, m0, freq_tol) and mc > mac_min and (best is None or df < best[0]):
                    best = (df, a, b)
        if best is None:
            return tracks
        _, a, b = best
        tracks[a] = [x if x is not None else y for x, y in zip(tracks[a], tracks[b])]
        del tracks[b]


def critical_track(tracks: Sequence[ModeTrack], band_hz: tuple[float, float] = (15.0, 40.0)) -> ModeTrack | None:
    """The least damped track (at its last dwell) of those seen twice or more in ``band_hz`` (None if none)."""
    best, best_z = None, math.inf
    inband = [t for t in tracks if t.present.sum() >= 2 and band_hz[0] <= t.mean_frequency_hz <= band_hz[1]]
    most = max((int(t.present.sum()) for t in inband), default=0)
    for t in inband:
        if 2 * int(t.present.sum()) < most:
            continue
        z = t.values("damping_ratio")
        z_last = float(z[np.flatnonzero(np.isfinite(z))[-1]])
        if z_last < best_z:
            best, best_z = t, z_last
    return best


def coalescing_partner(tracks: Sequence[ModeTrack], critical: ModeTrack) -> ModeTrack | None:
    """The track that coalesces with ``critical``: shrinking frequency gap with q, else the nearest (None: none).

    Only tracks seen together with the critical one at half its dwells or more are candidates (a slope from two
    dwells of a mode seen now and then says nothing), unless none is.
    """
    fc = critical.values("frequency_hz")
    need = max(2, math.ceil(0.5 * int(np.isfinite(fc).sum())))
    common = {id(t): int((np.isfinite(fc) & np.isfinite(t.values("frequency_hz"))).sum()) for t in tracks}
    if not any(common[id(t)] >= need for t in tracks if t is not critical):
        need = 2
    best, best_slope = None, 0.0
    nearest, nearest_gap = None, math.inf
    for t in tracks:
        if t is critical or common[id(t)] < need:
            continue
        ft = t.values("frequency_hz")
        both = np.isfinite(fc) & np.isfinite(ft)
        gap = np.abs(fc[both] - ft[both]) / fc[both]
        q = t.dynamic_pressure_pa[both]
        slope = float(np.polyfit(q / q.max(), gap, 1)[0]) if np.ptp(q) > 0 else 0.0
        if slope < best_slope:
            best, best_slope = t, slope
        if gap[-1] < nearest_gap:
            nearest, nearest_gap = t, float(gap[-1])
    return best if best is not None else nearest


def fill_track(track: ModeTrack, dwells: Sequence[DwellIdentification], exclude: ModeTrack | None = None,
               rel_tol: float = 0.2) -> ModeTrack:
    """The track with its gaps filled: at a dwell where it has no mode, the mode within ``rel_tol`` of its
    frequency trend (a line in q through the modes it has) seen at the most orders of the diagram, other than
    ``exclude``'s mode there. A heavily damped mode (first bending, zeta 0.2-0.4) is often identified at a dwell
    as a pole the tracking could not join; this takes the best-supported candidate near where it should be."""
    ds = sorted(dwells, key=lambda d: d.speed_mps)
    f = track.values("frequency_hz")
    ok = np.isfinite(f)
    if ok.sum() == 0 or len(ds) != len(track.modes):
        return track
    q = track.dynamic_pressure_pa
    coef = np.polyfit(q[ok], f[ok], 1) if ok.sum() >= 2 and np.ptp(q[ok]) > 0 else np.array([0.0, float(f[ok][0])])
    modes = list(track.modes)
    for i, d in enumerate(ds):
        if modes[i] is not None:
            continue
        f_trend = float(np.polyval(coef, q[i]))
        taken = None if exclude is None else exclude.modes[i]
        cand = [m for m in d.modes if m is not taken and abs(m.frequency_hz - f_trend) < rel_tol * f_trend]
        if cand:
            modes[i] = max(cand, key=lambda m: (m.n_orders_stable, -abs(m.frequency_hz - f_trend)))
    return ModeTrack(track.speeds_mps, track.dynamic_pressure_pa, tuple(modes))
