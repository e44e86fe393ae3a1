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


def test_sequence_bookkeeping_is_exact_and_grows_with_the_gaps_not_the_messages():
    """A day's duplicates are still recognised, in memory of the gaps (intervals), not of every number seen."""
    from viewer.replay.log import ReplaySummary, SeenSequences, SeqTracker, TextColumn

    rng = np.random.default_rng(1)
    seen, truth = SeenSequences(), set()
    # consecutive numbers with a few gaps, some out of order, some repeated (a file's overlapping segments)
    seqs = np.arange(200_000)
    seqs = seqs[~np.isin(seqs, [1000, 1001, 50_000, 123_456])]
    stream = seqs.tolist()
    for i in rng.integers(0, len(stream) - 10, 300):
        stream[i], stream[i + 3] = stream[i + 3], stream[i]
    stream += rng.choice(seqs, 500).tolist() + [1001, 5, 1001]
    for s in stream:
        assert seen.add(int(s)) == (s not in truth)
        truth.add(int(s))
    assert len(seen) == 4  # [0, 999], [1001, 49_999], [50_001, 123_455], [123_457, 199_999]
    assert list(zip(seen.starts, seen.ends)) == [(0, 999), (1001, 49_999), (50_001, 123_455), (123_457, 199_999)]
    assert seen.add(1000) and list(zip(seen.starts, seen.ends))[0] == (0, 49_999)  # a gap filled joins two

    tracker, summary = SeqTracker(), ReplaySummary(paths=[])
    log = TextColumn(None, "/events")
    for s in (0, 1, 2, 2, 5, 3):
        tracker.accept("vwt/default/sensor/accelerometer", s, 0.0, summary, log)
    assert summary.duplicates == 1 and summary.gaps == [
        "gap: 2 message(s) missing on vwt/default/sensor/accelerometer (sequence 3..4)"]


def test_the_monitor_writes_its_file_without_a_footer_until_it_is_compacted(tmp_path):
    """Rerun's file sink keeps a footer entry per chunk in memory until the file closes (the monitor's
    growth of a MiB or more a minute): the monitor's sinks write none; the compaction at the run's end
    writes it (``RRF2FOOT`` ends a file with a footer), with every sample kept."""
    import argparse

    import rerun as rr

    from viewer.cli.monitor import _sinks_factory
    from viewer.monitor.live import compact_rrd

    path = tmp_path / "live.rrd"
    args = argparse.Namespace(save=str(path), connect=None)
    rec = rr.RecordingStream("vwt-test-footer")
    rec.set_sinks(*_sinks_factory(args, None)(0))
    t = np.arange(4000) / 2000.0
    v = np.round(np.sin(2 * np.pi * 25.0 * t) * 100.0) / 128.0
    for i in range(0, t.size, 200):
        rr.send_columns("/sensors/x", indexes=[rr.TimeColumn("sim_time", duration=t[i:i + 200])],
                        columns=rr.Scalars.columns(scalars=v[i:i + 200]), recording=rec)
    rec.flush()
    rec.disconnect()
    assert not path.read_bytes().endswith(b"RRF2FOOT\x01\x00\x00\x00")
    out = compact_rrd(path)
    assert out["status"] == "compacted", out
    assert path.read_bytes()[-12:-4] == b"RRF2FOOT"
    from test_replay_rrd import rrd_store, scalars

    _, values = scalars(rrd_store(path), "/sensors/x")
    np.testing.assert_array_equal(values, v)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")  # the monitor's files, read before compaction
def test_the_saved_file_keeps_one_live_spectrum_per_window_and_the_viewer_every_one(tmp_path):
    """In real time the monitor takes a spectrum 4 times a second; the saved file keeps one per window of
    simulated time (each sample in one spectrum), so its size is the replay's whatever the pace of the run;
    the viewer (here a second file standing in for it) gets every one."""
    from types import SimpleNamespace

    import rerun as rr

    from viewer.monitor.live import Monitor, MonitorOptions
    from viewer.replay.layout import LIVE_DOMINANT_HZ, LIVE_SPECTRUM

    saved, viewer = tmp_path / "live.rrd", tmp_path / "viewer.rrd"
    session = SimpleNamespace(get=lambda *a, **k: None)
    options = MonitorOptions(spectrum_window_s=4.0, compact_saved=False)
    monitor = Monitor(session, options,  # type: ignore[arg-type]
                      sinks=lambda i: [rr.FileSink(str(saved), write_footer=False)],
                      viewer_sinks=lambda i: [rr.FileSink(str(viewer), write_footer=False)], log=lambda line: None)
    run = monitor._new_run("default", "r1")
    fs, block = 2000.0, 500  # 0.25 s blocks: one spectrum per block, as 4 Hz in real time
    parsed = SimpleNamespace(name="accelerometer")
    t_all = np.arange(int(20 * fs)) / fs
    x = (0.5 * np.sin(2 * np.pi * 25.0 * t_all)).astype(np.float32)
    for i in range(0, x.size, block):
        m = SimpleNamespace(t0_s=t_all[i], sample_period_s=1.0 / fs)
        monitor._after_sensor(run, parsed, m, x[i:i + block], None)  # type: ignore[arg-type]
        monitor._spectrum(run)
    monitor._finish(run)
    # 20 s of simulated time: spectra from t = 4 s on (a full window), every 0.25 s: 65; saved one per 4 s
    assert run.spectra == 65 + 1  # and the final one
    from test_replay_rrd import rrd_store, rrd_table, scalars

    saved_t = rrd_table(rrd_store(saved), LIVE_SPECTRUM).column("sim_time").cast("int64").to_numpy()
    np.testing.assert_array_equal(np.sort(saved_t), [int(round((4.0 - 1 / fs + 4 * k) * 1e9)) for k in range(5)])
    assert run.spectra_saved == 5 + 1 and len(saved_t) == 5  # the final one is at the same time as the last
    viewer_t = rrd_table(rrd_store(viewer), LIVE_SPECTRUM).column("sim_time").cast("int64").to_numpy()
    assert len(set(viewer_t) | set(saved_t)) == 65 and not set(viewer_t) & set(saved_t)
    t_dom, f_dom = scalars(rrd_store(saved), LIVE_DOMINANT_HZ)  # the scalars: every time, in the file
    assert len(set(t_dom)) == 65 and np.allclose(f_dom, 25.0, atol=0.3)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_a_finished_run_keeps_its_summary_not_its_buffers(tmp_path):
    """A day of node restarts is a day of runs: each finished one keeps its statistics, not its buffers."""
    from types import SimpleNamespace

    import rerun as rr

    from viewer.monitor.live import Monitor, MonitorOptions

    session = SimpleNamespace(get=lambda *a, **k: None)
    monitor = Monitor(session, MonitorOptions(compact_saved=False),  # type: ignore[arg-type]
                      sinks=lambda i: [rr.FileSink(str(tmp_path / f"r{i}.rrd"), write_footer=False)],
                      log=lambda line: None)
    run = monitor._new_run("default", "r1")
    run.latency_s.extend(np.linspace(0.001, 0.1, 20_000).tolist())
    run.latency_max_s = 0.5
    parsed = SimpleNamespace(name="accelerometer")
    for k in range(40):
        m = SimpleNamespace(t0_s=k * 0.1, sample_period_s=0.0005)
        monitor._after_sensor(run, parsed, m, np.zeros(200, np.float32), None)  # type: ignore[arg-type]
    before = run.latency_stats()
    assert len(run.accel) > 0
    monitor._finish(run)
    assert run.latency_stats() == before and before["max_s"] == 0.5
    assert len(run.latency_s) <= 1 and not run.accel and run.plate is None
    assert run.as_dict()["latency"] == before


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_a_viewer_gets_every_live_spectrum_in_one_recording(tmp_path):
    """The viewer (a real Rerun server on loopback, saving what it receives) gets the file's spectra and the
    viewer-only ones as ONE recording: both streams carry the run's recording id."""
    import os
    import shutil
    import signal
    import sys
    from pathlib import Path
    from types import SimpleNamespace

    import rerun as rr

    from support.waiting import wait_until
    from test_replay_rrd import rrd_store, rrd_table
    from viewer.monitor.live import Monitor, MonitorOptions
    from viewer.replay.layout import LIVE_SPECTRUM

    exe = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if exe is None:
        pytest.skip("no rerun executable")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    received = tmp_path / "received.rrd"
    server = subprocess.Popen([exe, "--bind", "127.0.0.1", "--port", str(port), "--save", str(received)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        def listening() -> bool:
            with socket.socket() as c:
                return c.connect_ex(("127.0.0.1", port)) == 0

        wait_until(listening, interval_s=0.1, describe=f"the rerun server listening on port {port}")
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        monitor = Monitor(SimpleNamespace(get=lambda *a, **k: None), MonitorOptions(compact_saved=False),  # type: ignore[arg-type]
                          sinks=lambda i: [rr.FileSink(str(tmp_path / "live.rrd"), write_footer=False),
                                           rr.GrpcSink(url)],
                          viewer_sinks=lambda i: [rr.GrpcSink(url)], log=lambda line: None)
        run = monitor._new_run("default", "r1")
        fs, block = 2000.0, 500
        t_all = np.arange(int(20 * fs)) / fs
        x = (0.5 * np.sin(2 * np.pi * 25.0 * t_all)).astype(np.float32)
        for i in range(0, x.size, block):
            m = SimpleNamespace(t0_s=t_all[i], sample_period_s=1.0 / fs)
            monitor._after_sensor(run, SimpleNamespace(name="accelerometer"), m, x[i:i + block], None)  # type: ignore[arg-type]
            monitor._spectrum(run)
        monitor._finish(run)

        def spectra_received():
            try:  # written by the server as data arrive
                t = rrd_table(rrd_store(received), LIVE_SPECTRUM).column("sim_time").cast("int64").to_numpy()
            except Exception:
                return None
            return len(set(t)) == 65

        wait_until(spectra_received, timeout_s=30, interval_s=0.5, describe="the 65 spectra received by the viewer")
        (entry,) = rr.chunk.RrdReader(str(received)).recordings()
        assert entry.recording_id == "default/r1"
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=10)


def test_the_viewer_only_sinks_are_the_viewers_of_the_command_line(tmp_path):
    import argparse

    import rerun as rr

    from viewer.cli.monitor import _sinks_factory

    save_only = argparse.Namespace(save=str(tmp_path / "a.rrd"), connect=None)
    assert _sinks_factory(save_only, None, viewers_only=True)(0) == []
    both = argparse.Namespace(save=str(tmp_path / "b.rrd"), connect="rerun+http://127.0.0.1:9/proxy")
    viewers = _sinks_factory(both, "rerun+http://127.0.0.1:8/proxy", viewers_only=True)(0)
    assert [type(s) for s in viewers] == [rr.GrpcSink, rr.GrpcSink]
    assert [type(s) for s in _sinks_factory(both, None)(0)] == [rr.FileSink, rr.GrpcSink]
