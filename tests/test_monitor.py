"""``daq monitor`` end to end: the tunnel node (``tunnel-sim run``), the recorder (``daq record``) and the monitor
as separate processes over real Zenoh sessions on loopback; the monitor's ``--save`` files read back with
Rerun's own reader and compared with ``daq replay`` of the recorder's MCAP and with the MCAP itself.

Wiring: the monitor and the recorder listen on their own endpoints and the node connects to both, so that
both are subscribed before the node (``--wait-subscriber``) publishes its first block.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")

from daq.recording.reader import load_recording  # noqa: E402
from viewer.replay.convert import ReplayOptions, replay_to_rrd  # noqa: E402
from support.waiting import wait_until  # noqa: E402
from test_replay_rrd import blueprint_views, ns, rrd_store, rrd_table, scalars, sensor_volts  # noqa: E402

pytestmark = pytest.mark.e2e
BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Proc:
    """A subprocess whose stderr lines are collected (so a test can wait for one)."""

    def __init__(self, argv: list[str]) -> None:
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.err: list[str] = []
        self._out: list[str] = []
        # one reader thread per pipe, each the only reader of its pipe (communicate() would race them)
        self._t = threading.Thread(target=lambda: self.err.extend(iter(self.p.stderr.readline, "")), daemon=True)
        self._t_out = threading.Thread(target=lambda: self._out.append(self.p.stdout.read()), daemon=True)
        self._t.start()
        self._t_out.start()

    def wait_line(self, text: str, timeout_s: float = 60.0) -> None:
        wait_until(lambda: any(text in line for line in self.err) or self.p.poll() is not None, timeout_s=timeout_s,
                   describe=f"{text!r} on the stderr of {self.p.args[:2]}", value=lambda: self.err[-5:])
        assert any(text in line for line in self.err), "".join(self.err)[-3000:]

    def finish(self, timeout_s: float = 90.0) -> tuple[int, str]:
        self.p.wait(timeout=timeout_s)
        self._t.join(timeout=5)
        self._t_out.join(timeout=5)
        return self.p.returncode, "".join(self._out)

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()


def _monitor(save: Path, endpoint: str, *extra: str) -> _Proc:
    return _Proc([str(BIN / "daq"), "monitor", "--save", str(save), "--zenoh-listen", endpoint, "--json", *extra])


def _recorder(out: Path, endpoint: str, *extra: str) -> _Proc:
    return _Proc([str(BIN / "daq"), "record", "--out", str(out), "--listen", endpoint, *extra])


def _node(endpoints: list[str], duration_s: float, seed: int = 3, fast: bool = True,
          listen: str | None = None) -> subprocess.Popen:
    argv = [str(BIN / "tunnel-sim"), "run", "--duration", str(duration_s), "--speed", "48", "--alpha", "1",
            "--seed", str(seed), "--listen", listen or f"tcp/127.0.0.1:{_free_port()}", "--wait-subscriber", "30"]
    argv += ["--fast"] if fast else []
    for ep in endpoints:
        argv += ["--connect", ep]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(autouse=True)
def _entry_points():
    if not (BIN / "tunnel-sim").exists() or not (BIN / "daq").exists():
        pytest.skip("tunnel-sim / daq entry points not installed in this environment")


def _cleanup(*procs) -> None:
    for p in procs:
        if isinstance(p, _Proc):
            p.kill()
        elif p.poll() is None:
            p.kill()
            p.wait()


def _sensor_series_equal(store_a, store_b, names) -> None:
    for name in names:
        ta, va = sensor_volts(store_a, name)
        tb, vb = sensor_volts(store_b, name)
        assert ta.size > 0
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(va, vb)


def test_monitored_fast_run_equals_the_replay_of_its_recording(tmp_path):
    ep_mon, ep_rec = f"tcp/127.0.0.1:{_free_port()}", f"tcp/127.0.0.1:{_free_port()}"
    live, mcap = tmp_path / "live.rrd", tmp_path / "rec.mcap"
    mon = _monitor(live, ep_mon, "--exit-on-run-end", "--duration", "150")
    rec = _recorder(mcap, ep_rec)
    node = None
    try:
        mon.wait_line("watching rig default")
        rec.wait_line("recording rig")
        node = _node([ep_mon, ep_rec], 6.0)
        _out, node_err = node.communicate(timeout=180)
        assert node.returncode == 0, node_err[-2000:]
        code, out = mon.finish()
        assert code == 0, "".join(mon.err)[-3000:]
        assert rec.finish()[0] == 0
    finally:
        _cleanup(mon, rec, *( [node] if node else []))
    (run_summary,) = json.loads(out)["runs"]
    run = load_recording(mcap).run()
    assert run_summary["run_id"] == run.info.run_id and run_summary["gaps"] == [] and run_summary["ended"]
    replayed = tmp_path / "replayed.rrd"
    replay_to_rrd(mcap, replayed, ReplayOptions(progress=False))
    s_live, s_rep = rrd_store(live), rrd_store(replayed)
    # every sensor sample, sample for sample, as the replay of the recording has it (and as the MCAP has it)
    _sensor_series_equal(s_live, s_rep, run.sensors)
    for name, ch in run.sensors.items():
        t, v = sensor_volts(s_live, name)
        np.testing.assert_array_equal(t, ns(ch.t_s))
        np.testing.assert_array_equal(v, ch.values_v.astype(np.float64))
    for entity in ("/tunnel/speed/actual_mps", "/tunnel/alpha_deg", "/truth/tip_deflection_m"):
        ta, va = scalars(s_live, entity)
        tb, vb = scalars(s_rep, entity)
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(va, vb)
    # the plate: the same drawn mesh; every frame the monitor drew is the replay's frame at that time
    tab_l, tab_r = rrd_table(s_live, "/plate/mesh"), rrd_table(s_rep, "/plate/mesh")
    col_l, col_r = (tab.column("/plate/mesh:Mesh3D:vertex_positions") for tab in (tab_l, tab_r))
    t_l = tab_l.column("sim_time").cast("int64").to_numpy()
    t_r = tab_r.column("sim_time").cast("int64").to_numpy()
    drawn = {int(t_l[i]): np.array(col_l[i].as_py()) for i in range(len(t_l)) if col_l[i].is_valid}
    assert len(drawn) == run_summary["mesh_frames"] > 0
    for i in range(len(t_r)):
        if col_r[i].is_valid and int(t_r[i]) in drawn:
            np.testing.assert_array_equal(drawn[int(t_r[i])], np.array(col_r[i].as_py()))
    # the live spectrum: the dominant frequency of the accelerometer, from the analysis's own peak finder
    from analysis.processing.spectra import dominant_peak

    acc = run.sensors["accelerometer"]
    t_dom, f_dom = scalars(s_live, "/live/dominant_hz")
    assert f_dom.size >= 1
    last_t = t_dom[-1] * 1e-9
    window = acc.values_v[(acc.t_s > last_t - 4.0 + 1e-9) & (acc.t_s <= last_t + 1e-9)].astype(float)
    expected = dominant_peak(window, 1.0 / acc.sample_period_s, 3.0, 200.0).frequency_hz
    assert f_dom[-1] == pytest.approx(expected, rel=1e-9)
    assert 3.0 <= f_dom[-1] <= 200.0
    # one layout: the replay's views, and the live spectrum beside the accelerometer
    live_views, replay_views = set(blueprint_views(live)), set(blueprint_views(replayed))
    assert replay_views <= live_views
    assert {v[2] for v in live_views - replay_views} == {"/live/spectrum/accelerometer_V", "/live"}
    # latency was measured on every sensor block
    assert run_summary["latency"]["median_s"] is not None and run_summary["latency"]["max_s"] < 30.0


def test_monitor_joins_a_run_in_progress_and_follows_a_restart(tmp_path):
    ep_mon, ep_rec = f"tcp/127.0.0.1:{_free_port()}", f"tcp/127.0.0.1:{_free_port()}"
    live, mcap = tmp_path / "live.rrd", tmp_path / "rec.mcap"
    rec = _recorder(mcap, ep_rec, "--keep-going")
    mon = node = None
    try:
        rec.wait_line("recording rig")
        ep_node = f"tcp/127.0.0.1:{_free_port()}"
        # real time, so that it is still running when the monitor is up
        node = _node([ep_rec], 25.0, seed=4, fast=False, listen=ep_node)
        rec.wait_line("daq: run ")  # the first run is being recorded: now start the monitor, which connects to it
        mon = _monitor(live, ep_mon, "--zenoh-connect", ep_node)
        mon.wait_line("daq monitor: run default/")
        assert node.poll() is None, "the first run ended before the monitor joined it"
        node.communicate(timeout=180)
        assert node.returncode == 0
        node = _node([ep_mon, ep_rec], 3.0, seed=5)  # the node restarted: a new run
        node.communicate(timeout=180)
        assert node.returncode == 0
        wait_until(lambda: sum("ended at" in line for line in mon.err) >= 1 and any(
            "new run" in line or "run default/" in line for line in mon.err[-10:]), timeout_s=60,
                   describe="the monitor saw the second run", value=lambda: mon.err[-5:])
        wait_until(lambda: sum(" ended at" in line for line in mon.err) >= 2 or mon.p.poll() is not None,
                   timeout_s=60, describe="the monitor saw both runs end", value=lambda: mon.err[-5:])
        mon.p.send_signal(signal.SIGTERM)
        code, out = mon.finish()
        assert code == 0, "".join(mon.err)[-3000:]
        rec.p.send_signal(signal.SIGTERM)
        assert rec.finish()[0] == 0
    finally:
        _cleanup(*[p for p in (mon, rec, node) if p is not None])
    runs = json.loads(out)["runs"]
    files = [Path(r["file"]) for r in runs]
    assert len(runs) == 2 and files == [live, tmp_path / "live.001.rrd"] and all(f.exists() for f in files)
    first, second = runs
    recorded = {r.run_id: r for r in load_recording(mcap).runs}
    assert set(recorded) == {first["run_id"], second["run_id"]}
    # run 1 was joined in progress: its RunInfo came from the queryable (the plate is drawn), and from the
    # first block it saw every sample equals the recording's, with no gap
    assert first["joined_at_s"] > 0.0 and first["mesh_vertices"] > 0 and first["mesh_frames"] > 0
    assert first["gaps"] == [] and first["ended"]
    run1 = recorded[first["run_id"]]
    s1 = rrd_store(files[0])
    for name, ch in run1.sensors.items():
        t, v = sensor_volts(s1, name)
        assert 0 < t.size < ch.t_s.size
        k0 = int(np.searchsorted(ns(ch.t_s), t[0]))
        np.testing.assert_array_equal(t, ns(ch.t_s[k0:]))
        np.testing.assert_array_equal(v, ch.values_v[k0:].astype(np.float64))
    # run 2 (after the restart) is its own recording, whole
    run2 = recorded[second["run_id"]]
    s2 = rrd_store(files[1])
    for name, ch in run2.sensors.items():
        t, v = sensor_volts(s2, name)
        np.testing.assert_array_equal(t, ns(ch.t_s))
        np.testing.assert_array_equal(v, ch.values_v.astype(np.float64))
    assert second["gaps"] == [] and not second["joined_at_s"]


def test_killing_the_monitor_leaves_the_recording_whole(tmp_path):
    ep_mon, ep_rec = f"tcp/127.0.0.1:{_free_port()}", f"tcp/127.0.0.1:{_free_port()}"
    mcap = tmp_path / "rec.mcap"
    mon = _monitor(tmp_path / "live.rrd", ep_mon)
    rec = _recorder(mcap, ep_rec)
    node = None
    try:
        mon.wait_line("watching rig default")
        rec.wait_line("recording rig")
        node = _node([ep_mon, ep_rec], 8.0, seed=6)
        mon.wait_line("-> ")  # the monitor is following the run
        os.kill(mon.p.pid, signal.SIGKILL)
        mon.p.wait()
        _out, err = node.communicate(timeout=180)
        assert node.returncode == 0, err[-2000:]
        assert rec.finish()[0] == 0, "".join(rec.err)[-2000:]
    finally:
        _cleanup(*[p for p in (mon, rec, node) if p is not None])
    run = load_recording(mcap).run()
    assert not run.gaps
    for ch in run.sensors.values():
        assert ch.t_s.size == 80 * 200  # 8 s of 0.1 s blocks of 200 samples: every block recorded
        np.testing.assert_allclose(np.diff(ch.t_s), ch.sample_period_s, rtol=1e-9)


def test_a_stalled_monitor_drops_samples_and_never_holds_the_publisher_back(tmp_path):
    """The monitor stops polling mid-run; the publisher (BLOCK congestion control, as the node's) goes on at its
    own pace and finishes while the monitor is stalled; the monitor then reports the samples its small ring
    overwrote as a gap, and what it shows is exactly what was published."""
    import rerun as rr

    import support.fixtures_publisher as fp
    from viewer.monitor.live import Monitor, MonitorOptions
    from daq.wire.session import open_session, zenoh_config

    ep = f"tcp/127.0.0.1:{_free_port()}"
    session = open_session(zenoh_config(listen=[ep]))
    monitor = Monitor(session, MonitorOptions(ring_messages=16), lambda i: [rr.FileSink(str(tmp_path / "s.rrd"))],
                      log=lambda line: None)
    monitor.start()
    pub = subprocess.Popen([sys.executable, str(Path(fp.__file__)), "--connect", ep, "--blocks", "200", "--period",
                            "0.01", "--wait-subscriber", "30", "--wait-gone", "0"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        def seen_blocks() -> int:
            monitor.poll()
            return sum(monitor.runs[0].summary.sensor_samples.values()) // fp.BLOCK_SAMPLES if monitor.runs else 0

        wait_until(lambda: seen_blocks() >= 20, timeout_s=60, describe="20 sensor blocks seen by the monitor")
        # stalled: no polling while the publisher has ~1.8 s of blocks left; it must finish meanwhile
        wait_until(lambda: pub.poll() is not None, timeout_s=30, describe="the publisher finishing on its own")
        assert pub.returncode == 0, pub.stderr.read()[-2000:]
        wait_until(lambda: monitor.poll() == 0 and monitor.runs[0].ended, timeout_s=30,
                   describe="the monitor draining its rings")
        (run,) = monitor.stop()
    finally:
        if pub.poll() is None:
            pub.kill()
        session.close()
    assert run.summary.gaps and all("missing on vwt/default/sensor/" in g or "truth" in g for g in run.summary.gaps)
    assert 0 < sum(run.summary.sensor_samples.values()) < 2 * 200 * fp.BLOCK_SAMPLES
    for name in ("accelerometer", "strain"):
        t, v = sensor_volts(rrd_store(tmp_path / "s.rrd"), name)
        blocks = {}
        for k in range(200):
            for key, msg in fp.block_messages("default", run.run_id, k):
                if key == f"vwt/default/sensor/{name}":
                    blocks[k] = msg
        expected = {int(np.rint((b.t0_s + i * b.sample_period_s) * 1e9)): float(np.float32(x))
                    for b in blocks.values() for i, x in enumerate(b.values)}
        assert all(expected[int(ti)] == vi for ti, vi in zip(t, v))  # what it shows is what was published


def test_cli_errors_are_one_line_and_specific(tmp_path, capsys):
    from daq.cli import main as daq_main

    assert daq_main(["monitor"]) == 2
    assert "--spawn" in capsys.readouterr().err
    assert daq_main(["monitor", "--connect", "tcp/127.0.0.1:7447"]) == 2
    assert "--zenoh-connect" in capsys.readouterr().err  # the viewer's URL is not a Zenoh endpoint
    assert daq_main(["monitor", "--save", str(tmp_path / "live.mcap")]) == 2
    assert ".rrd" in capsys.readouterr().err
    (tmp_path / "live.001.rrd").write_bytes(b"")
    assert daq_main(["monitor", "--save", str(tmp_path / "live.rrd")]) == 2
    assert "--force" in capsys.readouterr().err  # a later run's file would be overwritten
    with pytest.raises(SystemExit):
        daq_main(["monitor", "--rig", "a", "--all-rigs", "--save", str(tmp_path / "x.rrd")])
