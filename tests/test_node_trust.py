"""Trust boundaries of the tunnel node (issue 18): a second node on the same rig, listening beyond the host
without authentication, hostile command payloads over real Zenoh, and a subscriber that stops reading.

Every node here is real (a TunnelNode on its own listening Zenoh session on a free loopback port) and every
peer is a second Zenoh session, as a careless or hostile process on the same host would be.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from daq import wire
from daq.recording.sequence import gaps_in
from daq.wire.session import PUBLISHING_QUEUE, exposure_warning, is_loopback_endpoint, listen_exposure_warning, open_session, zenoh_config
from tunnel_sim import cli
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.config import SimConfig
from tunnel_sim.node.commands import parse_script
from tunnel_sim.node.node import RigInUse, TunnelNode, rig_holders

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from support.waiting import finish_processes, wait_until  # noqa: E402
from test_node_e2e import NodeThread, client_session, cmd, e2e_cfg  # noqa: E402

BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def base_setup():
    return build_setup(SimConfig())


# ---------------------------------------------------------------- case 4: one rig, one node
def test_a_second_node_on_the_same_rig_refuses_to_start_unless_given_its_own_identity(base_setup, capsys, tmp_path):
    ep1, ep2, rig = free_tcp_endpoint(), free_tcp_endpoint(), "e2edup"
    first = NodeThread(base_setup, e2e_cfg(), ep1, rig, fast=False, wait_subscriber_s=0.0).start()
    other = client_session(ep1)
    try:
        assert cmd(other, rig, "status")["ok"]
        assert rig_holders(other, rig) == ["tunnel"]
        # The command line: one line naming the holder and the way out, exit 4, before any model is built.
        code = cli.main(["run", "--rig", rig, "--listen", ep2, "--connect", ep1, "--fast", "--duration", "0.2",
                         "--wait-subscriber", "0"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 4 and len(err) == 1, err
        assert "'tunnel'" in err[0] and "--node" in err[0] and f"vwt/{rig}/alive" in err[0]
        # The same identity twice is refused even when explicit.
        code = cli.main(["run", "--rig", rig, "--node", "tunnel", "--listen", ep2, "--connect", ep1, "--fast",
                         "--duration", "0.2", "--wait-subscriber", "0"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 4 and len(err) == 1 and "named 'tunnel'" in err[0], err
        # The library refuses the same way (no declaration is left behind).
        with pytest.raises(RigInUse, match="already held"):
            TunnelNode(other, first.sim, rig=rig)
        assert rig_holders(other, rig) == ["tunnel"]
        # An explicit, different identity starts, runs and ends; the first node goes on serving.
        code = cli.main(["run", "--rig", rig, "--node", "second", "--listen", ep2, "--connect", ep1, "--fast",
                         "--duration", "0.2", "--wait-subscriber", "0"])
        assert code == 0, capsys.readouterr().err
        assert cmd(other, rig, "status")["ok"]
        assert rig_holders(other, rig) == ["tunnel"]  # the second node's token went with it
        assert cmd(other, rig, "end_run")["ok"]
        first.join()
    finally:
        first.close()
        other.close()


# ---------------------------------------------------------------- case 4b: leaving the host unauthenticated
@pytest.mark.parametrize("endpoint, local", [
    ("tcp/127.0.0.1:7447", True), ("tcp/127.3.4.5:7447", True), ("tls/[::1]:7447", True), ("tcp/localhost:7447", True),
    ("unixsock-stream//tmp/vwt.sock", True), ("tcp/127.0.0.1:7447#iface=lo", True),
    ("tcp/0.0.0.0:7447", False), ("tcp/[::]:7447", False), ("tcp/10.0.0.1:7447", False), ("tls/192.168.1.5:7447", False),
    ("udp/[2001:db8::1]:7447", False), ("tcp/lab-host.example:7447", False),
])
def test_loopback_endpoints_are_told_from_the_others(endpoint, local):
    assert is_loopback_endpoint(endpoint) is local


def test_listening_beyond_the_host_without_authentication_warns():
    assert listen_exposure_warning(["tcp/127.0.0.1:7447"], usrpwd=False, mtls=False) is None
    warning = listen_exposure_warning(["tcp/127.0.0.1:7447", "tcp/0.0.0.0:7447"], usrpwd=False, mtls=False)
    assert warning is not None and warning.startswith("WARNING") and "WITHOUT AUTHENTICATION" in warning
    assert "tcp/0.0.0.0:7447" in warning and "127.0.0.1" not in warning and "\n" not in warning
    assert listen_exposure_warning(["tcp/0.0.0.0:7447"], usrpwd=True, mtls=False) is None
    assert listen_exposure_warning(["tls/0.0.0.0:7447"], usrpwd=False, mtls=True) is None
    # From real Zenoh configurations (never opened: nothing binds a non-loopback interface here).
    assert exposure_warning(zenoh_config(listen=["tcp/127.0.0.1:7447"])) is None
    assert "tcp/10.0.0.1:7447" in exposure_warning(zenoh_config(listen=["tcp/10.0.0.1:7447"]))
    acl = "tunnel_sim/node/acl_example.json5"
    assert exposure_warning(zenoh_config(listen=["tcp/10.0.0.1:7447"], config_file=acl)) is None


def test_the_command_line_prints_the_warning_before_it_listens(monkeypatch, capsys):
    """``tunnel-sim run`` on a non-loopback address: the WARNING line comes first (the session open is stubbed,
    so nothing binds)."""
    from tunnel_sim.commands import run as run_cmd

    def refuse(config):
        raise run_cmd.SessionConfigError("stub: not opened in tests")

    monkeypatch.setattr(run_cmd, "open_session", refuse)
    code = cli.main(["run", "--listen", "tcp/10.0.0.1:7447", "--wait-subscriber", "0"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 2 and "stub" in lines[1], lines
    assert "WARNING" in lines[0] and "WITHOUT AUTHENTICATION" in lines[0] and "tcp/10.0.0.1:7447" in lines[0]
    code = cli.main(["run", "--listen", "tcp/127.0.0.1:7447", "--wait-subscriber", "0"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "stub" in lines[0], lines


# ---------------------------------------------------------------- case 3: a subscriber that stops reading
def _recorder(out, endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / "daq"), "record", "--out", str(out), "--connect", endpoint, "--json", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _blocks_per_wall_s(ctl, rig: str, wall_s: float) -> float:
    b0, t0 = cmd(ctl, rig, "status")["state"]["block_index"], time.monotonic()
    wait_until(lambda: time.monotonic() - t0 >= wall_s, wall_s + 5, describe="the measurement window")
    b1 = cmd(ctl, rig, "status")["state"]["block_index"]
    return (b1 - b0) / (time.monotonic() - t0)


def test_a_stalled_subscriber_costs_itself_not_the_rig(base_setup, tmp_path):
    """Two stalled subscribers of vwt/<rig>/** (a session whose callback never returns, a recorder process
    stopped with SIGSTOP) next to a healthy recorder: the fast node keeps its pace, emergency_stop acts at the
    next boundary, the healthy recorder holds every message the node sent with no gap, and the stopped recorder,
    once resumed, flags the gap it caused itself."""
    ep, rig = free_tcp_endpoint(), "e2estall"
    healthy = _recorder(tmp_path / "healthy.mcap", ep, "--rig", rig)
    # Small kernel buffers on the node's sockets (and on the stalled readers' below), so that a few seconds
    # of stall overflow the link instead of being absorbed by megabytes of loopback TCP buffer.
    node_conf = tmp_path / "node.json5"
    node_conf.write_text(json.dumps({"mode": "peer", "scouting": {"multicast": {"enabled": False}},
                                     "transport": {"link": {"tcp": {"so_sndbuf": 65536}}}}))
    node = NodeThread(base_setup, e2e_cfg(), ep, rig, fast=True, wait_subscriber_s=60.0, zenoh_config_file=str(node_conf),
                      script=parse_script([{"t_s": 0.0, "action": "set_speed", "speed_mps": 30.0},
                                           {"t_s": 0.0, "action": "start"}])).start()
    ctl = client_session(ep)
    stalled_config = zenoh_config(connect=[ep])
    stalled_config.insert_json5("transport/link/tcp/so_rcvbuf", "16384")
    stalled_session = open_session(stalled_config)
    release, entered = threading.Event(), threading.Event()
    stalled_calls = []
    stopped = None
    try:
        wait_until(lambda: (cmd(ctl, rig, "status") or {}).get("state", {}).get("block_index", 0) > 5,
                   describe="the node running with the healthy recorder")
        small_buffers = tmp_path / "small_buffers.json5"
        small_buffers.write_text(json.dumps({"mode": "peer", "scouting": {"multicast": {"enabled": False}},
                                             "connect": {"endpoints": [ep]},
                                             "transport": {"link": {"tcp": {"so_rcvbuf": 16384}}}}))
        stopped = subprocess.Popen([str(BIN / "daq"), "record", "--out", str(tmp_path / "stopped.mcap"), "--json",
                                    "--zenoh-config", str(small_buffers), "--rig", rig, "--keep-going"],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_until(lambda: node.node.run_pub.matching_status.matching and len(list(node.session.info.peers_zid())) >= 4,
                   describe="the second recorder connected")
        base_rate = _blocks_per_wall_s(ctl, rig, 1.5)

        def never_returns(sample):  # blocks in its first call until released, then keeps what it is given
            entered.set()
            if str(sample.key_expr).endswith("/sensor/strain"):
                stalled_calls.append(wire.decode(wire.SensorBlock, sample.payload.to_bytes()))
            release.wait(120)

        stalled_session.declare_subscriber(f"vwt/{rig}/**", never_returns)
        wait_until(entered.is_set, describe="the stalled callback entered")
        os.kill(stopped.pid, signal.SIGSTOP)
        # Stalled until the node has published twice what the stalled links can hold (Zenoh's queue plus the
        # kernel buffers): from then on the queues are full and every further message meets them full.
        capacity = PUBLISHING_QUEUE["transport/link/tx/queue/size/data"] * 65536 + 65536 + 16384
        n0, b0, t0 = len(node.node.sent), cmd(ctl, rig, "status")["state"]["block_index"], time.monotonic()
        wait_until(lambda: sum(len(b) for _, b in node.node.sent[n0:]) > 2 * capacity, 120,
                   describe="the node publishing through the stall")
        stalled_rate = (cmd(ctl, rig, "status")["state"]["block_index"] - b0) / (time.monotonic() - t0)
        t0 = time.monotonic()
        estop = cmd(ctl, rig, "emergency_stop")
        estop_latency_s = time.monotonic() - t0
        assert estop["ok"] and estop["state"]["speed_set_mps"] == 0.0
        print(f"fast mode: {base_rate:.0f} blocks/s, {stalled_rate:.0f} with two stalled subscribers; "
              f"emergency_stop answered in {estop_latency_s * 1e3:.0f} ms")
        assert estop_latency_s < 0.5, estop_latency_s  # BLOCK: up to wait_before_close = 5 s
        assert stalled_rate > 0.5 * base_rate, (stalled_rate, base_rate)  # BLOCK: about a third
        os.kill(stopped.pid, signal.SIGCONT)
        release.set()
        stall_blocks = cmd(ctl, rig, "status")["state"]["block_index"]
        wait_until(lambda: cmd(ctl, rig, "status")["state"]["block_index"] > stall_blocks + 50,
                   describe="blocks published after the stalled recorder resumed")
        assert cmd(ctl, rig, "end_run")["ok"]
        node.join()
    finally:
        release.set()
        if stopped is not None:
            os.kill(stopped.pid, signal.SIGCONT)
        node.close()
        ctl.close()
        stalled_session.close()
    (h_rc, h_out, h_err), = finish_processes(healthy)
    assert h_rc == 0 and "end: run ended" in h_err, h_err
    summary = json.loads(h_out)
    assert summary["gaps"] == [], summary["gaps"]
    sent: dict[str, int] = {}
    for key, _ in node.node.sent:
        sent[key] = sent.get(key, 0) + 1
    assert {k: summary["messages"].get(k, 0) for k in sent} == sent  # the healthy recorder lost nothing
    # The session that blocked in its callback: a gap in what it got, which the DAQ's gap detection flags.
    seqs = np.array([b.sequence for b in stalled_calls])
    assert gaps_in(wire.sensor_key(rig, "strain"), node.node.run_id, seqs, seqs * 0.1)
    stopped.send_signal(signal.SIGINT)
    (s_rc, s_out, s_err), = finish_processes(stopped)
    assert s_rc == 0, s_err
    gaps = json.loads(s_out)["gaps"]
    assert gaps and sum(g["missing"] for g in gaps) > 0  # the stalled consumer paid, and says so


# ---------------------------------------------------------------- cases 1 and 2 over real Zenoh: a bounded fuzz
KILLERS = [
    b'{"action": "set_speed", "speed_mps": ' + b"1" * 100_000 + b"}",  # ValueError (int digits) before
    b'{"action": "set_speed", "speed_mps": ' + b"1" * 400 + b"}",      # OverflowError before
    b"[" * 1000 + b"]" * 1000,                                          # RecursionError before
    b'{"action": "' + b"x" * 10_000_000 + b'"}',                       # echoed in full, stored twice before
    b'{"action": "set_alpha", "alpha_deg": "' + "é".encode() * 5000 + b'"}',
    b"\xff\xfe\x00{\x80",
    b'{"action": ["status"]}', b'{"action": "status", "action2": {}}', b'{"action": null}', b"null", b"1e999",
]

_json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**30), 10**30) | st.floats() | st.text(max_size=40),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=8), c, max_size=3), max_leaves=20)
_fuzz_payloads = st.one_of(
    st.binary(max_size=200),
    st.builds(lambda a, v: json.dumps({"action": a, **v}, allow_nan=True).encode(),
              # every action but end_run, which ends the run and shuts the node down by design: one of them
              # in an early example would leave the later ones without a node (a fuzz that passed by luck);
              # end_run amid a hostile batch has its own test below
              st.sampled_from(sorted(set(wire.COMMAND_PARAMS) - {"end_run"})) | st.text(max_size=12),
              st.dictionaries(st.sampled_from(["speed_mps", "alpha_deg", "amplitude_m", "frequency_hz",
                                               "tip_deflection_m", "x"]), _json_values, max_size=2)),
    st.builds(lambda n, d: b'{"action": "set_speed", "speed_mps": ' + b"9" * n + b"}" * d,
              st.integers(1, 6000), st.integers(1, 2)),
    st.builds(lambda n, c: c * n, st.integers(1, 5000), st.sampled_from([b"[", b"{\"a\":", b"\""])),
)


@pytest.fixture(scope="module")
def fuzzed_node(base_setup):
    ep, rig = free_tcp_endpoint(), "e2efuzz"
    node = NodeThread(base_setup, e2e_cfg(), ep, rig, fast=False, wait_subscriber_s=0.0, keep_sent=True).start()
    client = client_session(ep)
    try:
        assert cmd(client, rig, "status")["ok"]
        yield node, client, rig
    finally:
        node.close()
        client.close()


def _ask_all(client, rig: str, payloads: list[bytes], timeout_s: float = 30.0) -> list[dict]:
    """Send every payload at once (concurrent queries) and return each one's decoded reply."""
    pending = [client.get(wire.cmd_key(rig), payload=p, timeout=timeout_s) for p in payloads]
    replies = []
    for handler, payload in zip(pending, payloads):
        got = [r for r in handler]
        assert len(got) == 1 and got[0].ok is not None, (payload[:60], got)
        data = got[0].ok.payload.to_bytes()
        # bounded whatever the payload held (the full state with the interlock fields is about 610 bytes)
        assert len(data) <= 800, data[:200]
        replies.append(wire.decode_reply(data))
    return replies


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(batch=st.lists(_fuzz_payloads, min_size=1, max_size=8))
def test_fuzz_a_real_node_over_zenoh_it_answers_every_payload_and_keeps_serving(fuzzed_node, batch):
    node, client, rig = fuzzed_node
    for reply in _ask_all(client, rig, batch):
        assert reply["ok"] or reply["error"].split(":", 1)[0] in ("malformed", "unknown", "invalid", "refused")
    assert node.thread.is_alive() and node.error is None


def test_fuzz_killers_then_the_node_still_answers_and_publishes(fuzzed_node):
    node, client, rig = fuzzed_node
    replies = _ask_all(client, rig, KILLERS)
    assert not any(r["ok"] for r in replies)
    assert [r["error"].split(":", 1)[0] for r in replies[:4]] == ["malformed", "invalid", "malformed", "malformed"]
    assert node.thread.is_alive() and node.error is None
    # Still commanded and still publishing: a status reply, then new strain blocks after it.
    before = node.wait_block(client, 0)["block_index"]
    published = len([k for k, _ in node.node.sent if k == wire.sensor_key(rig, "strain")])
    node.wait_block(client, before + 2)
    wait_until(lambda: len([k for k, _ in node.node.sent if k == wire.sensor_key(rig, "strain")]) > published,
               describe="new strain blocks after the hostile payloads")
    if cmd(client, rig, "status")["state"]["estop_latched"]:
        # the fuzz above may have pressed the emergency stop: it stays latched until an operator resets it,
        # which the node allows once the brake has stopped the fan
        wait_until(lambda: cmd(client, rig, "reset")["ok"], describe="the emergency stop reset after the brake")
    assert cmd(client, rig, "set_speed", speed_mps=20.0)["state"]["speed_set_mps"] == 20.0
    # What the refused commands put in the recording is bounded: no event above a few kB.
    events = [len(b) for k, b in node.node.sent if k == wire.event_key(rig)]
    assert events and max(events) < 2000, max(events)


def test_end_run_amid_a_hostile_batch_answers_every_query_then_shuts_down(base_setup):
    """A batch with end_run in it: every query gets a reply (the ones after it "refused: the run has ended"),
    the node thread ends cleanly, and nothing in the batch raised."""
    ep, rig = free_tcp_endpoint(), "e2efuzzend"
    node = NodeThread(base_setup, e2e_cfg(), ep, rig, fast=False, wait_subscriber_s=0.0, keep_sent=True).start()
    client = client_session(ep)
    try:
        assert cmd(client, rig, "status")["ok"]
        batch = [b'{"action": "set_speed", "speed_mps": 20}', b"[" * 1081, b'{"action": "end_run"}',
                 b'{"action": "status"}', b'{"action": "end_run"}', b""]
        replies = _ask_all(client, rig, batch)
        errors = [None if r["ok"] else r["error"].split(":", 1)[0] for r in replies]
        assert errors[:2] == [None, "malformed"], replies
        assert replies[2]["ok"], replies  # the end_run was taken ...
        assert errors[3:] == ["refused"] * 3, replies  # ... and everything after it refused, in one line each
        wait_until(lambda: not node.thread.is_alive(), describe="the node thread ends after end_run")
        assert node.error is None
    finally:
        node.close()
        client.close()


# ---------------------------------------------------------------- case 4b: the documented across-machines set-up
REPO = Path(__file__).resolve().parents[1]


def _make_certificates(directory: Path) -> None:
    """A throw-away CA and a node certificate for 127.0.0.1 / localhost (openssl)."""
    def ssl(*args: str) -> None:
        subprocess.run(["openssl", *args], cwd=directory, check=True, capture_output=True, timeout=60)

    ssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-keyout", "ca-key.pem", "-out", "ca.pem",
        "-subj", "/CN=vwt-test-ca")
    ssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "node-key.pem", "-out", "node.csr", "-subj", "/CN=localhost")
    (directory / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    ssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca-key.pem", "-CAcreateserial",
        "-out", "node-cert.pem", "-days", "2", "-extfile", "ext.cnf")


def _ready_config(name: str, tmp_path: Path) -> str:
    """The repository's ready configuration file with its relative paths made absolute (tests run anywhere)."""
    text = (REPO / "tunnel_sim/node" / name).read_text()
    for rel in ("tls/node-cert.pem", "tls/node-key.pem", "tls/ca.pem"):
        text = text.replace(f'"{rel}"', json.dumps(str(tmp_path / rel)))
    text = text.replace('"tunnel_sim/node/acl_credentials_example.txt"',
                        json.dumps(str(REPO / "tunnel_sim/node/acl_credentials_example.txt")))
    out = tmp_path / name
    out.write_text(text)
    return str(out)


@pytest.mark.skipif(subprocess.run(["which", "openssl"], capture_output=True).returncode != 0, reason="no openssl")
def test_the_documented_remote_set_up_is_encrypted_and_authenticated(base_setup, tmp_path):
    (tmp_path / "tls").mkdir()
    _make_certificates(tmp_path / "tls")
    port = free_tcp_endpoint().rsplit(":", 1)[1]
    ep, rig = f"tls/127.0.0.1:{port}", "e2eremote"
    node_conf = _ready_config("remote_node.json5", tmp_path)
    # Listening beyond the host with this file is authenticated: no warning (decided without binding anything).
    assert exposure_warning(zenoh_config(listen=["tls/10.0.0.1:7447"], config_file=node_conf)) is None
    node = NodeThread(base_setup, e2e_cfg(), ep, rig, fast=False, wait_subscriber_s=0.0, zenoh_config_file=node_conf)
    node.start()

    def peer(name: str | None, endpoint: str = ep):
        config = zenoh_config(connect=[endpoint], config_file=_ready_config(name, tmp_path) if name else None)
        return open_session(config)

    operator, recorder = peer("remote_operator.json5"), peer("remote_recorder.json5")
    no_password = zenoh_config(connect=[ep])
    no_password.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(tmp_path / "tls/ca.pem")))
    stranger = open_session(no_password)
    plain_tcp = peer(None, f"tcp/127.0.0.1:{port}")  # the same port without TLS
    try:
        assert cmd(operator, rig, "status")["ok"]
        rec = []
        recorder.declare_subscriber(f"vwt/{rig}/**", lambda s: rec.append(str(s.key_expr)))
        wait_until(lambda: wire.sensor_key(rig, "strain") in rec, describe="data at the recorder")
        assert cmd(recorder, rig, "set_speed", timeout_s=2.0, speed_mps=30.0) is None
        assert cmd(stranger, rig, "set_speed", timeout_s=2.0, speed_mps=30.0) is None
        assert cmd(plain_tcp, rig, "set_speed", timeout_s=2.0, speed_mps=30.0) is None
        assert cmd(operator, rig, "status")["state"]["speed_set_mps"] == 0.0
        assert cmd(operator, rig, "end_run")["ok"]
        node.join()
    finally:
        node.close()
        for s in (operator, recorder, stranger, plain_tcp):
            s.close()
