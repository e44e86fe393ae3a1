"""Dwells of a speed sweep from the tunnel-state series and the events.

A *dwell* is a stretch of constant speed set point and angle of attack, with the tunnel running, cut as
follows:

1. runs of equal ``(speed_set_mps, alpha_deg)`` (within 1e-6) while ``running`` are found in the state series;
   a run ends at the first state sample of the next run (or the last sample);
2. the fan transient is discarded: the dwell starts when the actual speed first comes within
   ``speed_tolerance_mps`` of the set point (default ``max(0.3 m/s, 1 %)``), plus ``settle_s`` for the plate's
   response to settle (the LCO to grow, the buffeting to become stationary);
3. an event whose kind is one of ``break_event_kinds`` (alarms, stops) inside the dwell ends it there;
4. what remains must last ``min_duration_s`` (to resolve the spectrum), else it is dropped.

Nothing is dropped in silence: with ``skipped=[]``, :func:`find_dwells` appends a :class:`SkippedDwell` with
the reason for each wind-on set point that gives no dwell (cut by the end of the recording, cut by an event,
the fan never settled, too short), and :func:`missing_set_points` lists the set points the recording's
``command`` events asked for (``set_speed``) of which the tunnel-state series holds no sample (lost in a gap,
or commanded after the recording ended).

Runs with a set point below ``min_speed_mps`` are wind-off segments (:func:`find_wind_off`), used for the
strain baseline.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from analysis.inputs.recording import AnalysisInputError, Event, TunnelStateSeries

__all__ = ["Dwell", "SkippedDwell", "DEFAULT_BREAK_EVENT_KINDS", "find_dwells", "find_wind_off", "missing_set_points"]

DEFAULT_BREAK_EVENT_KINDS: tuple[str, ...] = (
    "alarm", "protection_trip", "emergency_stop", "estop", "stop", "tunnel_stop", "run_end",
)


@dataclass(frozen=True)
class Dwell:
    """One settled dwell.

    Attributes
    ----------
    start_s, end_s : float
        Settled interval, s.
    speed_set_mps : float
        Speed set point, m/s.
    speed_mean_mps, speed_std_mps : float
        Mean and standard deviation of the actual speed over the settled interval, m/s.
    alpha_deg : float
        Root angle of attack, deg.
    run_start_s : float
        When the set point was given (start of the run, before the fan transient), s.
    """

    start_s: float
    end_s: float
    speed_set_mps: float
    speed_mean_mps: float
    speed_std_mps: float
    alpha_deg: float
    run_start_s: float

    @property
    def duration_s(self) -> float:
        """Settled duration, s."""
        return self.end_s - self.start_s


@dataclass(frozen=True)
class SkippedDwell:
    """A set point of the sweep that gives no analysed dwell, and why.

    Attributes
    ----------
    start_s, end_s : float
        The stretch it occupied (settled part when known, else the whole set point), s.
    speed_set_mps, alpha_deg : float
        Set point, m/s, and angle of attack, deg (nan when unknown).
    reason : str
        Why it is not analysed (one line, e.g. ``"cut by the end of the recording (2.1 s settled, 4 s needed)"``).
    """

    start_s: float
    end_s: float
    speed_set_mps: float
    alpha_deg: float
    reason: str


def _runs(state: TunnelStateSeries, require_running: bool = True) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) of equal (set point, alpha, running), only running ones if asked."""
    m = state.times_s.size
    if m == 0:
        return []
    key_change = np.zeros(m, dtype=bool)
    key_change[0] = True
    key_change[1:] = (
        (np.abs(np.diff(state.speed_set_mps)) > 1e-6)
        | (np.abs(np.diff(state.alpha_deg)) > 1e-6)
        | (state.running[1:] != state.running[:-1])
    )
    starts = np.nonzero(key_change)[0]
    ends = np.append(starts[1:], m)
    return [(int(a), int(b)) for a, b in zip(starts, ends) if state.running[a] or not require_running]


def _segments(
    state: TunnelStateSeries,
    events: Iterable[Event],
    settle_s: float,
    speed_tolerance_mps: float | None,
    min_duration_s: float,
    break_event_kinds: Sequence[str],
    wind_on: bool,
    min_speed_mps: float,
    skipped: list[SkippedDwell] | None = None,
) -> list[Dwell]:
    if settle_s < 0.0 or min_duration_s <= 0.0:
        raise AnalysisInputError("settle_s must be >= 0 and min_duration_s > 0")
    breaks = np.sort(np.array([e.time_s for e in events if e.kind.lower() in {k.lower() for k in break_event_kinds}], dtype=float))
    t = state.times_s
    out: list[Dwell] = []
    kinds = {k.lower() for k in break_event_kinds}
    cutters = sorted(((e.time_s, e.kind) for e in events if e.kind.lower() in kinds), key=lambda x: x[0])

    def skip(i0: int, a: float, b: float, reason: str) -> None:
        if skipped is not None and wind_on:
            skipped.append(SkippedDwell(a, b, float(state.speed_set_mps[i0]), float(state.alpha_deg[i0]), reason))

    for i0, i1 in _runs(state, require_running=wind_on):
        u_set = float(state.speed_set_mps[i0])
        wind_off_run = u_set < min_speed_mps or not bool(state.running[i0])
        if wind_off_run == wind_on:
            continue
        if not wind_on:
            u_set = 0.0
        run_end = float(t[i1]) if i1 < t.size else float(t[-1])
        tol = max(0.3, 0.01 * abs(u_set)) if speed_tolerance_mps is None else speed_tolerance_mps
        last_run = i1 >= t.size
        near = np.nonzero(np.abs(state.speed_mps[i0:i1] - u_set) <= tol)[0]
        if near.size == 0:  # the fan never reached the set point: no settled dwell
            skip(i0, float(t[i0]), run_end, "cut by the end of the recording before the fan reached the set point"
                 if last_run else f"the fan never came within {tol:g} m/s of the set point")
            continue
        start = float(t[i0 + near[0]]) + settle_s
        k = np.searchsorted(breaks, start, side="left")
        end = min(run_end, float(breaks[k])) if k < breaks.size and breaks[k] < run_end else run_end
        if end - start < min_duration_s:
            settled = f"{max(0.0, end - start):.3g} s settled, {min_duration_s:g} s needed"
            cut = [kind for time_s, kind in cutters if float(t[i0]) <= time_s <= end + 1e-9 and time_s < run_end]
            if k < breaks.size and breaks[k] < run_end and end < run_end:
                reason = f"cut by a {cut[-1] if cut else 'break'} event at t = {end:.2f} s ({settled})"
            elif last_run:
                reason = f"cut by the end of the recording ({settled})"
            else:
                reason = (f"too short: the fan reached the set point {float(t[i0 + near[0]]) - float(t[i0]):.3g} s "
                          f"after it was given ({settled})")
            skip(i0, min(start, end), end, reason)
            continue
        sel = (t >= start) & (t <= end)
        speeds = state.speed_mps[sel] if np.any(sel) else state.speed_mps[i0:i1]
        out.append(
            Dwell(
                start_s=start,
                end_s=end,
                speed_set_mps=u_set,
                speed_mean_mps=float(np.mean(speeds)),
                speed_std_mps=float(np.std(speeds)),
                alpha_deg=float(state.alpha_deg[i0]),
                run_start_s=float(t[i0]),
            )
        )
    return out


def find_dwells(
    state: TunnelStateSeries,
    events: Iterable[Event] = (),
    settle_s: float = 5.0,
    speed_tolerance_mps: float | None = None,
    min_duration_s: float = 4.0,
    min_speed_mps: float = 1.0,
    break_event_kinds: Sequence[str] = DEFAULT_BREAK_EVENT_KINDS,
    skipped: list[SkippedDwell] | None = None,
) -> list[Dwell]:
    """The settled wind-on dwells of a sweep, in time order (see module docstring).

    Parameters
    ----------
    state : TunnelStateSeries
        Tunnel-state series.
    events : iterable of Event
        Recorded events; those of ``break_event_kinds`` end a dwell.
    settle_s : float
        Time discarded after the fan reaches the set point, s (default 5 s: the plate's slowest decay,
        1 / (zeta omega) for the first mode at zeta = 0.04, is 0.5 s; an LCO near onset grows more slowly).
    speed_tolerance_mps : float, optional
        How close the actual speed must come to the set point, m/s (default ``max(0.3, 1 % of U)``).
    min_duration_s : float
        Shortest settled dwell kept, s.
    min_speed_mps : float
        Set points below this are wind-off, not dwells, m/s.
    break_event_kinds : sequence of str
        Event kinds that end a dwell.
    skipped : list, optional
        Receives a :class:`SkippedDwell` for every wind-on set point that gives no dwell.

    Returns
    -------
    list of Dwell
    """
    return _segments(state, events, settle_s, speed_tolerance_mps, min_duration_s, break_event_kinds, True,
                     min_speed_mps, skipped)


def missing_set_points(state: TunnelStateSeries, events: Iterable[Event], min_speed_mps: float = 1.0,
                       tolerance_mps: float = 1e-6) -> list[SkippedDwell]:
    """The commanded set points (successful ``set_speed`` commands) absent from the tunnel-state series.

    A set point counts as recorded when a running state sample with that set point lies between the
    command and the next ``set_speed``/``set_alpha`` command (or the end). The angle is that of the last
    ``set_alpha`` before the command (nan if none).

    Parameters
    ----------
    state : TunnelStateSeries
    events : iterable of Event
        The recording's events; ``command`` events carry ``{"action", "ok", "params"}``.
    min_speed_mps : float
        Set points below are wind-off, not dwells, m/s.
    tolerance_mps : float
        Set-point equality tolerance, m/s.

    Returns
    -------
    list of SkippedDwell
        Reason ``"no tunnel state recorded at this set point (lost in a gap, or after the recording ended)"``.
    """
    commands = []
    alpha = float("nan")
    for e in sorted(events, key=lambda e: e.time_s):
        if e.kind != "command" or not e.payload.get("ok", False):
            continue
        action, params = e.payload.get("action"), e.payload.get("params") or {}
        if action == "set_alpha" and isinstance(params.get("alpha_deg"), (int, float)):
            alpha = float(params["alpha_deg"])
            commands.append((e.time_s, None, alpha))
        elif action == "set_speed" and isinstance(params.get("speed_mps"), (int, float)):
            commands.append((e.time_s, float(params["speed_mps"]), alpha))
    t = state.times_s
    end_of_state = float(t[-1]) if t.size else float("-inf")
    out: list[SkippedDwell] = []
    for j, (t_cmd, speed, alpha_deg) in enumerate(commands):
        if speed is None or speed < min_speed_mps:
            continue
        t_next = next((c[0] for c in commands[j + 1:] if c[0] > t_cmd), float("inf"))
        sel = (t >= t_cmd - 1e-9) & (t <= t_next) & state.running
        if np.any(np.abs(state.speed_set_mps[sel] - speed) <= tolerance_mps):
            continue
        where = "after the recording ended" if t_cmd > end_of_state else "lost in a gap"
        out.append(SkippedDwell(float(t_cmd), float(min(t_next, max(t_cmd, end_of_state))), speed, alpha_deg,
                                f"no tunnel state recorded at this set point ({where})"))
    return out


def find_wind_off(
    state: TunnelStateSeries,
    events: Iterable[Event] = (),
    settle_s: float = 2.0,
    min_duration_s: float = 1.0,
    min_speed_mps: float = 1.0,
    break_event_kinds: Sequence[str] = DEFAULT_BREAK_EVENT_KINDS,
) -> list[Dwell]:
    """Settled wind-off segments (set point below ``min_speed_mps``, actual speed down), for strain baselines."""
    return _segments(
        state, events, settle_s, max(0.3, min_speed_mps), min_duration_s, break_event_kinds, False, min_speed_mps
    )
