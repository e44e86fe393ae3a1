"""The clearance plan's decision rules (pure), with a deterministic predictor defined here as a test double of
``analysis.prediction.predict_flutter`` (it returns what a method would, from the dwells flown)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tunnel_sim.campaign.clearance.planner import (ClearancePlanConfig, FlownDwell, MethodPrediction,
                                                   next_action)
from tunnel_sim.campaign.clearance.settings import clearance_config_from_dict, load_clearance_config
from tunnel_sim.config import ConfigError

CFG = ClearancePlanConfig(bound_fraction=0.95)
"""The rules' numbers below are worked out for a guard of 0.95 (the rules are the same for any fraction)."""
ZW = "zimmerman_weissenburger"


def zw(u_p: float | None, lo: float, hi: float | None = None, bound: float | None = None) -> MethodPrediction:
    interval = None if u_p is None else (lo, hi if hi is not None else 2 * u_p - lo)
    return MethodPrediction(ZW, u_p, interval, bound if bound is not None else lo)


def flown(*speeds: float, duration_s: float = 30.0) -> list[FlownDwell]:
    return [FlownDwell(u, duration_s) for u in speeds]


class DoublePredictor:
    """A method that sees a flutter speed ``u_f`` with an interval whose half-width shrinks as the dwells come
    close to it: half = spread * (u_f - highest) / u_f + floor, times a fixed bias (deterministic)."""

    def __init__(self, u_f: float, bias: float = 0.0, spread: float = 0.5, floor: float = 0.01,
                 min_dwells: int = 3) -> None:
        self.u_f, self.bias, self.spread, self.floor, self.min_dwells = u_f, bias, spread, floor, min_dwells

    def __call__(self, dwells: list[FlownDwell]) -> list[MethodPrediction]:
        if len(dwells) < self.min_dwells:
            return [MethodPrediction(ZW, None, None, None, f"not enough dwells ({len(dwells)})")]
        top = max(d.speed_mps for d in dwells)
        u_p = self.u_f * (1 + self.bias)
        half = u_p * (self.spread * max(0.0, self.u_f - top) / self.u_f + self.floor)
        return [MethodPrediction(ZW, u_p, (u_p - half, u_p + half), u_p - 0.8 * half)]


def fly(cfg: ClearancePlanConfig, predictor, speed_max_mps: float = 60.0, limit: int = 60):
    dwells: list[FlownDwell] = []
    decisions = []
    for _ in range(limit):
        d = next_action(cfg, dwells, predictor(dwells), speed_max_mps)
        decisions.append(d)
        if d.action == "stop":
            return dwells, decisions
        if d.action == "extend":
            last = dwells[-1]
            dwells[-1] = FlownDwell(last.speed_mps, last.duration_s + d.dwell_s, last.extensions + 1)
        else:
            dwells.append(FlownDwell(d.speed_mps, d.dwell_s))
    raise AssertionError("the plan did not stop")


def test_first_dwell_is_the_start_speed():
    d = next_action(CFG, [], [])
    assert (d.action, d.speed_mps, d.dwell_s) == ("dwell", CFG.start_speed_mps, CFG.dwell_s)


def test_blind_build_up_then_stop_without_a_bound():
    none = [MethodPrediction(ZW, None, None, None, "not enough dwells")]
    speeds = [CFG.start_speed_mps]
    for _ in range(CFG.blind_dwells - 1):
        d = next_action(CFG, flown(*speeds), none)
        assert d.action == "dwell" and d.speed_mps == pytest.approx(speeds[-1] + CFG.blind_step_mps)
        speeds.append(d.speed_mps)
    d = next_action(CFG, flown(*speeds), none)
    assert d.action == "stop" and "no method gives a 90 % lower bound" in d.reason and "not enough dwells" in d.reason


def test_never_above_the_fraction_of_the_lowest_lower_bound():
    rng = np.random.default_rng(7)
    for _ in range(2000):
        speeds = np.sort(rng.uniform(10, 40, rng.integers(1, 8)))
        preds = []
        for m in ("zimmerman_weissenburger", "arma_jury", "damping_extrapolation", "noiray_envelope"):
            lb = float(rng.uniform(15, 60))
            u = float(lb + rng.uniform(0, 10)) if rng.random() < 0.7 else None
            preds.append(MethodPrediction(m, u, None if u is None else (lb, 2 * u - lb), lb))
        d = next_action(CFG, flown(*speeds), preds)
        guards = [p.lower_bound_90_mps for p in preds if p.method in CFG.methods
                  and (p.flutter_speed_mps is not None or p.lower_bound_90_mps > speeds[-1])]
        if not guards:
            assert d.action != "dwell" or "blind" in d.reason
            continue
        lowest = min(guards)
        if d.action == "dwell":
            assert d.speed_mps <= CFG.bound_fraction * lowest + 1e-9
            assert d.speed_mps > speeds[-1]
            assert d.speed_mps / CFG.speed_resolution_mps == pytest.approx(round(d.speed_mps / CFG.speed_resolution_mps))
        if d.action == "extend":
            res = CFG.speed_resolution_mps
            allowed = math.floor(CFG.bound_fraction * lowest / res + 1e-9) * res
            assert d.speed_mps == speeds[-1] and allowed < speeds[-1] + CFG.min_step_mps


def test_the_damping_extrapolation_does_not_steer_by_default():
    assert "damping_extrapolation" not in ClearancePlanConfig().methods
    low = MethodPrediction("damping_extrapolation", 30.0, (29.0, 31.0), 29.0)
    d = next_action(CFG, flown(20, 24, 28), [zw(50.0, 45.0), low])
    assert d.action == "dwell" and d.lower_bound_mps == 45.0


def test_methods_outside_the_list_are_not_read():
    cfg = dataclasses.replace(CFG, methods=(ZW,))
    preds = [zw(50.0, 45.0), MethodPrediction("arma_jury", 30.0, (29.0, 31.0), 29.0)]
    d = next_action(cfg, flown(20, 24, 28), preds)
    assert d.action == "dwell" and d.lower_bound_mps == 45.0


def test_steps_shrink_and_dwells_lengthen_as_the_margin_shrinks():
    steps, lengths = [], []
    for top in (24.0, 32.0, 36.0, 38.0):
        d = next_action(CFG, flown(16, 20, top), [zw(40.0, 30.0, 50.0, bound=42.0)])
        assert d.action == "dwell"
        steps.append(d.speed_mps - top)
        lengths.append(d.dwell_s)
    assert steps == sorted(steps, reverse=True) and steps[0] == CFG.max_step_mps and steps[-1] < steps[0]
    assert lengths == sorted(lengths) and lengths[0] == CFG.dwell_s and lengths[-1] > CFG.dwell_s
    assert lengths[-1] <= CFG.max_dwell_s


def test_stops_below_the_stop_margin():
    d = next_action(CFG, flown(30, 36, 38.5), [zw(40.0, 30.0)])
    assert d.action == "stop" and d.margin == pytest.approx(1.5 / 40) and "below 5 %" in d.reason


def test_stops_when_the_interval_is_narrow():
    d = next_action(CFG, flown(20, 24, 28), [zw(40.0, 39.5, 40.5)])
    assert d.action == "stop" and "half-width" in d.reason


def test_holds_by_extending_then_stops():
    # the bound keeps the plan where it is: the dwell is extended max_extensions times, then the plan stops
    pred = [zw(45.0, 30.0, 60.0, bound=29.0)]  # cap 27.55: below the last speed
    dwells = flown(20, 24, 28)
    for k in range(CFG.max_extensions):
        d = next_action(CFG, dwells, pred)
        assert d.action == "extend" and d.speed_mps == 28 and d.dwell_s == CFG.extension_s
        dwells[-1] = FlownDwell(28, dwells[-1].duration_s + d.dwell_s, k + 1)
    d = next_action(CFG, dwells, pred)
    assert d.action == "stop" and "extended" in d.reason


def test_budget_and_tunnel_limit():
    cfg = dataclasses.replace(CFG, max_minutes_per_angle=2.0)
    d = next_action(cfg, flown(16, 20, 24, duration_s=40.0), [zw(60.0, 50.0, 70.0)])
    assert d.action == "stop" and "budget" in d.reason
    d = next_action(CFG, flown(40, 44, 48), [zw(80.0, 70.0, 90.0)], speed_max_mps=50.0)
    assert d.action == "dwell" and d.speed_mps == 50.0


def test_without_a_crossing_the_bound_is_the_margin():
    pred = [MethodPrediction(ZW, None, None, 50.0, "no crossing")]
    d = next_action(CFG, flown(20, 24, 28), pred)
    assert d.action == "dwell" and d.predicted_mps is None and d.margin == pytest.approx(22 / 50)
    assert d.speed_mps == 32.0


def test_a_bound_at_the_dwells_flown_without_a_crossing_is_not_a_guard():
    demonstrated = [MethodPrediction(ZW, None, None, 28.0, "no crossing: stable up to 28 m/s")]
    d = next_action(CFG, flown(20, 24, 28), demonstrated)
    assert d.action == "dwell" and d.speed_mps == 32.0 and "blind" in d.reason
    d = next_action(CFG, flown(16, 20, 24, 28, 32), demonstrated)
    assert d.action == "stop" and "no crossing: stable up to 28" in d.reason
    # with a crossing, a bound below the dwells flown holds the plan where it is
    d = next_action(CFG, flown(20, 24, 28), [zw(30.0, 26.0, 34.0)])
    assert d.action == "extend"


@pytest.mark.parametrize("u_f, bias", [(40.0, 0.0), (40.0, 0.03), (40.0, -0.03), (30.0, 0.0), (55.0, 0.02)])
def test_closed_loop_with_the_double_never_reaches_its_flutter_speed(u_f, bias):
    dwells, decisions = fly(CFG, DoublePredictor(u_f, bias))
    top = max(d.speed_mps for d in dwells)
    assert top < u_f, [d.reason for d in decisions]
    assert decisions[-1].action == "stop"
    # it got close: within the stop margin of the prediction, or the interval became narrow, or the guard held it
    assert top > 0.8 * u_f, [d.reason for d in decisions]
    assert sum(d.duration_s for d in dwells) <= 60 * CFG.max_minutes_per_angle


def test_the_default_guard_is_the_airworthiness_margin_and_holds_in_the_closed_loop():
    default = ClearancePlanConfig()
    assert default.bound_fraction == pytest.approx(1 / 1.15)
    for u_f, bias in ((40.0, 0.0), (40.0, 0.05), (30.0, -0.03)):
        dwells, decisions = fly(default, DoublePredictor(u_f, bias))
        top = max(d.speed_mps for d in dwells)
        assert 0.7 * u_f < top < u_f / 1.15 * (1 + bias) + 1e-9, [d.reason for d in decisions]


def test_config_from_toml(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[clearance]\nstart_speed_mps = 20\nmethods = ["arma_jury"]\nmax_extensions = 1\n')
    cfg = load_clearance_config(p)
    assert cfg.start_speed_mps == 20.0 and cfg.methods == ("arma_jury",) and cfg.max_extensions == 1
    assert load_clearance_config(None) == ClearancePlanConfig()
    p.write_text('[clearance]\nbound_fraction = 0.95\n')
    assert load_clearance_config(p).bound_fraction == 0.95
    for text, key in (('[clearance]\nbogus = 1\n', "clearance.bogus"),
                      ('[clearance]\nbound_fraction = 1.5\n', "clearance.bound_fraction"),
                      ('[clearance]\ndwell_s = "long"\n', "clearance.dwell_s"),
                      ('[clearance]\nmethods = 3\n', "clearance.methods"),
                      ('[other]\nx = 1\n', str(p)),
                      ('[clearance\n', str(p))):
        p.write_text(text)
        with pytest.raises(ConfigError) as err:
            load_clearance_config(p)
        assert err.value.key == key
    with pytest.raises(ConfigError):
        clearance_config_from_dict({"stop_margin": 0.3})
    assert math.isfinite(ClearancePlanConfig().max_dwell_s)
