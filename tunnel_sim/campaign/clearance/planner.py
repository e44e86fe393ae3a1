"""The clearance plan's decisions (pure): the dwells flown so far and the latest predictions -> the next action.

Envelope expansion as flight-flutter testing does it, one angle at a time:

1. **Blind build-up.** While no prediction method gives a 90 % lower bound on the flutter speed, the plan
   flies ``start_speed_mps`` then steps of ``blind_step_mps``, at most ``blind_dwells`` dwells; if there is
   still no bound then, it stops (it never goes on without one). A method that sees no crossing counts as a
   bound only when its lower bound lies above the dwells flown (a bound at the highest dwell flown is
   demonstrated stability, not a prediction of the boundary).
2. **Guarded steps.** With a bound, the next speed is the last one plus ``step_gain`` times the distance to
   the predicted flutter speed ``U_p`` (the first method of ``methods`` that sees a crossing), clipped to
   ``[min_step_mps, max_step_mps]``: steps shrink as the predicted margin ``m = (U_p - U_last) / U_p``
   shrinks. It is never above ``bound_fraction`` times the *lowest* 90 % lower bound of ``methods`` (the
   guard), and it is rounded down to ``speed_resolution_mps``.
3. **Longer dwells near the boundary.** The dwell lasts ``dwell_s`` while the margin predicted at the next
   speed is above ``near_margin`` and grows linearly to ``max_dwell_s`` as that margin falls to
   ``stop_margin`` (the uncertainty of an identified damping falls as one over the square root of the
   number of cycles, Au 2014, and the boundary is where it matters).
4. **Hold.** When the guard leaves no step of ``min_step_mps``, the dwell at the last speed is extended by
   ``extension_s`` (a longer record narrows the interval), at most ``max_extensions`` times.
5. **Stop** when the predicted margin is below ``stop_margin``, or the 90 % interval of ``U_p`` is narrower
   than ``narrow_half_width`` of it on each side, or the hold is exhausted, or the next dwell would pass
   ``max_minutes_per_angle`` or the tunnel's top speed.

The plan knows nothing of the model's flutter speed: it sees only the predictions. Every decision carries a
sentence saying why, for the plan table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

from tunnel_sim.config import ConfigError

__all__ = [
    "ClearancePlanConfig",
    "FlownDwell",
    "MethodPrediction",
    "Decision",
    "next_action",
    "PREDICTION_METHODS",
    "AIRWORTHINESS_FRACTION",
]

PREDICTION_METHODS = ("zimmerman_weissenburger", "arma_jury", "noiray_envelope")
"""The methods of ``analysis.prediction`` the plan reads by default, in the order it prefers their flutter
speed (the envelope test last: it sees a crossing only once a flown dwell is an LCO, and then the margin is
negative). The damping extrapolation is left out: the critical mode's damping first rises with speed and only
then falls, so a curve through the low dwells crosses zero far too early and one through the middle ones far
too late (+4 to +70 % on the model's exact roots); it is still predicted and reported, only not steered by."""


AIRWORTHINESS_FRACTION = 1.0 / 1.15
"""The default guard fraction: the airworthiness rules' flutter margin (freedom from flutter up to 1.15 times
the design dive speed, e.g. CS/FAR 25.629), so the plan flies at most the lower bound divided by 1.15."""


@dataclass(frozen=True)
class ClearancePlanConfig:
    """Parameters of the clearance plan (TOML table ``[clearance]``, see :mod:`.settings`).

    Attributes
    ----------
    start_speed_mps : float
        First dwell of every angle, m/s (inside the envelope cleared by analysis before the test).
    blind_step_mps : float
        Step while no method gives a lower bound yet, m/s.
    blind_dwells : int
        Most dwells flown without a lower bound; then the plan stops.
    bound_fraction : float
        The next speed is never above this fraction of the lowest current 90 % lower bound (default 1 / 1.15,
        :data:`AIRWORTHINESS_FRACTION`).
    step_gain : float
        The step is this fraction of the distance to the predicted flutter speed.
    min_step_mps, max_step_mps : float
        Smallest and largest step, m/s.
    speed_resolution_mps : float
        Speeds are rounded down to a multiple of this, m/s.
    dwell_s : float
        Dwell far from the boundary, s.
    max_dwell_s : float
        Dwell at the stop margin, s.
    near_margin : float
        Predicted margin below which dwells lengthen.
    stop_margin : float
        The plan stops when the predicted margin falls below this (0.05: 5 %).
    narrow_half_width : float
        The plan stops when the 90 % interval's half-width is below this fraction of the prediction.
    extension_s : float
        Extra time of a held dwell, s.
    max_extensions : int
        Most extensions of one dwell.
    max_minutes_per_angle : float
        Simulated time budget of one angle's dwells, min.
    methods : tuple of str
        The prediction methods read (guard: the lowest of their lower bounds; prediction: the first with a
        crossing).
    """

    start_speed_mps: float = 16.0
    blind_step_mps: float = 4.0
    blind_dwells: int = 5
    bound_fraction: float = AIRWORTHINESS_FRACTION
    step_gain: float = 0.5
    min_step_mps: float = 0.5
    max_step_mps: float = 4.0
    speed_resolution_mps: float = 0.5
    dwell_s: float = 30.0
    max_dwell_s: float = 90.0
    near_margin: float = 0.20
    stop_margin: float = 0.05
    narrow_half_width: float = 0.02
    extension_s: float = 30.0
    max_extensions: int = 2
    max_minutes_per_angle: float = 30.0
    methods: tuple[str, ...] = field(default=PREDICTION_METHODS)

    def __post_init__(self) -> None:
        methods = self.methods
        if isinstance(methods, str):
            methods = tuple(m.strip() for m in methods.split(",") if m.strip())
        if not isinstance(methods, (list, tuple)) or not methods or not all(isinstance(m, str) for m in methods):
            raise ConfigError("clearance.methods", f"expected a non-empty list of method names, got {methods!r}")
        object.__setattr__(self, "methods", tuple(methods))
        positive = ("start_speed_mps", "blind_step_mps", "min_step_mps", "max_step_mps", "speed_resolution_mps",
                    "dwell_s", "max_dwell_s", "extension_s", "max_minutes_per_angle")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"clearance.{name}", f"must be a positive number, got {v!r}")
        for name in ("bound_fraction", "step_gain", "near_margin", "stop_margin", "narrow_half_width"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 < v <= 1):
                raise ConfigError(f"clearance.{name}", f"must be in (0, 1], got {v!r}")
        for name in ("blind_dwells", "max_extensions"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ConfigError(f"clearance.{name}", f"must be a whole number >= 0, got {v!r}")
        if self.blind_dwells < 1:
            raise ConfigError("clearance.blind_dwells", "must be at least 1 (the first dwell is blind)")
        if self.min_step_mps > self.max_step_mps:
            raise ConfigError("clearance.min_step_mps", f"{self.min_step_mps} is above max_step_mps {self.max_step_mps}")
        if self.dwell_s > self.max_dwell_s:
            raise ConfigError("clearance.dwell_s", f"{self.dwell_s} s is above max_dwell_s {self.max_dwell_s} s")
        if self.stop_margin >= self.near_margin:
            raise ConfigError("clearance.stop_margin", f"{self.stop_margin} must be below near_margin {self.near_margin}")


@dataclass(frozen=True)
class FlownDwell:
    """A dwell flown at one angle: speed (m/s), its total duration (s) and how often it was extended."""

    speed_mps: float
    duration_s: float
    extensions: int = 0


@dataclass(frozen=True)
class MethodPrediction:
    """What the plan reads of one method's prediction (``analysis.prediction.FlutterPrediction``), m/s."""

    method: str
    flutter_speed_mps: float | None
    interval_90_mps: tuple[float, float] | None
    lower_bound_90_mps: float | None
    note: str = ""


@dataclass(frozen=True)
class Decision:
    """The next action of the plan and why.

    Attributes
    ----------
    action : str
        ``"dwell"`` (fly ``speed_mps`` for ``dwell_s``), ``"extend"`` (stay at the last speed ``dwell_s``
        longer) or ``"stop"`` (this angle is done).
    speed_mps : float or None
        The dwell's speed, m/s (None for stop).
    dwell_s : float
        Its duration, s (0 for stop).
    reason : str
        One sentence for the plan table.
    predicted_mps : float or None
        The predicted flutter speed the decision used, m/s.
    method : str or None
        The method it came from.
    lower_bound_mps : float or None
        The guard's lower bound (the lowest of the methods'), m/s.
    cap_mps : float or None
        ``bound_fraction`` times that bound: the highest speed allowed, m/s.
    margin : float or None
        The predicted margin at the last speed flown, ``(U_p - U_last) / U_p`` (from the bound when no method
        sees a crossing).
    """

    action: str
    speed_mps: float | None
    dwell_s: float
    reason: str
    predicted_mps: float | None = None
    method: str | None = None
    lower_bound_mps: float | None = None
    cap_mps: float | None = None
    margin: float | None = None


def _finite(x: float | None) -> bool:
    return x is not None and isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def _round_down(u: float, resolution: float) -> float:
    return math.floor(u / resolution + 1e-9) * resolution


def _dwell_length(cfg: ClearancePlanConfig, margin_next: float | None) -> float:
    if margin_next is None or margin_next >= cfg.near_margin:
        return cfg.dwell_s
    x = (cfg.near_margin - margin_next) / (cfg.near_margin - cfg.stop_margin)
    return cfg.dwell_s + (cfg.max_dwell_s - cfg.dwell_s) * min(1.0, max(0.0, x))


def next_action(cfg: ClearancePlanConfig, dwells: Sequence[FlownDwell], predictions: Sequence[MethodPrediction],
                speed_max_mps: float = math.inf) -> Decision:
    """The plan's next action at one angle (see the module docstring for the rules).

    Parameters
    ----------
    cfg : ClearancePlanConfig
    dwells : sequence of FlownDwell
        The dwells flown at this angle, in order (the last one is the current speed).
    predictions : sequence of MethodPrediction
        The latest predictions from those dwells (methods not in ``cfg.methods`` are ignored).
    speed_max_mps : float
        The tunnel's top speed, m/s.

    Returns
    -------
    Decision
    """
    budget_s = 60.0 * cfg.max_minutes_per_angle
    used_s = sum(d.duration_s for d in dwells)
    if not dwells:
        return Decision("dwell", min(cfg.start_speed_mps, speed_max_mps), cfg.dwell_s,
                        f"first dwell at the start speed {cfg.start_speed_mps:g} m/s (no prediction yet)")
    last = dwells[-1]
    u_last = last.speed_mps
    used = {p.method: p for p in predictions if p.method in cfg.methods}
    top = max(d.speed_mps for d in dwells)
    # a method's lower bound guards the next step when it comes with a crossing, or (no crossing) when it
    # says more than the dwells flown: a bound at the highest dwell flown is demonstrated stability, not a
    # prediction of the boundary
    bounds = [(p.lower_bound_90_mps, m) for m, p in used.items() if _finite(p.lower_bound_90_mps)
              and (_finite(p.flutter_speed_mps) or p.lower_bound_90_mps > top + 1e-6)]  # type: ignore[operator]
    crossing = next((used[m] for m in cfg.methods if m in used and _finite(used[m].flutter_speed_mps)), None)
    if not bounds:
        if len(dwells) >= cfg.blind_dwells:
            notes = "; ".join(f"{p.method}: {p.note}" for p in used.values() if p.note) or "no prediction"
            return Decision("stop", None, 0.0, f"no method gives a 90 % lower bound after {len(dwells)} dwells "
                                               f"({notes}): the plan does not go on without one")
        u_next = _round_down(u_last + cfg.blind_step_mps, cfg.speed_resolution_mps)
        if u_next > speed_max_mps:
            return Decision("stop", None, 0.0, f"the next blind step {u_next:g} m/s is above the tunnel's top speed")
        if used_s + cfg.dwell_s > budget_s:
            return Decision("stop", None, 0.0, f"the next dwell would pass the {cfg.max_minutes_per_angle:g} min budget")
        return Decision("dwell", u_next, cfg.dwell_s,
                        f"blind build-up: no lower bound yet ({len(dwells)} of at most {cfg.blind_dwells} dwells), "
                        f"step {cfg.blind_step_mps:g} m/s")
    bound, bound_method = min(bounds)
    cap = cfg.bound_fraction * bound
    if crossing is not None:
        u_p = float(crossing.flutter_speed_mps)  # type: ignore[arg-type]
        method: str | None = crossing.method
        what = f"{crossing.method} predicts {u_p:.2f} m/s"
    else:
        u_p = float(bound)
        method = None
        what = f"no method sees a crossing; the lowest 90 % lower bound ({bound_method}) is {bound:.2f} m/s"
    margin = (u_p - u_last) / u_p
    facts = dict(predicted_mps=u_p if crossing is not None else None, method=method, lower_bound_mps=float(bound),
                 cap_mps=cap, margin=margin)
    if margin < cfg.stop_margin:
        return Decision("stop", None, 0.0, f"{what}: margin {100 * margin:.1f} % at {u_last:g} m/s is below "
                                           f"{100 * cfg.stop_margin:g} %", **facts)
    if crossing is not None and crossing.interval_90_mps is not None:
        lo, hi = crossing.interval_90_mps
        half = 0.5 * (hi - lo)
        if math.isfinite(half) and half <= cfg.narrow_half_width * u_p:
            return Decision("stop", None, 0.0, f"{what}, 90 % interval [{lo:.2f}, {hi:.2f}] m/s: half-width "
                                               f"{100 * half / u_p:.1f} % is within {100 * cfg.narrow_half_width:g} %",
                            **facts)
    step = min(cfg.max_step_mps, max(cfg.min_step_mps, cfg.step_gain * (u_p - u_last)))
    u_next = _round_down(min(u_last + step, cap, speed_max_mps), cfg.speed_resolution_mps)
    if u_next - u_last < cfg.min_step_mps - 1e-9:
        if last.extensions >= cfg.max_extensions:
            return Decision("stop", None, 0.0, f"{what}; the guard {cfg.bound_fraction:g} x {bound:.2f} = "
                                               f"{cap:.2f} m/s leaves no step of {cfg.min_step_mps:g} m/s and the "
                                               f"dwell at {u_last:g} m/s was extended {last.extensions} times",
                            **facts)
        if used_s + cfg.extension_s > budget_s:
            return Decision("stop", None, 0.0, f"{what}; the guard leaves no step and an extension would pass the "
                                               f"{cfg.max_minutes_per_angle:g} min budget", **facts)
        return Decision("extend", u_last, cfg.extension_s,
                        f"{what}; the guard {cfg.bound_fraction:g} x {bound:.2f} = {cap:.2f} m/s leaves no step of "
                        f"{cfg.min_step_mps:g} m/s: a longer record at {u_last:g} m/s", **facts)
    dwell = _dwell_length(cfg, (u_p - u_next) / u_p)
    if used_s + dwell > budget_s:
        return Decision("stop", None, 0.0, f"{what}; the next dwell ({dwell:.0f} s at {u_next:g} m/s) would pass "
                                           f"the {cfg.max_minutes_per_angle:g} min budget", **facts)
    limited = "the guard" if cap < u_last + step else "the tunnel's top speed" if speed_max_mps < u_last + step \
        else "the step rule"
    return Decision("dwell", u_next, dwell,
                    f"{what}, margin {100 * margin:.1f} %; step {u_next - u_last:g} m/s set by {limited} "
                    f"(cap {cap:.2f} m/s), dwell {dwell:.0f} s", **facts)
