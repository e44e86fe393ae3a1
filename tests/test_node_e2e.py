"""End-to-end tests of the tunnel node over real Zenoh sessions on loopback (random free ports, multicast off).

The node runs in a thread with its own session (listening); the test is a second session (connecting) that
subscribes to ``vwt/<rig>/**`` and queries the command and run keys, exactly as the recorder and
``tunnel-sim cmd`` do.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from daq import wire
from daq.wire.session import open_session, zenoh_config
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.commands.cmd import send_command
from tunnel_sim.config import InstrumentsConfig, MountConfig, NodeConfig, SimConfig
from tunnel_sim.node.commands import parse_script
from tunnel_sim.node.node import TunnelNode
from tunnel_sim.rig.simulation import RigSimulation
from tunnel_sim.rig.instruments import gauge_strain_from_modal, lsb_v, strain_from_quarter_bridge

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from support.waiting import wait_until  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def base_setup():
    return build_setup(SimConfig())


def e2e_cfg(fan_tau_s: float = 0.0, quiet: bool = False, turbulence: float = 0.005, **sections) -> SimConfig:
    cfg = SimConfig()
    inst = cfg.instruments
    if quiet:
        inst = InstrumentsConfig(
            accelerometer=dataclasses.replace(inst.accelerometer, noise_v_rms=0.0, highpass_hz=0.0),
            strain_gauge=dataclasses.replace(inst.strain_gauge, noise_v_rms=0.0, drift_v_per_s=0.0), daq=inst.daq)
    tunnel = dataclasses.replace(cfg.tunnel, fan_time_constant_s=fan_tau_s,
                                 turbulence=dataclasses.replace(cfg.tunnel.turbulence, intensity=turbulence))
    return cfg.replace(instruments=inst, tunnel=tunnel, **sections)


class Collector:
    """Every sample under ``vwt/<rig>/**``, in arrival order."""

    def __init__(self, session, rig: str) -> None:
        self.rig = rig
        self.msgs: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()
        self.sub = session.declare_subscriber(f"vwt/{rig}/**", self._on)

    def _on(self, sample) -> None:
        with self._lock:
            self.msgs.append((str(sample.key_expr), sample.payload.to_bytes()))

    def payloads(self, key: str) -> list[bytes]:
        with self._lock:
            return [p for k, p in self.msgs if k == key]

    def decoded(self, key: str):
        return [wire.decode(wire.message_class_for_key(key), p) for p in self.payloads(key)]

    def events(self):
        return self.decoded(wire.event_key(self.rig))

    def wait_run_end(self, timeout_s: float = 30.0) -> bool:
        return wait_until(lambda: any(e.kind == wire.EventKind.RUN_END for e in self.events()), timeout_s,
                          describe=f"the run_end event of rig {self.rig}")

    def wait_received(self, sent: list[tuple[str, bytes]], timeout_s: float = 30.0) -> None:
        """Wait until every message the node published (``TunnelNode.sent``) has arrived here."""
        expected: dict[str, int] = {}
        for key, _ in sent:
            expected[key] = expected.get(key, 0) + 1

        def missing() -> dict[str, int]:
            return {k: n - len(self.payloads(k)) for k, n in expected.items() if len(self.payloads(k)) < n}

        wait_until(lambda: not missing(), timeout_s, describe=f"every published message of rig {self.rig}",
                   value=lambda: {"missing per key": missing()})


class NodeThread:
    """A TunnelNode on its own listening session, run in a thread."""

    def __init__(self, setup, cfg: SimConfig, endpoint: str, rig: str, fast: bool, seed: int = 1,
                 zenoh_config_file: str | None = None, wait_subscriber_s: float = 10.0, **node_kwargs) -> None:
        self.session = open_session(zenoh_config(listen=[endpoint], config_file=zenoh_config_file))
        self.sim = RigSimulation(dataclasses.replace(setup, cfg=cfg), seed)
        node_kwargs.setdefault("keep_sent", True)  # what was published, to wait until it has all arrived
        self.node = TunnelNode(self.session, self.sim, rig=rig, fast=fast, wait_subscriber_s=wait_subscriber_s, **node_kwargs)
        self.summary: dict | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            self.summary = self.node.run()
        except BaseException as exc:  # surfaced by join()
            self.error = exc

    def start(self) -> "NodeThread":
        self.thread.start()
        return self

    def join(self, timeout_s: float = 60.0) -> dict:
        self.thread.join(timeout_s)
        assert not self.thread.is_alive(), "node did not finish"
        if self.error is not None:
            raise self.error
        return self.summary

    def wait_block(self, session, after: int, timeout_s: float = 30.0) -> dict:
        """The state of the first ``status`` reply whose ``block_index`` exceeds ``after`` (blocks stepped)."""
        def probe():
            reply = cmd(session, self.node.rig, "status")
            return reply is not None and reply["state"]["block_index"] > after and reply["state"]

        return wait_until(probe, timeout_s, describe=f"a status reply past block {after} of rig {self.node.rig}",
                          value=lambda: cmd(session, self.node.rig, "status"))

    def close(self) -> None:
        if self.thread.is_alive():
            self.node.stop_requested.set()
            self.thread.join(30)
        time.sleep(0.1)
        self.node.close()
        self.session.close()


def client_session(endpoint: str, config_file: str | None = None, user: tuple[str, str] | None = None):
    cfg = zenoh_config(connect=[endpoint], config_file=config_file)
    if config_file is not None:
        cfg.insert_json5("listen/endpoints", "[]")
    if user is not None:
        cfg.insert_json5("transport/auth/usrpwd", json.dumps({"user": user[0], "password": user[1]}))
    return open_session(cfg)


def cmd(session, rig: str, action: str | None = None, raw: bytes | None = None, timeout_s: float = 10.0, **params):
    payload = raw if raw is not None else wire.encode_command(action, **params)
    return send_command(session, rig, payload, timeout_s)


def assert_complete_in_order(col: Collector, rig: str, block_samples: int, fs: float) -> int:
    """Every sensor channel: sequences 0..n-1, t0 = k N / fs, N values, volts; returns n."""
    counts = []
    for ch in wire.SENSOR_NAMES:
        blocks = col.decoded(wire.sensor_key(rig, ch))
        assert [b.sequence for b in blocks] == list(range(len(blocks)))
        for b in blocks:
            assert len(b.values) == block_samples and b.unit == "V" and b.channel == ch
            assert b.t0_s == pytest.approx(b.sequence * block_samples / fs, abs=1e-12)
        counts.append(len(blocks))
    truth = col.decoded(wire.truth_key(rig))
    assert [t.sequence for t in truth] == list(range(len(truth)))
    states = col.decoded(wire.state_key(rig))
    assert [s.sequence for s in states] == list(range(len(states)))
    assert counts[0] == counts[1] == len(truth)
    return counts[0]


# ----------------------------------------------------------------------------------------------------------
def test_commands_round_trip_with_every_error_class(base_setup):
    ep, rig = free_tcp_endpoint(), "e2ecmd"
    cfg = e2e_cfg()
    node = NodeThread(base_setup, cfg, ep, rig, fast=True)
    client = client_session(ep)
    col = Collector(client, rig)
    node.start()
    try:
        ok = cmd(client, rig, "status")
        assert ok["ok"] and ok["state"]["run_state"] == "idle" and ok["state"]["clock"]["mode"] == "fast"
        cases = [
            (b"", "malformed"),
            (b"not json", "malformed"),
            (b"[1, 2]", "malformed"),
            (b'{"speed_mps": 3}', "malformed"),
            (b'{"action": "fly"}', "unknown"),
            (b'{"action": "set_speed"}', "invalid"),
            (b'{"action": "set_speed", "speed_mps": "fast"}', "invalid"),
            (b'{"action": "set_speed", "speed_mps": NaN}', "invalid"),
            (b'{"action": "set_alpha", "alpha_deg": Infinity}', "invalid"),
            (b'{"action": "start", "now": 1}', "invalid"),
            (wire.encode_command("set_speed", speed_mps=75.0), "refused: set_speed: tunnel speed 75"),
            (wire.encode_command("set_speed", speed_mps=-1.0), "refused"),
            (wire.encode_command("set_alpha", alpha_deg=6.0), "refused: set_alpha: angle of attack 6"),
            (wire.encode_command("stop"), "refused: stop: the tunnel is not running"),
            (wire.encode_command("calibrate_end"), "refused: calibrate_end: no calibration"),
        ]
        for raw, prefix in cases:
            reply = cmd(client, rig, raw=raw)
            assert reply["ok"] is False and reply["error"].startswith(prefix), (raw, reply)
        r = cmd(client, rig, "set_speed", speed_mps=20.0)
        assert r["ok"] and r["state"]["speed_set_mps"] == 20.0 and r["state"]["run_state"] == "idle"
        started = cmd(client, rig, "start")["state"]
        assert started["run_state"] == "running"
        assert cmd(client, rig, "start")["error"].startswith("refused: start: the tunnel is already running")
        assert cmd(client, rig, "calibrate_strain", tip_deflection_m=0.01)["error"].startswith("refused")
        # the angle interlock: 20 m/s is above mount.alpha_change_max_speed_mps (10 m/s by default)
        assert cmd(client, rig, "set_alpha", alpha_deg=1.5)["error"].startswith("refused: set_alpha: interlock alpha_speed")
        # The fan follows the set point in the first block stepped after the boundary at which start acted.
        st = node.wait_block(client, after=started["block_index"])
        assert st["speed_mps"] == pytest.approx(20.0) and st["run_state"] == "running"  # no fan lag in this config
        assert cmd(client, rig, "stop")["state"]["run_state"] == "stopped"
        assert cmd(client, rig, "emergency_stop")["ok"]
        end = cmd(client, rig, "end_run")
        assert end["ok"] and end["state"]["finished"]
        node.join()
        assert col.wait_run_end()
        col.wait_received(node.node.sent)
        n = assert_complete_in_order(col, rig, cfg.instruments.daq.block_samples, cfg.instruments.daq.sample_rate_hz)
        assert n >= 3
        events = col.events()
        assert [e.sequence for e in events] == list(range(len(events)))
        commands = [json.loads(e.payload_json) for e in events if e.kind == wire.EventKind.COMMAND]
        refused = [c for c in commands if not c["ok"]]
        assert len(refused) == len(cases) + 3  # every refused command is in the event log (status is not)
        accepted = [c["action"] for c in commands if c["ok"]]
        assert accepted == ["set_speed", "start", "stop", "emergency_stop", "end_run"]
        assert any(e.kind == wire.EventKind.ALARM and "emergency stop" in e.text for e in events)
        # The whole time the simulation was stepping: sensor values are finite volts within range.
        blocks = col.decoded(wire.sensor_key(rig, "strain"))
        assert all(np.all(np.isfinite(b.values)) and max(abs(v) for v in b.values) <= cfg.instruments.daq.range_v for b in blocks)
    finally:
        node.close()
        client.close()


def test_sensors_over_zenoh_match_the_truth(base_setup):
    """Accelerometer volts / sensitivity integrate to the truth displacement at the sensor; strain = truth."""
    ep, rig = free_tcp_endpoint(), "e2etruth"
    cfg = e2e_cfg(quiet=True, turbulence=0.01)
    script = parse_script([{"t_s": 0.0, "action": "set_alpha", "alpha_deg": 1.0},
                           {"t_s": 0.0, "action": "set_speed", "speed_mps": 25.0},
                           {"t_s": 0.0, "action": "start"}])
    node = NodeThread(base_setup, cfg, ep, rig, fast=True, duration_s=2.0, script=script)
    client = client_session(ep)
    col = Collector(client, rig)
    node.start()
    try:
        node.join()
        assert col.wait_run_end()
        col.wait_received(node.node.sent)
        daq, acc, sg = cfg.instruments.daq, cfg.instruments.accelerometer, cfg.instruments.strain_gauge
        n = assert_complete_in_order(col, rig, daq.block_samples, daq.sample_rate_hz)
        assert n == 20
        volts = {ch: np.concatenate([np.asarray(b.values, float) for b in col.decoded(wire.sensor_key(rig, ch))])
                 for ch in wire.SENSOR_NAMES}
        truth = col.decoded(wire.truth_key(rig))
        q = np.concatenate([np.asarray(t.q_modal).reshape(-1, t.n_modes) for t in truth])
        dec = int(round(truth[0].sample_period_s * daq.sample_rate_hz))
        shapes = base_setup.structure.evaluate(np.array([[acc.x_m, acc.y_m], [sg.x_m, sg.y_m]]))
        # Accelerometer: V / S is the normal velocity at the sensor; its integral from rest is the displacement.
        vel = volts["accelerometer"] / acc.sensitivity_v_per_mps
        h = 1.0 / daq.sample_rate_hz
        disp = np.concatenate([[0.0], np.cumsum(0.5 * h * (vel[1:] + vel[:-1]))])
        w_truth = q @ shapes.w[0]
        err = np.abs(disp[::dec] - w_truth)
        assert np.max(np.abs(w_truth)) > 1e-3  # a few mm: a real signal
        assert np.max(err) < 5e-3 * np.max(np.abs(w_truth)), np.max(err)
        # Strain gauge: inverting the bridge and amplifier gives the truth curvature strain to half an LSB.
        curv = np.vstack([shapes.d2w_dx2[1], shapes.d2w_dy2[1], shapes.d2w_dxdy[1]])
        eps_truth = gauge_strain_from_modal(q, curv, cfg.material.thickness_m, math.radians(sg.angle_deg))
        eps = strain_from_quarter_bridge(volts["strain"][::dec] / (sg.amplifier_gain * sg.bridge_excitation_v), sg.gauge_factor)
        eps_per_volt = 4.0 / (sg.gauge_factor * sg.amplifier_gain * sg.bridge_excitation_v)
        assert np.max(np.abs(eps - eps_truth)) <= 0.5 * lsb_v(daq) * eps_per_volt * 1.01
        assert np.max(np.abs(eps_truth)) > 100 * lsb_v(daq) * eps_per_volt
        # The truth's tip deflection is the modes at the tip.
        tip = np.concatenate([np.asarray(t.tip_deflection_m) for t in truth])
        np.testing.assert_allclose(tip, q @ base_setup.tip_mode_values, rtol=1e-12, atol=1e-15)
    finally:
        node.close()
        client.close()


def _recorded_run(setup, fast: bool, run_id: str, duration_s: float):
    ep, rig = free_tcp_endpoint(), "e2edet"
    # the angle changes at 33 m/s: the angle interlock's speed raised above it for this test
    cfg = e2e_cfg(fan_tau_s=0.5, turbulence=0.01, node=NodeConfig(speed_quantum_mps=1.0),
                  mount=MountConfig(alpha_change_max_speed_mps=40.0))
    script = parse_script([{"t_s": 0.0, "action": "set_alpha", "alpha_deg": 1.0},
                           {"t_s": 0.0, "action": "set_speed", "speed_mps": 30.0},
                           {"t_s": 0.0, "action": "start"},
                           {"t_s": 0.55, "action": "set_speed", "speed_mps": 33.0},
                           {"t_s": 1.0, "action": "set_alpha", "alpha_deg": 2.0}])
    node = NodeThread(setup, cfg, ep, rig, fast=fast, seed=7, duration_s=duration_s, script=script, run_id=run_id)
    client = client_session(ep)
    col = Collector(client, rig)
    node.start()
    try:
        summary = node.join()
        assert col.wait_run_end()
        col.wait_received(node.node.sent)
        return col, summary, rig
    finally:
        node.close()
        client.close()


def test_fast_and_real_time_runs_give_identical_bytes(base_setup):
    run_id = uuid.uuid4().hex
    fast, s_fast, rig = _recorded_run(base_setup, True, run_id, 1.5)
    slow, s_slow, _ = _recorded_run(base_setup, False, run_id, 1.5)
    assert s_fast["clock"]["mode"] == "fast" and s_slow["clock"]["mode"] == "real_time"
    # The real-time run took about its simulated time; the fast one less.
    assert s_slow["wall_time_s"] >= 1.5
    keys = [wire.sensor_key(rig, c) for c in wire.SENSOR_NAMES] + [wire.truth_key(rig), wire.state_key(rig), wire.event_key(rig)]
    for key in keys:
        a, b = fast.payloads(key), slow.payloads(key)
        assert len(a) == len(b) > 0, key
        assert a == b, key
    # RunInfo differs only in wall time and mode.
    ra, rb = fast.decoded(wire.run_key(rig))[0], slow.decoded(wire.run_key(rig))[0]
    assert ra.fast_mode and not rb.fast_mode
    ra.start_wall_time_ns = rb.start_wall_time_ns = 0
    ra.fast_mode = rb.fast_mode = False
    assert ra.SerializeToString() == rb.SerializeToString()
    # The scripted set-point change is in the state at its block boundary (0.55 s -> 0.6 s).
    states = fast.decoded(wire.state_key(rig))
    changed = [s.t_s for s in states if s.speed_set_mps == 33.0]
    assert changed and changed[0] == pytest.approx(0.6)


def test_protection_trips_on_forced_divergence_and_node_keeps_serving(base_setup):
    from tunnel_sim.aeroelastic.marchers.marching import NewtonDivergence

    ep, rig = free_tcp_endpoint(), "e2eprot"
    cfg = e2e_cfg()
    script = parse_script([{"t_s": 0.0, "action": "set_speed", "speed_mps": 30.0}, {"t_s": 0.0, "action": "start"}])
    node = NodeThread(base_setup, cfg, ep, rig, fast=False, script=script)
    real_advance = node.sim.stepper.advance
    state = {"armed": True}

    def advance(*args, **kwargs):
        if state["armed"] and node.sim.stepper.state.t_s > 0.3:
            state["armed"] = False
            raise NewtonDivergence("Newton did not converge (forced by the test)")
        return real_advance(*args, **kwargs)

    node.sim.stepper.advance = advance
    client = client_session(ep)
    col = Collector(client, rig)
    node.start()
    try:
        wait_until(lambda: any(e.kind == wire.EventKind.ALARM for e in col.events()), describe="the divergence alarm event")
        alarms = [e for e in col.events() if e.kind == wire.EventKind.ALARM]
        assert alarms and "diverged" in alarms[0].text
        st = cmd(client, rig, "status")
        assert st["ok"] and st["state"]["run_state"] == "alarm" and st["state"]["speed_set_mps"] == 0.0
        assert cmd(client, rig, "start")["error"].startswith("refused: start: the rig is in alarm")
        assert cmd(client, rig, "stop")["state"]["run_state"] == "stopped"
        assert cmd(client, rig, "set_speed", speed_mps=20.0)["ok"]
        restarted = cmd(client, rig, "start")["state"]
        assert restarted["run_state"] == "running"
        # Run on until a block was stepped in the running state again and more than 5 blocks exist.
        node.wait_block(client, after=max(restarted["block_index"], 5))
        assert cmd(client, rig, "end_run")["ok"]
        node.join()
        assert col.wait_run_end()
        col.wait_received(node.node.sent)
        n = assert_complete_in_order(col, rig, cfg.instruments.daq.block_samples, cfg.instruments.daq.sample_rate_hz)
        states = col.decoded(wire.state_key(rig))
        assert [wire.RunState.name(s.run_state) for s in states].count("alarm") >= 1
        assert wire.RunState.name(states[-1].run_state) == "running" and n > 5
        assert all(np.all(np.isfinite(np.asarray(t.q_modal))) for t in col.decoded(wire.truth_key(rig)))
    finally:
        node.close()
        client.close()


def test_liveliness_and_run_info_for_late_joiners(base_setup):
    ep, rig = free_tcp_endpoint(), "e2elive"
    node = NodeThread(base_setup, e2e_cfg(), ep, rig, fast=False, wait_subscriber_s=0.0, node_name="tn1")
    node.start()
    client = client_session(ep)
    try:
        assert cmd(client, rig, "status")["ok"]  # connected and serving
        tokens = [str(r.ok.key_expr) for r in client.liveliness().get(wire.alive_key_expr(rig), timeout=5.0) if r.ok]
        assert tokens == [wire.alive_key(rig, "tn1")]
        replies = [r.ok for r in client.get(wire.run_key(rig), timeout=5.0) if r.ok is not None]
        assert len(replies) == 1
        assert str(replies[0].encoding).startswith(wire.encoding_for(wire.RunInfo))
        info = wire.decode(wire.RunInfo, replies[0].payload.to_bytes())
        assert info.run_id == node.node.run_id and info.rig == rig and info.node == "tn1"
        assert [i.name for i in info.instruments] == list(wire.SENSOR_NAMES)
        np.testing.assert_allclose(list(info.frequencies_hz), base_setup.structure.frequencies_hz)
        cfg_back = load_config_text(info.config_toml)
        # Everything but the accelerometer's true sensitivity, which the lab did not know (it calibrates).
        assert "sensitivity_v_per_mps =" not in info.config_toml
        sim_cfg = node.sim.cfg
        acc_default = dataclasses.replace(sim_cfg.instruments.accelerometer,
                                          sensitivity_v_per_mps=SimConfig().instruments.accelerometer.sensitivity_v_per_mps)
        assert cfg_back == sim_cfg.replace(instruments=dataclasses.replace(sim_cfg.instruments, accelerometer=acc_default))
        assert cmd(client, rig, "end_run")["ok"]
        node.join()
    finally:
        node.close()
        client.close()


def load_config_text(text: str) -> SimConfig:
    import tomllib

    from tunnel_sim.config_toml import config_from_dict

    return config_from_dict(tomllib.loads(text))


def test_access_control_only_operators_command(base_setup, tmp_path):
    """With tunnel_sim/node/acl_example.json5: the operator commands; the recorder reads but cannot command;
    a session without credentials cannot even connect."""
    ep, rig = free_tcp_endpoint(), "e2eacl"
    text = (REPO / "tunnel_sim/node/acl_example.json5").read_text()
    creds = REPO / "tunnel_sim/node/acl_credentials_example.txt"
    text = text.replace('"tunnel_sim/node/acl_credentials_example.txt"', json.dumps(str(creds)))
    conf = tmp_path / "node.json5"
    conf.write_text(text)
    node = NodeThread(base_setup, e2e_cfg(), ep, rig, fast=False, wait_subscriber_s=0.0, zenoh_config_file=str(conf))
    node.start()
    operator = client_session(ep, user=("operator", "operator-secret"))
    recorder = client_session(ep, user=("recorder", "recorder-secret"))
    intruder = client_session(ep)
    impostor = client_session(ep, user=("operator", "wrong-password"))
    rec_col = Collector(recorder, rig)
    intr_col = Collector(intruder, rig)
    try:
        ok = cmd(operator, rig, "status")
        assert ok is not None and ok["ok"]
        assert cmd(recorder, rig, "set_speed", timeout_s=2.0, speed_mps=30.0) is None
        assert cmd(intruder, rig, "set_speed", timeout_s=2.0, speed_mps=30.0) is None
        assert cmd(impostor, rig, "set_speed", timeout_s=2.0, speed_mps=30.0) is None
        st = cmd(operator, rig, "status")["state"]
        assert st["speed_set_mps"] == 0.0  # nobody but the operator changed anything
        # The recorder does read the data and RunInfo.
        wait_until(lambda: rec_col.payloads(wire.sensor_key(rig, "strain")), describe="a strain block at the recorder")
        assert [r for r in recorder.get(wire.run_key(rig), timeout=5.0) if r.ok is not None]
        assert not intr_col.msgs
        assert cmd(operator, rig, "end_run")["ok"]
        node.join()
    finally:
        node.close()
        for s in (operator, recorder, intruder, impostor):
            s.close()


def test_cli_run_and_cmd(tmp_path):
    ep = free_tcp_endpoint()
    exe = [sys.executable, "-m", "tunnel_sim.cli"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(exe + ["run", "--rig", "cli", "--listen", ep, "--speed", "20", "--alpha", "1", "--seed", "3",
                                   "--wait-subscriber", "0"], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        def run_cmd(*args, timeout="30"):
            return subprocess.run(exe + ["cmd", *args, "--rig", "cli", "--connect", ep, "--timeout", timeout],
                                  cwd=REPO, env=env, capture_output=True, text=True, timeout=90)

        r = run_cmd("status", "--json")
        assert r.returncode == 0, r.stderr
        state = json.loads(r.stdout)["state"]
        assert state["run_state"] == "running" and state["speed_set_mps"] == 20.0 and state["alpha_set_deg"] == 1.0
        r = run_cmd("set_speed", "speed_mps=99", "--json")
        assert r.returncode == 1 and "outside the allowed range" in json.loads(r.stdout)["error"]
        # by default: one line, the node's words
        r = run_cmd("set_speed", "speed_mps=99")
        assert r.returncode == 1 and r.stdout.splitlines() == [
            "refused: set_speed: tunnel speed 99 m/s is outside the allowed range [0, 60] m/s"]
        r = run_cmd("emergency_stop")
        assert r.returncode == 0 and len(r.stdout.splitlines()) == 1
        assert r.stdout.startswith("accepted emergency_stop: stopped, fan ") and "E-STOP LATCHED" in r.stdout
        r = run_cmd("start")
        assert r.returncode == 1 and r.stdout.startswith("refused: start: interlock emergency_stop: ")
        r = run_cmd("set_speed", "speed=fast")
        assert r.returncode == 2
        r = run_cmd("end_run", "--json")
        assert r.returncode == 0 and json.loads(r.stdout)["state"]["finished"]
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
        assert lines[0]["event"] == "started" and lines[-1]["event"] == "finished"
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(30)
    nobody = free_tcp_endpoint()
    r = subprocess.run(exe + ["cmd", "status", "--connect", nobody, "--timeout", "1", "--json"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 3 and "no reply" in json.loads(r.stdout)["error"]
    r = subprocess.run(exe + ["cmd", "status", "--connect", nobody, "--timeout", "1"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 3 and r.stdout == "no reply from vwt/default/cmd within 1 s\n"
