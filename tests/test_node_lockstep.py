"""The lockstep node (``tunnel-sim run --lockstep``): it steps only up to the hold time ``run_until`` sets, so
commands given while it is held act at the boundary the controller chose; over real Zenoh sessions on loopback.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import pytest

from daq import wire
from daq.wire.session import open_session, zenoh_config
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.commands.cmd import send_command
from tunnel_sim.config import SimConfig
from tunnel_sim.node.node import TunnelNode
from tunnel_sim.rig.simulation import RigSimulation

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from support.waiting import wait_until  # noqa: E402


@pytest.fixture(scope="module")
def setup():
    return build_setup(SimConfig())


class _Node:
    def __init__(self, setup, rig: str, lockstep: bool, seed: int = 3) -> None:
        self.endpoint = free_tcp_endpoint()
        self.session = open_session(zenoh_config(listen=[self.endpoint]))
        sim = RigSimulation(dataclasses.replace(setup, cfg=SimConfig()), seed, aero_model="rom")
        self.node = TunnelNode(self.session, sim, rig=rig, fast=True, lockstep=lockstep, wait_subscriber_s=10.0,
                               run_id="lockstep-test")
        self.thread = threading.Thread(target=self.node.run, daemon=True)

    def close(self) -> None:
        self.node.stop_requested.set()
        self.thread.join(30)
        self.node.close()
        self.session.close()


class _Client:
    def __init__(self, endpoint: str, rig: str) -> None:
        self.rig = rig
        self.session = open_session(zenoh_config(connect=[endpoint]))
        self.msgs: list[tuple[str, bytes]] = []
        self._lock = threading.Lock()
        self.sub = self.session.declare_subscriber(f"vwt/{rig}/**", self._on)

    def _on(self, sample) -> None:
        with self._lock:
            self.msgs.append((str(sample.key_expr), sample.payload.to_bytes()))

    def cmd(self, action: str, **params) -> dict:
        table = {**wire.COMMAND_PARAMS, "run_until": {"until_s": ""}}
        reply = send_command(self.session, self.rig, wire.encode_command(action, table, **params), 60.0)
        assert reply is not None, f"no reply to {action}"
        return reply

    def payloads(self, key: str) -> list[bytes]:
        with self._lock:
            return [p for k, p in self.msgs if k == key]

    def events(self) -> list:
        return [wire.decode(wire.Event, p) for p in self.payloads(wire.event_key(self.rig))]

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def _fly(setup, rig: str) -> tuple[list[bytes], list, list[dict]]:
    """Hold, dwell 1 s at 20 m/s, dwell 0.5 s at 25 m/s, end; the sensor payloads, events and replies."""
    node = _Node(setup, rig, lockstep=True)
    node.thread.start()
    client = _Client(node.endpoint, rig)
    replies = []
    try:
        assert client.cmd("status")["state"]["t_s"] == 0.0
        time.sleep(0.5)  # held: the wall clock passes, the simulation does not
        st = client.cmd("status")["state"]
        assert st["t_s"] == 0.0 and st["lockstep"] == {"hold_until_s": 0.0, "held": True}
        for action, params in (("set_speed", {"speed_mps": 20.0}), ("start", {}), ("run_until", {"until_s": 1.0})):
            replies.append(client.cmd(action, **params))
        wait_until(lambda: client.cmd("status")["state"]["lockstep"]["held"], 60, describe="the hold at 1 s")
        assert client.cmd("status")["state"]["t_s"] == pytest.approx(1.0)
        replies.append(client.cmd("set_speed", speed_mps=25.0))
        replies.append(client.cmd("run_until", until_s=1.5))
        wait_until(lambda: client.cmd("status")["state"]["lockstep"]["held"], 60, describe="the hold at 1.5 s")
        refused = client.cmd("run_until", until_s=1.0)
        assert not refused["ok"] and "before the simulation time" in refused["error"]
        client.cmd("end_run")
        key = wire.sensor_key(rig, "accelerometer")
        wait_until(lambda: any(e.kind == wire.EventKind.RUN_END for e in client.events()), 30,
                   describe="the run end")
        wait_until(lambda: len(client.payloads(key)) >= 15, 30, describe="15 blocks")
        return client.payloads(key), client.events(), replies
    finally:
        client.close()
        node.close()


def test_lockstep_holds_and_commands_act_where_the_controller_chose(setup):
    blocks, events, replies = _fly(setup, "lockA")
    assert all(r["ok"] for r in replies)
    decoded = [wire.decode(wire.SensorBlock, b) for b in blocks]
    # 1.5 s of 0.1 s blocks, no more: the node never stepped past its hold
    assert [b.sequence for b in decoded] == list(range(15))
    commands = [(round(e.t_s, 9), e.text) for e in events if wire.EventKind.name(e.kind) == "command"]
    assert (1.0, "set_speed speed_mps=25") in commands
    assert (0.0, "run_until until_s=1") in commands and (1.0, "run_until until_s=1.5") in commands
    # the refused run_until is recorded, at the hold
    assert any(t == 1.5 and "refused" in text for t, text in commands)


def test_lockstep_runs_are_reproducible_byte_for_byte(setup):
    a, _, _ = _fly(setup, "lockB")
    b, _, _ = _fly(setup, "lockC")
    strip = [wire.decode(wire.SensorBlock, x).values for x in a]
    again = [wire.decode(wire.SensorBlock, x).values for x in b]
    assert strip == again


def test_run_until_is_refused_without_lockstep(setup):
    node = _Node(setup, "lockD", lockstep=False)
    client = _Client(node.endpoint, "lockD")
    node.thread.start()
    try:
        reply = client.cmd("run_until", until_s=1.0)
        assert not reply["ok"] and "lockstep" in reply["error"]
        client.cmd("end_run")
    finally:
        client.close()
        node.close()
