"""The rig's interlocks through a real node on loopback Zenoh: the latched emergency stop and its brake, the
reset, ``stop`` zeroing the set point, the angle interlock and the mount's slew, and the answers to bad
parameters. Truth is independent of the code under test: the configured deceleration and slew rate against
the slopes measured in the published truth and state messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

from daq import wire
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.config import ConfigError, MountConfig, SimConfig, TunnelConfig
from tunnel_sim.config_toml import config_from_dict
from tunnel_sim.node.commands import parse_script

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from support.waiting import wait_until  # noqa: E402
from test_node_e2e import Collector, NodeThread, client_session, cmd, e2e_cfg  # noqa: E402


@pytest.fixture(scope="module")
def base_setup():
    return build_setup(SimConfig())


def _interlock_cfg(brake_mps2: float = 3.0, slew_deg_per_s: float = 2.0, alpha_speed_mps: float = 10.0) -> SimConfig:
    cfg = e2e_cfg(fan_tau_s=0.0)
    tunnel = TunnelConfig(**{**cfg.tunnel.__dict__, "estop_deceleration_mps2": brake_mps2})
    mount = MountConfig(slew_rate_deg_per_s=slew_deg_per_s, alpha_change_max_speed_mps=alpha_speed_mps)
    return cfg.replace(tunnel=tunnel, mount=mount)


def _refused_by(reply: dict, interlock: str | None) -> bool:
    return reply["ok"] is False and wire.refusing_interlock(reply["error"]) == interlock


def test_emergency_stop_latches_brakes_at_the_configured_rate_and_needs_a_reset(base_setup):
    ep, rig = free_tcp_endpoint(), "ilkestop"
    brake = 3.0
    cfg = _interlock_cfg(brake_mps2=brake)
    node = NodeThread(base_setup, cfg, ep, rig, fast=True)
    client = client_session(ep)
    col = Collector(client, rig)
    node.start()
    try:
        assert cmd(client, rig, "set_speed", speed_mps=30.0)["ok"]
        started = cmd(client, rig, "start")["state"]
        st = node.wait_block(client, after=started["block_index"] + 2)
        assert st["speed_mps"] == pytest.approx(30.0)
        estop = cmd(client, rig, "emergency_stop")
        assert estop["ok"]
        s = estop["state"]
        assert s["estop_latched"] is True and "emergency_stop by the operator" in s["estop_cause"]
        assert s["speed_set_mps"] == 0.0 and s["run_state"] == "stopped" and "emergency_stop" in s["interlocks_active"]
        # every motion command is refused, naming the interlock; a second e-stop is accepted, the cause kept
        for action, params in (("start", {}), ("set_speed", {"speed_mps": 10.0}), ("set_alpha", {"alpha_deg": 1.0}),
                               ("calibrate_accelerometer", {"amplitude_m": 1e-3, "frequency_hz": 10.0}),
                               ("calibrate_strain", {"tip_deflection_m": 1e-3})):
            r = cmd(client, rig, action, **params)
            assert _refused_by(r, "emergency_stop"), (action, r)
            assert r["error"].startswith(f"refused: {action}: interlock emergency_stop: the emergency stop is latched")
        again = cmd(client, rig, "emergency_stop")
        assert again["ok"] and again["state"]["estop_cause"] == s["estop_cause"]
        # reset while the fan is still braking: refused by its own interlock
        early = cmd(client, rig, "reset")
        assert _refused_by(early, "fan_turning") and "still braking" in early["error"], early
        # once it has stopped, reset clears the latch; a second reset has nothing to reset
        wait_until(lambda: cmd(client, rig, "status")["state"]["speed_mps"] < cfg.tunnel.speed_min_running_mps, 60,
                   describe="the fan below the running speed")
        done = cmd(client, rig, "reset")
        assert done["ok"] and done["state"]["estop_latched"] is False and done["state"]["estop_cause"] is None
        nothing = cmd(client, rig, "reset")
        assert _refused_by(nothing, None) and nothing["error"] == "refused: reset: nothing is latched (no emergency stop to reset)"
        # after the reset the rig moves again, from a zero set point; stop zeroes the set point too
        restarted = cmd(client, rig, "start")
        assert restarted["ok"] and restarted["state"]["speed_set_mps"] == 0.0
        assert cmd(client, rig, "set_speed", speed_mps=20.0)["ok"]
        stopped = cmd(client, rig, "stop")
        assert stopped["ok"] and stopped["state"]["speed_set_mps"] == 0.0
        again_started = cmd(client, rig, "start")
        assert again_started["ok"] and again_started["state"]["speed_set_mps"] == 0.0
        assert cmd(client, rig, "end_run")["ok"]
        node.join()
        assert col.wait_run_end()
        col.wait_received(node.node.sent)
        # The recording side: the alarm and reset events, and the latch in the published states.
        events = col.events()
        alarms = [json.loads(e.payload_json) for e in events if e.kind == wire.EventKind.ALARM]
        assert alarms[0]["latched"] is True and alarms[0]["interlock"] == "emergency_stop"
        assert alarms[0]["cause"] == s["estop_cause"] and alarms[0]["deceleration_mps2"] == brake
        assert alarms[-1]["reason"] == "reset" and alarms[-1]["latched"] is False
        t_estop = next(e.t_s for e in events if e.kind == wire.EventKind.ALARM)
        t_reset = [e.t_s for e in events if e.kind == wire.EventKind.ALARM][-1]
        states = col.decoded(wire.state_key(rig))
        latched = [x for x in states if t_estop <= x.t_s < t_reset]
        assert latched and all(x.estop_latched and x.estop_cause == s["estop_cause"] for x in latched)
        assert not any(x.estop_latched for x in states if x.t_s < t_estop or x.t_s >= t_reset)
        # The brake: the truth speed falls linearly at the configured deceleration, to zero.
        truth = col.decoded(wire.truth_key(rig))
        t = np.concatenate([x.t0_s + x.sample_period_s * np.arange(len(x.speed_mps)) for x in truth])
        u = np.concatenate([np.asarray(x.speed_mps) for x in truth])
        ramp = (t >= t_estop + 0.05) & (u > 1.0) & (t < t_reset)
        slope = np.polyfit(t[ramp], u[ramp], 1)[0]
        assert slope == pytest.approx(-brake, rel=1e-3), slope
        assert ramp.sum() > 100 and np.all(np.diff(u[ramp]) <= 0.0)
        assert u[(t > t_estop + 30.0 / brake + 0.2) & (t < t_reset)].max(initial=0.0) == 0.0
    finally:
        node.close()
        client.close()


def test_angle_interlock_and_the_mount_slew(base_setup):
    ep, rig = free_tcp_endpoint(), "ilkalpha"
    slew, limit = 2.0, 10.0
    cfg = _interlock_cfg(slew_deg_per_s=slew, alpha_speed_mps=limit)
    # the angle, the speed and start at the same boundary (a script: a fast node would finish the slew between
    # three commands sent over Zenoh)
    script = parse_script([{"t_s": 0.0, "action": "set_alpha", "alpha_deg": 2.0},
                           {"t_s": 0.0, "action": "set_speed", "speed_mps": 30.0}, {"t_s": 0.0, "action": "start"}])
    node = NodeThread(base_setup, cfg, ep, rig, fast=True, script=script)
    client = client_session(ep)
    col = Collector(client, rig)
    node.start()
    try:
        # wait until the mount is in position and the fan at the set point
        st = wait_until(lambda: (s := cmd(client, rig, "status")["state"])["alpha_deg"] == 2.0 and s["speed_mps"] > 29.0 and s,
                        60, describe="the mount at 2 deg and the fan at 30 m/s")
        assert "mount_moving" not in st["interlocks_active"]
        refused = cmd(client, rig, "set_alpha", alpha_deg=1.0)
        assert _refused_by(refused, "alpha_speed") and "above 10 m/s" in refused["error"], refused
        # the same angle again is no change: accepted at speed
        assert cmd(client, rig, "set_alpha", alpha_deg=2.0)["ok"]
        # below the limit (the set point too) the angle may change again
        assert cmd(client, rig, "set_speed", speed_mps=8.0)["ok"]
        wait_until(lambda: cmd(client, rig, "status")["state"]["speed_mps"] <= limit, 60, describe="the fan at 8 m/s")
        assert cmd(client, rig, "set_alpha", alpha_deg=1.0)["ok"]
        wait_until(lambda: cmd(client, rig, "status")["state"]["alpha_deg"] == 1.0, 60, describe="the mount at 1 deg")
        assert cmd(client, rig, "end_run")["ok"]
        node.join()
        assert col.wait_run_end()
        col.wait_received(node.node.sent)
        states = col.decoded(wire.state_key(rig))
        t = np.array([x.t_s for x in states])
        a = np.array([x.alpha_deg for x in states])
        u = np.array([x.speed_mps for x in states])
        t_in_place = t[np.argmax(a >= 2.0)]
        rising = (a > 0.05) & (a < 1.95) & (t < t_in_place)
        assert rising.sum() >= 5
        assert np.polyfit(t[rising], a[rising], 1)[0] == pytest.approx(slew, rel=1e-6)
        assert t_in_place == pytest.approx(2.0 / slew, abs=t[1] - t[0])  # 2 deg at the slew rate, to a state period
        # the way back, 2 -> 1 deg, at the same rate
        falling = (a < 1.95) & (a > 1.05) & (t > t_in_place)
        assert falling.sum() >= 3 and np.polyfit(t[falling], a[falling], 1)[0] == pytest.approx(-slew, rel=1e-6)
        # while the mount turned the fan was held at the interlock's speed; afterwards it reached the set point
        turning = (a < 2.0) & (t < t_in_place)
        assert u[turning].max() <= limit + 1e-9 and u[turning].max() == pytest.approx(limit)
        # (the truth's speed: one state per block may miss the short stretch at 30 m/s before set_speed 8 acts)
        u_truth = np.concatenate([np.asarray(x.speed_mps) for x in col.decoded(wire.truth_key(rig))])
        assert u_truth.max() == pytest.approx(30.0)
        commands = [json.loads(e.payload_json) for e in col.events() if e.kind == wire.EventKind.COMMAND]
        assert [c["action"] for c in commands if c["ok"]][:3] == ["set_alpha", "set_speed", "start"]
        assert [c["action"] for c in commands if not c["ok"]] == ["set_alpha"]
        assert "interlock alpha_speed" in next(c["error"] for c in commands if not c["ok"])
    finally:
        node.close()
        client.close()


def test_bad_parameters_get_clear_answers(base_setup):
    ep, rig = free_tcp_endpoint(), "ilkparams"
    node = NodeThread(base_setup, _interlock_cfg(), ep, rig, fast=True)
    client = client_session(ep)
    Collector(client, rig)  # the node waits for its subscribers before it answers
    node.start()
    try:
        cases = [
            (b'{"action": "reset", "force": 1}', "invalid: action 'reset' takes no parameter 'force'; its parameters are none"),
            (b'{"action": "emergency_stop", "why": 1}', "invalid: action 'emergency_stop' takes no parameter 'why'"),
            (b'{"action": "set_speed"}', "invalid: action 'set_speed' needs speed_mps (tunnel speed set point, m/s)"),
            (b'{"action": "set_alpha", "alpha_deg": 1, "rate": 2}', "invalid: action 'set_alpha' takes no parameter 'rate'"),
            (b'{"action": "set_alpha", "alpha_deg": 9}', "refused: set_alpha: angle of attack 9 deg is outside the allowed range [0, 4] deg"),
            (b'{"action": "set_speed", "speed_mps": 61}', "refused: set_speed: tunnel speed 61 m/s is outside the allowed range [0, 60] m/s"),
            (b'{"action": "reset"}', "refused: reset: nothing is latched"),
        ]
        for raw, prefix in cases:
            r = cmd(client, rig, raw=raw)
            assert r["ok"] is False and r["error"].startswith(prefix), (raw, r)
        assert cmd(client, rig, "status")["state"]["estop_latched"] is False
    finally:
        node.close()
        client.close()


@pytest.mark.parametrize("section, key, value, message", [
    ("tunnel", "estop_deceleration_mps2", 0.0, "outside the allowed range (0.0, 1000.0]"),
    ("tunnel", "estop_deceleration_mps2", "fast", "expected a number"),
    ("mount", "slew_rate_deg_per_s", -1.0, "outside the allowed range (0.0, 100.0]"),
    ("mount", "alpha_change_max_speed_mps", 400.0, "outside the allowed range [0.0, 300.0]"),
])
def test_interlock_parameters_are_range_checked_from_toml(section, key, value, message):
    with pytest.raises(ConfigError, match=f"{section}.{key}") as err:
        config_from_dict({section: {key: value}})
    assert message in str(err.value)
    cfg = config_from_dict({"tunnel": {"estop_deceleration_mps2": 12.5}, "mount": {"slew_rate_deg_per_s": 0.5,
                                                                                   "alpha_change_max_speed_mps": 5.0}})
    assert (cfg.tunnel.estop_deceleration_mps2, cfg.mount.slew_rate_deg_per_s, cfg.mount.alpha_change_max_speed_mps) == \
        (12.5, 0.5, 5.0)
