"""``daq record --until-run-end`` and ``daq monitor --until-run-end`` end with the run, as processes on loopback:
when the node ends the run (its run_end event) and, within the stated ``--node-timeout``, when the node dies
(SIGKILL: its liveliness token ``vwt/<rig>/alive/<node>`` disappears). The files are finalised: the MCAP reads
with its summary (and holds the latched emergency stop in its tunnel states), the .rrd loads in Rerun."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from daq import wire
from daq.recording.reader import load_recording

from support.fixtures_publisher import free_tcp_endpoint  # noqa: E402
from support.waiting import wait_until  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def _node(ep: str, rig: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([PY, "-m", "tunnel_sim.cli", "run", "--rig", rig, "--listen", ep, "--model", "rom",
                             "--wait-subscriber", "20", *extra], cwd=REPO, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _stop(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=30)


def _states(path: Path, rig: str) -> list:
    with path.open("rb") as f:
        reader = make_reader(f)
        return [wire.decode(wire.TunnelState, m.data) for _s, c, m in reader.iter_messages(topics=[wire.state_key(rig)])]


def test_record_until_run_end_stops_when_the_node_ends_the_run(tmp_path):
    ep, rig = free_tcp_endpoint(), "endrec"
    script = tmp_path / "script.json"
    script.write_text(json.dumps([{"t_s": 0.0, "action": "set_speed", "speed_mps": 20.0}, {"t_s": 0.0, "action": "start"},
                                  {"t_s": 0.5, "action": "emergency_stop"}]))
    out = tmp_path / "run.mcap"
    rec = subprocess.Popen([PY, "-m", "daq.cli", "record", "--until-run-end", "--rig", rig, "--connect", ep, "--out",
                            str(out), "--json"], cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    node = _node(ep, rig, "--fast", "--duration", "1.5", "--script", str(script))
    try:
        rec_out, rec_err = rec.communicate(timeout=120)
        assert rec.returncode == 0, rec_err
        summary = json.loads(rec_out)
        assert summary["end_reason"].startswith("run ended") or "run_end" in summary["end_reason"], summary["end_reason"]
        node.communicate(timeout=60)
        assert node.returncode == 0
    finally:
        _stop(rec, node)
    recording = load_recording(out)  # finalised: summary and index present (a truncated file would say so)
    assert not recording.damage
    states = _states(out, rig)
    assert states and states[-1].estop_latched and "emergency_stop by the operator" in states[-1].estop_cause
    assert not states[0].estop_latched
    # the reader gives the latch as a column; the alarm event carries the cause
    st = recording.runs[0].state
    assert st.estop_latched.dtype == bool and st.estop_latched[-1] and not st.estop_latched[0]
    assert np.array_equal(st.estop_latched, st.t_s >= 0.5 - 1e-9)
    alarm = next(e for e in recording.runs[0].events if e.kind == "alarm")
    assert alarm.payload["latched"] is True and alarm.payload["cause"] == states[-1].estop_cause


def test_monitor_until_run_end_stops_when_the_node_ends_the_run(tmp_path):
    ep, rig = free_tcp_endpoint(), "endmon"
    out = tmp_path / "live.rrd"
    mon = subprocess.Popen([PY, "-m", "daq.cli", "monitor", "--until-run-end", "--rig", rig, "--zenoh-connect", ep,
                            "--save", str(out), "--json"], cwd=REPO, env=ENV, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    node = _node(ep, rig, "--fast", "--duration", "1.0", "--speed", "10")
    try:
        mon_out, mon_err = mon.communicate(timeout=120)
        assert mon.returncode == 0, mon_err
        node.communicate(timeout=60)
    finally:
        _stop(mon, node)
    runs = json.loads(mon_out)["runs"]
    assert len(runs) == 1 and runs[0]["ended"] and runs[0]["end_reason"] == "run_end"
    import rerun as rr

    assert rr.chunk.RrdReader(str(out)).stream().collect() is not None


@pytest.mark.parametrize("tool", ["record", "monitor"])
def test_until_run_end_stops_after_the_stated_timeout_when_the_node_dies(tmp_path, tool):
    ep, rig = free_tcp_endpoint(), f"dead{tool}"
    timeout_s = 2.0
    if tool == "record":
        out = tmp_path / "run.mcap"
        argv = [PY, "-m", "daq.cli", "record", "--until-run-end", "--node-timeout", str(timeout_s), "--rig", rig,
                "--connect", ep, "--out", str(out)]
    else:
        out = tmp_path / "live.rrd"
        argv = [PY, "-m", "daq.cli", "monitor", "--until-run-end", "--node-timeout", str(timeout_s), "--rig", rig,
                "--zenoh-connect", ep, "--save", str(out), "--json"]
    tool_proc = subprocess.Popen(argv, cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    node = _node(ep, rig, "--speed", "10")  # real time, no end: only SIGKILL ends it
    try:
        # wait until the tool has seen the run (the node's state reaches it), then kill the node
        wait_until(lambda: tool_proc.poll() is not None or _seen_run(tool, out), 120, describe=f"{tool} seeing the run")
        assert tool_proc.poll() is None, tool_proc.communicate()
        time.sleep(0.5)
        node.send_signal(signal.SIGKILL)
        node.wait(30)
        t_killed = time.monotonic()
        tool_out, tool_err = tool_proc.communicate(timeout=60)
        waited = time.monotonic() - t_killed
        assert tool_proc.returncode == 0, tool_err
        assert timeout_s <= waited < timeout_s + 8.0, (waited, tool_err)
    finally:
        _stop(tool_proc, node)
    if tool == "record":
        recording = load_recording(out)
        assert not recording.damage and recording.runs and recording.runs[0].sensors  # finalised, with data
        assert "gone without run_end" in tool_err
    else:
        runs = json.loads(tool_out)["runs"]
        assert len(runs) == 1 and runs[0]["ended"] and runs[0]["end_reason"].startswith("node gone without run_end")
        import rerun as rr

        store = rr.chunk.RrdReader(str(out)).stream().collect()  # a complete .rrd reads
        assert store is not None


def _seen_run(tool: str, out: Path) -> bool:
    # the recorder writes the file's first chunk within its flush interval; the monitor its .rrd
    return out.exists() and out.stat().st_size > 4096
