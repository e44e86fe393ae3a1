"""End to end with the REAL tunnel node (``tunnel-sim run``) and ``daq record``, two processes on loopback.

Decoding in the assertions uses only ``mcap`` + ``mcap-protobuf-support`` (no project code), except where
the reader's arrays are compared with them.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import support.fixtures_publisher as fx
from daq import wire
from daq.recording.reader import load_recording
from daq.recording.segments import segment_path
from daq.wire.session import open_session, zenoh_config
from support.waiting import PipeLines, finish_processes, wait_until
from tunnel_sim.commands.cmd import send_command

pytestmark = pytest.mark.e2e

BIN = Path(sys.executable).parent


def _node(endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / "tunnel-sim"), "run", "--listen", endpoint, "--speed", "40", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _recorder(out: Path, endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / "daq"), "record", "--out", str(out), "--connect", endpoint, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_started(node: subprocess.Popen, timeout_s: float = 60.0) -> dict:
    """Read the node's stdout until its ``started`` line (it has built the model and begun the run)."""
    t_end = time.time() + timeout_s
    while time.time() < t_end:
        line = node.stdout.readline()
        if not line:
            raise AssertionError(f"the node exited before starting: {node.stderr.read()}")
        if '"started"' in line:
            return json.loads(line)
    raise AssertionError("the node did not start in time")


def _block_index(probe, rig: str = "default") -> int:
    """The node's block count from a ``status`` query (-1 if no reply): blocks stepped and published."""
    reply = send_command(probe, rig, wire.encode_command("status"), 10.0)
    return -1 if reply is None else int(reply["state"]["block_index"])


def _plain(path: Path) -> dict[str, list]:
    """topic -> [(decoded message, mcap message)], with the generic protobuf decoder only."""
    topics: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            topics.setdefault(channel.topic, []).append((decoded, message))
    return topics


def _assert_complete_run(topics: dict[str, list], first_sequence: int = 0) -> str:
    """Every sequenced topic holds sequences first..last once, in order, of one run; returns the run id."""
    run_ids = set()
    for topic, recs in topics.items():
        if topic.endswith("/run"):
            continue
        seqs = [m.sequence for m, _ in recs]
        start = first_sequence if "/sensor/" in topic or topic.endswith(("/truth", "/state")) else seqs[0]
        assert seqs == list(range(start, start + len(seqs))), topic
        assert [raw.sequence for _, raw in recs] == seqs
        run_ids |= {m.run_id for m, _ in recs}
    assert len(run_ids) == 1
    return run_ids.pop()


def test_real_node_fast_mode_every_block_once_in_order(tmp_path):
    endpoint = fx.free_tcp_endpoint()
    out = tmp_path / "node.mcap"
    rec = _recorder(out, endpoint)  # started before the node
    node = _node(endpoint, "--fast", "--duration", "4", "--wait-subscriber", "60")
    (n_rc, n_out, n_err), (r_rc, _r_out, r_err) = finish_processes(node, rec)
    assert n_rc == 0, n_err
    assert r_rc == 0 and "end: run ended" in r_err, r_err
    finished = json.loads([line for line in n_out.splitlines() if '"finished"' in line][-1])
    topics = _plain(out)
    run_id = _assert_complete_run(topics)
    assert run_id == finished["run_id"]
    blocks = finished["blocks"]
    for name in ("accelerometer", "strain"):
        recs = topics[f"vwt/default/sensor/{name}"]
        assert len(recs) == blocks
        t0 = np.array([m.t0_s for m, _ in recs])
        n = np.array([len(m.values) for m, _ in recs])
        dt = recs[0][0].sample_period_s
        np.testing.assert_allclose(t0[1:], t0[:-1] + n[:-1] * dt, rtol=0, atol=1e-9)  # blocks abut
        assert [raw.log_time for _, raw in recs] == [round(x * 1e9) for x in t0]
    (info, _), = topics["vwt/default/run"]
    assert info.run_id == run_id and info.config_toml and len(info.frequencies_hz) == info.n_modes
    kinds = [m.kind for m, _ in topics["vwt/default/event"]]
    assert kinds[-1] == 6  # EVENT_KIND_RUN_END in the generic decoder's enum numbers

    run = load_recording(out).run()  # the reader's arrays are the same numbers
    strain_plain = np.concatenate([np.array(m.values, np.float32) for m, _ in topics["vwt/default/sensor/strain"]])
    np.testing.assert_array_equal(run.sensors["strain"].values_v, strain_plain)
    assert run.gaps == [] and run.sensors["strain"].t_s.size == strain_plain.size


def test_real_node_recorder_started_late_and_node_killed_and_restarted(tmp_path):
    """Late recorder: RunInfo from the queryable, no gap. Node SIGKILLed then restarted: a new run, new segment."""
    endpoint = fx.free_tcp_endpoint()
    out = tmp_path / "restart.mcap"
    node1 = _node(endpoint, "--duration", "30", "--wait-subscriber", "0")  # real time, nobody listening yet
    rec = None
    try:
        run1_id = _wait_started(node1)["run_id"]
        probe = open_session(zenoh_config(connect=[endpoint]))  # status queries only (no subscriber)
        try:
            # the node publishes a while unheard: blocks 0 and 1 at least are gone before the recorder starts
            wait_until(lambda: _block_index(probe) >= 2, describe="two blocks published before the recorder")
            rec = _recorder(out, endpoint)
            rec_log = PipeLines(rec.stderr)
            rec_log.wait_for(f"run info of {run1_id}")  # subscribed, and the queryable's RunInfo is in
            k = _block_index(probe)
            wait_until(lambda: _block_index(probe) >= k + 3, describe=f"three blocks published after block {k} "
                       "(heard by the recorder)")
        finally:
            probe.close()
        node1.send_signal(signal.SIGKILL)  # crash: no run_end
        node1.wait(10)
        node2 = _node(endpoint, "--fast", "--duration", "2", "--wait-subscriber", "30")
        (n2_rc, n2_out, n2_err), = finish_processes(node2)
        try:
            r_rc = rec.wait(120)
        except subprocess.TimeoutExpired:
            rec.kill()
            r_rc = rec.wait()
        r_err = rec_log.text()
    finally:
        for p in (node1, rec):
            if p is not None and p.poll() is None:
                p.kill()
    assert n2_rc == 0, n2_err
    assert r_rc == 0 and "end: run ended" in r_err, r_err
    first, second = _plain(out), _plain(segment_path(out, 1))
    # the late recorder joined the first run mid-way: it starts past 0, contiguous, with the run's RunInfo
    seqs = [m.sequence for m, _ in first["vwt/default/sensor/strain"]]
    assert seqs[0] > 0 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    run1 = _assert_complete_run(first, first_sequence=seqs[0])
    assert first["vwt/default/run"][0][0].run_id == run1
    run2 = _assert_complete_run(second)
    assert run2 != run1 and second["vwt/default/run"][0][0].run_id == run2
    rec_all = load_recording(out)
    assert [r.run_id for r in rec_all.runs] == [run1, run2] and all(r.gaps == [] for r in rec_all.runs)
    assert "new run" in r_err
