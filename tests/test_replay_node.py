"""Replay of a REAL recording: ``tunnel-sim run`` (the tunnel node) recorded by ``daq record`` over Zenoh on
loopback, converted by ``daq replay``, and, for ``--connect``, streamed to a Rerun server process.

The physics check: the drawn plate is rebuilt from the recording's RunInfo configuration alone, so the mesh
vertex at the wing tip must carry (divided by the exaggeration) exactly the tip deflection the node published
in its truth channel; that holds only if the rebuilt structural model is the node's (same mesh, same mode
basis, normalisation and sign) and the times and decimation line up.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")

from daq.recording.reader import load_recording  # noqa: E402
from viewer.replay.convert import ReplayOptions, replay_to_rrd  # noqa: E402
from support.waiting import wait_until  # noqa: E402
from test_replay_rrd import ns, rrd_store, rrd_table, scalars, sensor_volts, write_fixture_recording  # noqa: E402

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def node_recording(tmp_path_factory) -> Path:
    if not (BIN / "tunnel-sim").exists() or not (BIN / "daq").exists():
        pytest.skip("tunnel-sim / daq entry points not installed in this environment")
    d = tmp_path_factory.mktemp("node")
    out = d / "node.mcap"
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    recorder = subprocess.Popen([str(BIN / "daq"), "record", "--out", str(out), "--connect", endpoint],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        node = subprocess.run([str(BIN / "tunnel-sim"), "run", "--fast", "--duration", "4", "--speed", "48",
                               "--alpha", "1", "--seed", "3", "--listen", endpoint, "--wait-subscriber", "20"],
                              capture_output=True, text=True, timeout=180)
        assert node.returncode == 0, node.stderr[-2000:]
        recorder.wait(timeout=60)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
    assert recorder.returncode == 0, recorder.stderr.read()[-2000:]
    return out


def test_node_recording_replays_sample_for_sample(node_recording, tmp_path):
    out = tmp_path / "node.rrd"
    summary = replay_to_rrd(node_recording, out, ReplayOptions(progress=False))
    run = load_recording(node_recording).run()
    store = rrd_store(out)
    assert set(summary.sensor_samples) == set(run.sensors) and not summary.gaps
    for name, ch in run.sensors.items():
        t, v = sensor_volts(store, name)
        np.testing.assert_array_equal(t, ns(ch.t_s))
        np.testing.assert_array_equal(v, ch.values_v.astype(np.float64))
    t, v = scalars(store, "/tunnel/speed/actual_mps")
    np.testing.assert_array_equal(v, run.state.speed_mps)
    t, v = scalars(store, "/truth/tip_deflection_m")
    np.testing.assert_array_equal(v, run.truth.tip_deflection_m)
    assert summary.events == len(run.events)


def test_mesh_tip_vertex_carries_the_nodes_tip_deflection(node_recording, tmp_path):
    from tunnel_sim.config_toml import config_from_dict

    x = 4.0
    out = tmp_path / "tip.rrd"
    summary = replay_to_rrd(node_recording, out, ReplayOptions(exaggeration=x, progress=False))
    run = load_recording(node_recording).run()
    cfg = config_from_dict(tomllib.loads(run.info.config_toml))
    pl = cfg.planform
    tip_xy = np.array([pl.semi_span_m * math.tan(math.radians(pl.leading_edge_sweep_deg)) + pl.tip_chord_m,
                       pl.semi_span_m])
    tab = rrd_table(rrd_store(out), "/plate/mesh")
    t = tab.column("sim_time").cast("int64").to_numpy()
    col = tab.column("/plate/mesh:Mesh3D:vertex_positions")
    rows = [i for i in range(len(t)) if col[i].is_valid]
    drawn_xy = np.array(col[rows[0]].as_py())[:, :2]
    j = int(np.argmin(np.linalg.norm(drawn_xy - tip_xy, axis=1)))
    assert np.linalg.norm(drawn_xy[j] - tip_xy) < 1e-6  # the tip is a vertex of the drawn mesh (float32)
    assert len(rows) == summary.mesh_frames == run.truth.t_s.size // summary.mesh_stride
    truth_at = dict(zip(ns(run.truth.t_s).tolist(), run.truth.tip_deflection_m))
    drawn = np.array([col[i].as_py()[j][2] for i in rows]) / x
    published = np.array([truth_at[int(t[i])] for i in rows])
    assert np.abs(published).max() > 1e-3  # the plate really moved (mm), so the comparison means something
    np.testing.assert_allclose(drawn, published, rtol=0, atol=2e-7 * np.abs(published).max() + 1e-9)


def test_connect_streams_to_a_running_rerun_server(tmp_path):
    exe = shutil.which("rerun", path=str(BIN)) or shutil.which("rerun")
    if exe is None:
        pytest.skip("no rerun executable")
    mcap = write_fixture_recording(tmp_path / "c.mcap", blocks=10)
    saved = tmp_path / "received.rrd"
    port = _free_port()
    server = subprocess.Popen([exe, "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        def listening() -> bool:
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", port)) == 0

        wait_until(listening, interval_s=0.1, describe=f"the rerun server listening on port {port}")
        from daq.cli import main as daq_main

        assert daq_main(["replay", str(mcap), "--connect", f"rerun+http://127.0.0.1:{port}/proxy",
                         "--no-progress"]) == 0
        expected = load_recording(mcap).run().sensors["strain"]
        seen: dict[str, object] = {"strain samples": None}

        def saved_strain():
            try:  # the server writes the file as data arrive: partial or absent until then
                _t, v = sensor_volts(rrd_store(saved), "strain")
            except Exception as exc:
                seen["strain samples"] = repr(exc)
                return None
            seen["strain samples"] = v.size
            return v if v.size == expected.values_v.size else None

        v = wait_until(lambda: (got := saved_strain()) is not None and (got,), interval_s=0.5,
                       describe=f"all {expected.values_v.size} strain samples saved by the rerun server",
                       value=lambda: seen)[0]
        np.testing.assert_array_equal(v, expected.values_v)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=10)
