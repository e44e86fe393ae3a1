"""The Python client (:class:`tunnel_sim.client.Tunnel`) against a real node on loopback Zenoh: a method for
every command of the contract, the state as a typed object, refusals as :class:`Refused` naming the interlock,
no node as :class:`NoReply`, and the context manager closing its session."""

from __future__ import annotations

import inspect

import pytest

from daq import wire
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.client import NoReply, Refused, RigState, Tunnel, TunnelError
from tunnel_sim.config import SimConfig

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from test_node_e2e import Collector, NodeThread, client_session  # noqa: E402
from test_node_interlocks import _interlock_cfg  # noqa: E402


@pytest.fixture(scope="module")
def base_setup():
    return build_setup(SimConfig())


def test_a_method_for_every_command_with_the_contracts_parameters():
    for action, params in wire.COMMAND_PARAMS.items():
        method = getattr(Tunnel, action, None)
        assert callable(method), f"Tunnel has no method {action}"
        names = [p for p in inspect.signature(method).parameters if p != "self"]
        assert names == list(params), (action, names)


def test_the_client_drives_a_real_node(base_setup):
    ep, rig = free_tcp_endpoint(), "client"
    node = NodeThread(base_setup, _interlock_cfg(brake_mps2=5.0), ep, rig, fast=True)
    watcher = client_session(ep)
    Collector(watcher, rig)  # the node waits for its subscribers before it answers
    node.start()
    try:
        with Tunnel(connect=ep, rig=rig) as tunnel:
            s = tunnel.status()
            assert isinstance(s, RigState) and s.run_state == "idle" and s.run_id == node.node.run_id
            assert s.extra["clock"]["mode"] == "fast" and not s.estop_latched
            assert tunnel.set_speed(25.0).speed_set_mps == 25.0
            assert tunnel.start().run_state == "running"
            running = tunnel.wait_for(lambda st: st.speed_mps > 24.0)
            assert "running, fan 25.0 m/s (set 25)" in running.summary()
            with pytest.raises(Refused) as err:
                tunnel.set_alpha(1.0)
            assert err.value.interlock == "alpha_speed" and err.value.kind == "refused"
            with pytest.raises(Refused) as err:
                tunnel.set_speed(75.0)
            assert err.value.interlock is None and "outside the allowed range" in str(err.value)
            latched = tunnel.emergency_stop()
            assert latched.estop_latched and "emergency_stop by the operator" in latched.estop_cause
            assert "E-STOP LATCHED" in latched.summary()
            with pytest.raises(Refused) as err:
                tunnel.start()
            assert err.value.interlock == "emergency_stop" and err.value.action == "start"
            assert err.value.error.startswith("refused: start: interlock emergency_stop: ")
            with pytest.raises(Refused) as err:
                tunnel.reset()
            assert err.value.interlock == "fan_turning"
            tunnel.wait_for(lambda st: st.speed_mps < 2.0, timeout_s=60)
            assert not tunnel.reset().estop_latched
            with pytest.raises(Refused) as err:
                tunnel.reset()
            assert err.value.interlock is None and "nothing is latched" in err.value.error
            with pytest.raises(Refused) as err:  # checked before sending, in the node's words
                tunnel.command("set_speed")
            assert err.value.kind == "invalid" and "needs speed_mps" in err.value.error
            with pytest.raises(Refused) as err:
                tunnel.command("warp")
            assert err.value.kind == "unknown"
            assert tunnel.end_run().finished
        assert tunnel.session is None
        with pytest.raises(TunnelError, match="closed"):
            tunnel.status()
        node.join()
    finally:
        node.close()
        watcher.close()


def test_no_node_is_a_no_reply():
    with Tunnel(connect=free_tcp_endpoint(), rig="nobody", timeout_s=1.0) as tunnel:
        with pytest.raises(NoReply, match="no reply from vwt/nobody/cmd within 1 s"):
            tunnel.status()

