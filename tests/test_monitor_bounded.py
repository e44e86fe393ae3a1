"""Issue 32, case 1: what ``daq monitor`` keeps is bounded, so a monitor left on for a day cannot exhaust the machine.

The monitor process keeps the latest :data:`viewer.monitor.run_state.LATENCY_KEPT` block latencies (and the
run's maximum), not one per block for ever; the viewer it spawns gets a memory limit (``rerun
--memory-limit``, past which Rerun drops the oldest data, and ``--server-memory-limit`` for its buffer);
the live spectrum is sent as float32. The long-run RSS slope is measured by ``benchmarks/bench_soak.py``.
"""

from __future__ import annotations

import socket
import subprocess

import numpy as np
import pytest


def test_a_run_keeps_a_bounded_number_of_latencies_and_the_true_maximum():
    from viewer.monitor.run_state import LATENCY_KEPT, MonitorRun
    from viewer.replay.log import ReplaySummary

    run = MonitorRun("default", "r", 0, rec=None, logger=None, summary=ReplaySummary(paths=[]))  # type: ignore[arg-type]
    day = 24 * 3600 * 20  # a day of two 10 Hz sensor channels
    rng = np.random.default_rng(0)
    for start in range(0, day, 10_000):
        new = rng.uniform(0.001, 0.01, 10_000).tolist()
        if start == 0:
            new[5] = 3.0  # one stall early in the day
        run.latency_s.extend(new)
        run.latency_max_s = max(max(new), run.latency_max_s or 0.0)
    assert len(run.latency_s) == LATENCY_KEPT
    stats = run.latency_stats()
    assert stats["max_s"] == 3.0 and 0.001 < stats["median_s"] < 0.01


def test_spawned_viewer_gets_the_memory_limit(monkeypatch):
    from viewer.cli import replay as replay_cli

    seen: list[list[str]] = []
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    port = server.getsockname()[1]

    def fake_popen(argv, **kwargs):  # a viewer that "starts listening" at once
        seen.append(list(argv))
        server.listen()
        return None

    monkeypatch.setattr(subprocess, "Popen", fake_popen)
    try:
        url = replay_cli.spawn_viewer(port, timeout_s=5.0, memory_limit="1GiB")
    finally:
        server.close()
    assert url == f"rerun+http://127.0.0.1:{port}/proxy"
    (argv,) = seen
    assert argv[argv.index("--memory-limit") + 1] == "1GiB"
    assert argv[argv.index("--server-memory-limit") + 1] == "1GiB"
    assert argv[argv.index("--bind") + 1] == "127.0.0.1"


def test_monitor_command_line_has_a_default_memory_limit_and_checks_it(capsys):
    import argparse

    from viewer.cli.monitor import DEFAULT_VIEWER_MEMORY_LIMIT, add_parser

    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    assert parser.parse_args(["monitor", "--spawn"]).memory_limit == DEFAULT_VIEWER_MEMORY_LIMIT
    assert parser.parse_args(["monitor", "--spawn", "--memory-limit", "25%"]).memory_limit == "25%"
    with pytest.raises(SystemExit):
        parser.parse_args(["monitor", "--spawn", "--memory-limit", "lots"])
    assert "expected a size" in capsys.readouterr().err


def test_a_saved_live_file_is_compacted_without_losing_a_sample(tmp_path):
    import rerun as rr

    from viewer.monitor.live import compact_rrd

    path = tmp_path / "live.rrd"
    rec = rr.RecordingStream("vwt-test-compact")
    rec.save(str(path))
    t = np.arange(20_000) / 2000.0
    v = np.round(np.sin(2 * np.pi * 25.0 * t) * 100.0) / 128.0  # digitised: few distinct values, as volts
    for i in range(0, t.size, 20):  # as live: small chunks (the tunnel state's 10 Hz entities: one row each)
        rr.send_columns("/sensors/x", indexes=[rr.TimeColumn("sim_time", duration=t[i:i + 20])],
                        columns=rr.Scalars.columns(scalars=v[i:i + 20]), recording=rec)
    rec.flush()
    rec.disconnect()
    out = compact_rrd(path)
    assert out["status"] == "compacted" and out["bytes_after"] < 0.6 * out["bytes_before"], out
    from test_replay_rrd import rrd_store, scalars

    times_ns, values = scalars(rrd_store(path), "/sensors/x")
    np.testing.assert_array_equal(values, v)
    np.testing.assert_array_equal(times_ns, np.round(t * 1e9).astype(np.int64))
