"""Replay (viewer.replay.convert): the produced .rrd read back with Rerun's own reader, checked against the MCAP.

Recordings are made with the DAQ's offline recorder (``daq.recorder.recorder.Recorder(session=None)``) from the
fixture publisher's messages (``tests/support/fixtures_publisher.block_messages``: sines on both sensors, 10 modal
coordinates at 200 Hz, tunnel state at 10 Hz), plus run-start/alarm/run-end events. Every expected
number is recomputed from the MCAP through ``daq.recording.reader.load_recording`` and, for the plate, from the
structural model rebuilt from the recording's RunInfo configuration.
"""

from __future__ import annotations

import json
import tempfile
import tomllib
from pathlib import Path

import numpy as np
import pytest

import support.fixtures_publisher as fp  # noqa: E402

rr = pytest.importorskip("rerun")

from daq import wire  # noqa: E402
from daq.cli import main as daq_main  # noqa: E402
from daq.recording.mcapfile import TruncatedMcapError  # noqa: E402
from daq.recording.reader import load_recording  # noqa: E402
from daq.recorder.recorder import Recorder, RecorderOptions  # noqa: E402
from viewer.replay.convert import (ReplayError, ReplayOptions, deflection_colors, mesh_decimation_stride,  # noqa: E402
                        replay_to_rrd)

RIG = "default"
CONFIG_TOML = "[instruments.daq]\nsample_rate_hz = 2000.0\n"  # the defaults otherwise (10 modes)


def write_fixture_recording(out: Path, blocks: int = 30, truth: bool = True, run_id: str = "run-a",
                            skip_strain_block: int | None = None, extra_run: str | None = None,
                            chunk_size_bytes: int = 1024 * 1024, rotate_size_bytes: int | None = None) -> Path:
    """A recording of ``blocks`` 0.1 s blocks; optional: no truth, one strain block dropped, a second run."""
    rec = Recorder(None, RecorderOptions(out=out, rig=RIG, force=True, chunk_size_bytes=chunk_size_bytes,
                                         rotate_size_bytes=rotate_size_bytes), log=lambda line: None)
    rec.start()
    for rid in [run_id] + ([extra_run] if extra_run else []):
        info = wire.RunInfo(
            rig=RIG, run_id=rid, node="fixture", description="tests (fixture messages)", config_toml=CONFIG_TOML,
            n_modes=fp.N_MODES, schema_version=wire.SCHEMA_VERSION,
            instruments=[wire.InstrumentInfo(name="accelerometer", kind="velocity_accelerometer", x_m=0.355, y_m=0.33,
                                             unit="V", sample_rate_hz=fp.SAMPLE_RATE_HZ),
                         wire.InstrumentInfo(name="strain", kind="strain_gauge", x_m=0.1905, y_m=0.02, unit="V",
                                             sample_rate_hz=fp.SAMPLE_RATE_HZ)])
        rec.write_sample(wire.run_key(RIG), info.SerializeToString())
        seq = 0

        def event(kind: int, text: str, t_s: float, payload: str = "") -> None:
            nonlocal seq
            rec.write_sample(wire.event_key(RIG), wire.Event(rig=RIG, run_id=rid, sequence=seq, t_s=t_s, kind=kind,  # noqa: B023
                                                             text=text, payload_json=payload).SerializeToString())
            seq += 1

        event(wire.EventKind.RUN_START, "run started", 0.0)
        n = blocks if rid == run_id else 5
        for k in range(n):
            for key, msg in fp.block_messages(RIG, rid, k):
                if key == wire.truth_key(RIG) and not truth:
                    continue
                if key == wire.sensor_key(RIG, "strain") and k == skip_strain_block:
                    continue
                rec.write_sample(key, msg.SerializeToString())
            if k == n // 2:
                event(wire.EventKind.ALARM, "tip deflection over limit", k * 0.1, '{"tip_m": 0.01}')
        event(wire.EventKind.RUN_END, "run ended", n * 0.1)
    rec.stop()
    return out


# ------------------------------------------------------------------------------------------- rrd reading
def rrd_store(path: Path):
    return rr.chunk.RrdReader(str(path)).stream().collect()


def rrd_table(store, entity: str):
    return store.reader(index="sim_time", contents=entity).to_arrow_table()


def scalars(store, entity: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time ns, value) of a Scalars entity, sorted by time."""
    tab = rrd_table(store, entity)
    t = tab.column("sim_time").cast("int64").to_numpy()
    col = tab.column(f"{entity}:Scalars:scalars").to_pylist()
    keep = [i for i, c in enumerate(col) if c]
    v = np.array([col[i][0] for i in keep])
    t = t[keep]
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def series(store, entity: str, label: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time ns, value) of the series named ``label`` of a multi-series Scalars entity, sorted by time;
    the rows where it has no sample (NaN) are left out. Read chunk by chunk: every row, also two rows at
    one time (a dataframe query would keep one of them)."""
    names, t_all, v_all = None, [], []
    for chunk in store.stream().to_chunks():
        if str(chunk.entity_path) != entity:
            continue
        batch = chunk.to_record_batch().to_pydict()
        if chunk.is_static:
            names = batch.get("SeriesLines:names", [names])[-1] or names
        elif "Scalars:scalars" in batch:
            t_all += [int(x.value) for x in batch["sim_time"]]
            v_all += batch["Scalars:scalars"]
    assert names is not None, f"{entity}: no series names"
    i = names.index(label)
    keep = [k for k, c in enumerate(v_all) if c and len(c) == len(names) and not np.isnan(c[i])]
    t = np.array([t_all[k] for k in keep], dtype=np.int64)
    v = np.array([v_all[k][i] for k in keep])
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def sensor_volts(store, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time ns, V) of one sensor's series of ``/sensors/voltage_V``."""
    return series(store, "/sensors/voltage_V", f"{name}, V")


def sensor_physical(store, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time ns, physical value) of one calibrated sensor's series of ``/sensors/physical``."""
    from viewer.replay.layout import PHYSICAL

    return series(store, "/sensors/physical", PHYSICAL[name][1])


def ns(t_s: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(t_s) * 1e9).astype(np.int64)


def blueprint_views(path: Path) -> list[tuple[str, str, str]]:
    """(class, display name, origin) of every view of the .rrd's blueprint."""
    reader = rr.chunk.RrdReader(str(path))
    (bp,) = reader.blueprints()
    tab = reader.stream(store=bp).collect().reader(index="log_time", contents="/view/**").to_arrow_table()
    views = {}
    for name in tab.column_names:
        for field in ("class_identifier", "display_name", "space_origin"):
            if name.endswith(f":ViewBlueprint:{field}"):
                cell = next(c for c in tab.column(name).to_pylist() if c)
                views.setdefault(name.split(":")[0], {})[field] = cell[0]
    return sorted((v["class_identifier"], v.get("display_name", ""), v["space_origin"]) for v in views.values())


def blueprint_visible_series(path: Path) -> dict[str, list[bool]]:
    """Display name -> the ``visible_series`` override of each view that has one."""
    reader = rr.chunk.RrdReader(str(path))
    (bp,) = reader.blueprints()
    tab = reader.stream(store=bp).collect().reader(index="log_time", contents="/view/**").to_arrow_table()
    names = {c.split(":")[0]: next(v for v in tab.column(c).to_pylist() if v)[0]
             for c in tab.column_names if c.endswith(":ViewBlueprint:display_name")}
    out = {}
    for c in tab.column_names:
        if c.endswith(":SeriesLines:visible_series"):
            view = c.split("/ViewContents")[0]
            out[names[view]] = next(v for v in tab.column(c).to_pylist() if v)
    return out


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    mcap = write_fixture_recording(d / "run.mcap", skip_strain_block=7)
    out = d / "run.rrd"
    summary = replay_to_rrd(mcap, out, ReplayOptions(exaggeration=5.0, lattice=True, progress=False))
    return mcap, out, summary, rrd_store(out)


# ------------------------------------------------------------------------------------------------ tests
def test_sensor_series_match_the_mcap_sample_for_sample(converted):
    mcap, _out, summary, store = converted
    run = load_recording(mcap).run()
    for name, ch in run.sensors.items():
        t, v = sensor_volts(store, name)
        assert t.size == ch.t_s.size == summary.sensor_samples[name]
        np.testing.assert_array_equal(t, ns(ch.t_s))  # seconds on a duration timeline, not ns taken as s
        np.testing.assert_array_equal(v, ch.values_v.astype(np.float64))  # the digitised volts, exact
    # one strain block of 200 samples was dropped: fewer samples, and the gap is logged as a warning
    assert summary.sensor_samples["strain"] == summary.sensor_samples["accelerometer"] - fp.BLOCK_SAMPLES
    assert any("strain" in g and "sequence 7..7" in g for g in summary.gaps)


def test_tunnel_state_and_events(converted):
    mcap, _out, _summary, store = converted
    run = load_recording(mcap).run()
    st = run.state
    for entity, expected in (("/tunnel/speed/set_mps", st.speed_set_mps), ("/tunnel/speed/actual_mps", st.speed_mps),
                             ("/tunnel/alpha_deg", st.alpha_deg), ("/tunnel/run_state", st.run_state)):
        t, v = scalars(store, entity)
        np.testing.assert_array_equal(t, ns(st.t_s))
        np.testing.assert_array_equal(v, np.asarray(expected, dtype=np.float64))
    tab = rrd_table(store, "/events")
    texts = [c[0] for c in tab.column("/events:TextLog:text").to_pylist()]
    levels = [c[0] for c in tab.column("/events:TextLog:level").to_pylist()]
    times = tab.column("sim_time").cast("int64").to_numpy()
    for e in run.events:
        i = next(i for i, s in enumerate(texts) if s.startswith(f"[{e.kind}] {e.text}"))
        assert times[i] == ns(e.t_s)
        assert levels[i] == ("ERROR" if e.kind == "alarm" else "INFO")
    assert any(lvl == "WARN" and "gap" in s for s, lvl in zip(texts, levels))


def drawn_mesh(model, cfg):
    """The default drawn mesh recomputed here: the planform on half the structural divisions, each of its
    vertices a structural vertex (index into the model's vertices)."""
    from tunnel_sim.structure import planform_from_config
    from tunnel_sim.structure.mesh import build_plate_mesh

    mesh = build_plate_mesh(planform_from_config(cfg.planform), cfg.mesh.divisions // 2)
    pts = mesh.p.T
    d = np.linalg.norm(pts[:, None, :] - model.mesh_points_m[None, :, :], axis=2)
    assert d.min(axis=1).max() < 1e-12  # nested: the drawn deflections are the model's own vertex values
    return pts, mesh.t.T, d.argmin(axis=1)


def test_plate_mesh_is_the_modal_reconstruction_at_its_times(converted):
    from tunnel_sim.config_toml import config_from_dict
    from tunnel_sim.structure import load_structural_model

    mcap, _out, summary, store = converted
    run = load_recording(mcap).run()
    cfg = config_from_dict(tomllib.loads(run.info.config_toml))
    model = load_structural_model(cfg)
    pts, tri_expected, j = drawn_mesh(model, cfg)
    assert summary.mesh_vertices == pts.shape[0] == 21 < model.mesh_points_m.shape[0]
    tr = run.truth
    stride = mesh_decimation_stride(tr.sample_period_s, 100.0)
    assert stride == 2 and summary.mesh_frames == tr.t_s.size // stride
    tab = rrd_table(store, "/plate/mesh")
    t = tab.column("sim_time").cast("int64").to_numpy()
    pos_col = tab.column("/plate/mesh:Mesh3D:vertex_positions")
    rows = [i for i in range(len(t)) if pos_col[i].is_valid]
    assert len(rows) == summary.mesh_frames
    np.testing.assert_array_equal(np.sort(t[rows]), ns(tr.t_s[::stride]))
    # the topology is static, the vertex positions are not (a static one would hide the motion)
    assert "static=True" in next(line for line in store.summary().splitlines()
                                 if line.startswith("/plate/mesh ") and "triangle_indices" in line)
    assert all("static=False" in line for line in store.summary().splitlines() if "vertex_positions" in line)
    tri = np.array(next(c for c in tab.column("/plate/mesh:Mesh3D:triangle_indices").to_pylist() if c))
    np.testing.assert_array_equal(tri, tri_expected)
    amplitude = 0.0
    for k in (0, 37, 150, summary.mesh_frames - 1):
        i = rows[int(np.nonzero(t[rows] == ns(tr.t_s[k * stride]))[0][0])]
        pos = np.array(pos_col[i].as_py())
        w = model.vertex_w[j] @ tr.q_modal[k * stride]
        np.testing.assert_allclose(pos[:, :2], pts, atol=1e-7)  # float32 storage
        np.testing.assert_allclose(pos[:, 2], 5.0 * w, atol=1e-6 * max(1e-9, np.abs(5 * w).max()) + 1e-9)
        amplitude = max(amplitude, np.abs(w).max())
    assert amplitude > 1e-4  # the fixture's modes move the plate by a visible fraction of a millimetre


def test_vertex_colours_follow_the_true_deflection(converted):
    from tunnel_sim.config_toml import config_from_dict
    from tunnel_sim.structure import load_structural_model

    mcap, _out, summary, store = converted
    run = load_recording(mcap).run()
    cfg = config_from_dict(tomllib.loads(run.info.config_toml))
    model = load_structural_model(cfg)
    _pts, _tri, jv = drawn_mesh(model, cfg)
    w_all = run.truth.q_modal[::2] @ model.vertex_w[jv].T
    assert summary.mesh_w_max_m == pytest.approx(np.abs(w_all).max(), rel=1e-12)
    k = int(np.argmax(np.abs(w_all).max(axis=1)))  # the frame of the largest deflection
    tab = rrd_table(store, "/plate/mesh")
    t = tab.column("sim_time").cast("int64").to_numpy()
    i = int(np.nonzero((t == ns(run.truth.t_s[2 * k])) & np.array([c.is_valid for c in
                                                                       tab.column("/plate/mesh:Mesh3D:vertex_colors")]))[0][0])
    colors = np.array(tab.column("/plate/mesh:Mesh3D:vertex_colors")[i].as_py(), dtype=np.uint64)
    rgba = np.stack([(colors >> 24) & 255, (colors >> 16) & 255, (colors >> 8) & 255, colors & 255], axis=1)
    j = int(np.argmax(np.abs(w_all[k])))
    expected = deflection_colors(w_all[k], summary.mesh_w_max_m)
    np.testing.assert_array_equal(rgba, expected)
    # the extreme vertex is a saturated end of the map: red when up, blue when down
    assert tuple(rgba[j, :3]) == ((180, 4, 38) if w_all[k, j] > 0 else (59, 76, 192))


def test_structural_mesh_on_request(tmp_path, converted):
    from tunnel_sim.config_toml import config_from_dict
    from tunnel_sim.structure import load_structural_model

    mcap, _out, summary, _store = converted
    out = tmp_path / "full.rrd"
    full = replay_to_rrd(mcap, out, ReplayOptions(mesh_divisions=0, progress=False))
    run = load_recording(mcap).run()
    model = load_structural_model(config_from_dict(tomllib.loads(run.info.config_toml)))
    assert full.mesh_vertices == model.mesh_points_m.shape[0] and full.mesh_frames == summary.mesh_frames
    tab = rrd_table(rrd_store(out), "/plate/mesh")
    t = tab.column("sim_time").cast("int64").to_numpy()
    col = tab.column("/plate/mesh:Mesh3D:vertex_positions")
    i = next(i for i in range(len(t)) if col[i].is_valid and t[i] == ns(run.truth.t_s[74]))
    pos = np.array(col[i].as_py())
    np.testing.assert_allclose(pos[:, :2], model.mesh_points_m, atol=1e-7)
    w = model.vertex_w @ run.truth.q_modal[74]
    np.testing.assert_allclose(pos[:, 2], 5.0 * w, atol=1e-6 * np.abs(5 * w).max() + 1e-9)
    # the default drawn plate is the smaller file, by about the vertex ratio of the mesh frames
    assert out.stat().st_size > 2 * _out.stat().st_size


def test_sensor_markers_and_lattice(converted):
    mcap, _out, summary, store = converted
    run = load_recording(mcap).run()
    tab = store.reader(index=None, contents="/plate/**").to_arrow_table()
    labels = tab.column("/plate/sensors:Points3D:labels").to_pylist()[0]
    assert labels == [i.name for i in run.info.instruments]
    strips = tab.column("/plate/lattice:LineStrips3D:strips").to_pylist()[0]
    assert len(strips) == summary.lattice_panels == 120  # the paper's lattice: 120 plate panels
    pts = rrd_table(store, "/plate/sensors")
    first = next(c for c in pts.column("/plate/sensors:Points3D:positions").to_pylist() if c)
    np.testing.assert_allclose(np.array(first)[:, :2], [[i.x_m, i.y_m] for i in run.info.instruments], atol=1e-7)


def test_blueprint_lays_out_plate_plots_and_log(converted):
    _mcap, out, _summary, _store = converted
    views = blueprint_views(out)
    classes = [v[0] for v in views]
    origins = {v[2] for v in views}
    assert classes.count("3D") == 1 and "TextLog" in classes
    assert {"/plate", "/sensors/voltage_V", "/tunnel/speed", "/events"} <= origins
    # one plot per sensor, on the shared rows, each showing its own series (accelerometer first)
    assert [v[1] for v in views if v[2] == "/sensors/voltage_V"] == ["accelerometer (V)", "strain (V)"]
    assert blueprint_visible_series(out) == {"accelerometer (V)": [True, False], "strain (V)": [False, True]}
    assert any("x5" in v[1] for v in views if v[0] == "3D")  # the exaggeration is stated


def test_exaggeration_scales_only_z(tmp_path, converted):
    mcap, _out, _summary, store5 = converted
    out = tmp_path / "x2.rrd"
    replay_to_rrd(mcap, out, ReplayOptions(exaggeration=2.0, progress=False))
    store2 = rrd_store(out)
    p5 = rrd_table(store5, "/plate/mesh").column("/plate/mesh:Mesh3D:vertex_positions")
    p2 = rrd_table(store2, "/plate/mesh").column("/plate/mesh:Mesh3D:vertex_positions")
    a5 = np.array(next(c for c in p5.to_pylist()[40:] if c))
    a2 = np.array(next(c for c in p2.to_pylist()[40:] if c))
    np.testing.assert_allclose(a2[:, :2], a5[:, :2])
    np.testing.assert_allclose(a2[:, 2] * 2.5, a5[:, 2], rtol=1e-6, atol=1e-9)


def test_recording_without_truth_converts_without_mesh(tmp_path):
    mcap = write_fixture_recording(tmp_path / "notruth.mcap", truth=False)
    out = tmp_path / "notruth.rrd"
    summary = replay_to_rrd(mcap, out, ReplayOptions(progress=False))
    store = rrd_store(out)
    assert not summary.has_mesh and summary.truth_samples == 0
    assert "/plate" not in store.summary()
    run = load_recording(mcap).run()
    t, v = sensor_volts(store, "accelerometer")
    np.testing.assert_array_equal(v, run.sensors["accelerometer"].values_v)
    assert "3D" not in [c for c, _n, _o in blueprint_views(out)]
    assert any("no truth channel" in n for n in summary.notes)


def test_truncated_recording_is_recovered_and_says_what_was_lost(tmp_path):
    from daq.recording.recover import recover

    full = write_fixture_recording(tmp_path / "full.mcap", blocks=300, chunk_size_bytes=64 * 1024)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])  # recorder killed: no summary, no footer, a partial chunk
    with pytest.raises(TruncatedMcapError, match="daq recover"):
        replay_to_rrd(cut, tmp_path / "refused.rrd", ReplayOptions(progress=False, recover=False))
    out = tmp_path / "cut.rrd"
    summary = replay_to_rrd(cut, out, ReplayOptions(progress=False))
    assert len(summary.recovered) == 1 and summary.recovered[0]["lost_bytes"] > 0
    assert summary.paths == [cut] and not list(Path(tempfile.gettempdir()).glob("vwt-replay-*/recovered-*"))
    expected = load_recording(recover(cut, tmp_path / "fixed.mcap").output_path).run()
    n_full = load_recording(full).run().sensors["accelerometer"].t_s.size
    store = rrd_store(out)
    t, v = sensor_volts(store, "accelerometer")
    assert 0 < t.size == expected.sensors["accelerometer"].t_s.size < n_full
    np.testing.assert_array_equal(v, expected.sensors["accelerometer"].values_v)
    tab = rrd_table(store, "/events")
    warn = [s[0] for s, lvl in zip(tab.column("/events:TextLog:text").to_pylist(),
                                   tab.column("/events:TextLog:level").to_pylist()) if lvl[0] == "WARN"]
    assert any("truncated" in s and "lost" in s for s in warn)
    # cut inside the first chunk: nothing complete to recover, and the error says so
    early = tmp_path / "early.mcap"
    early.write_bytes(data[:2000])
    with pytest.raises(ReplayError, match="truncated.*recovered 0 messages.*Nothing"):
        replay_to_rrd(early, tmp_path / "early.rrd", ReplayOptions(progress=False))


def test_segmented_recording_is_replayed_whole(tmp_path):
    from daq.recording.segments import existing_segments

    mcap = write_fixture_recording(tmp_path / "seg.mcap", blocks=120, chunk_size_bytes=16 * 1024,
                                   rotate_size_bytes=40 * 1024)
    files = existing_segments(mcap)
    assert len(files) >= 3
    summary = replay_to_rrd(mcap, tmp_path / "seg.rrd", ReplayOptions(progress=False))
    assert summary.paths == files
    run = load_recording(mcap).run()
    t, v = sensor_volts(rrd_store(tmp_path / "seg.rrd"), "strain")
    assert t.size == 120 * fp.BLOCK_SAMPLES and not summary.gaps
    np.testing.assert_array_equal(v, run.sensors["strain"].values_v)
    assert summary.mesh_frames == run.truth.t_s.size // 2


def test_other_runs_are_reported_and_selectable(tmp_path):
    mcap = write_fixture_recording(tmp_path / "two.mcap", blocks=10, extra_run="run-b")
    s_a = replay_to_rrd(mcap, tmp_path / "a.rrd", ReplayOptions(progress=False))
    assert s_a.run_id == "run-a" and "default/run-b" in s_a.other_runs
    assert any("--run" in n for n in s_a.notes)
    s_b = replay_to_rrd(mcap, tmp_path / "b.rrd", ReplayOptions(progress=False, run_id="run-b"))
    assert s_b.sensor_samples["accelerometer"] == 5 * fp.BLOCK_SAMPLES
    with pytest.raises(ReplayError, match="no run 'nope'"):
        replay_to_rrd(mcap, tmp_path / "c.rrd", ReplayOptions(progress=False, run_id="nope"))


def test_cli_with_calibration_gives_physical_units(tmp_path, capsys):
    from analysis.calibration.factors import Calibration
    from analysis.calibration.io import save_calibration

    mcap = write_fixture_recording(tmp_path / "cal.mcap", blocks=10)
    cal = Calibration(accelerometer_sensitivity_v_per_mps=0.8, accelerometer_sensitivity_uncertainty_v_per_mps=0.01,
                      accelerometer_ac_coupling_hz=0.3, strain_factor_m_per_v=0.004,
                      strain_factor_uncertainty_m_per_v=1e-4, strain_baseline_v=0.25)
    save_calibration(cal, tmp_path / "cal.json")
    out = tmp_path / "cal.rrd"
    code = daq_main(["replay", str(mcap), "--save", str(out), "--calibration", str(tmp_path / "cal.json"),
                     "--exaggeration", "3", "--no-progress", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["exaggeration"] == 3.0 and sorted(summary["calibrated"]) == ["accelerometer", "strain"]
    run = load_recording(mcap).run()
    store = rrd_store(out)
    # physical units are logged rounded to float32 (issue 32: float64 only adds incompressible mantissa noise)
    _t, vel = sensor_physical(store, "accelerometer")
    np.testing.assert_allclose(vel, run.sensors["accelerometer"].values_v / 0.8, rtol=1.2e-7)
    _t, tip = sensor_physical(store, "strain")
    np.testing.assert_allclose(tip, 0.004 * (run.sensors["strain"].values_v.astype(float) - 0.25), rtol=1.2e-7)


def test_cli_errors_are_specific(tmp_path, capsys):
    mcap = write_fixture_recording(tmp_path / "e.mcap", blocks=2)
    assert daq_main(["replay", str(mcap), "--no-progress"]) == 2
    assert "--save OUT.rrd" in capsys.readouterr().err
    garbage = tmp_path / "g.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    assert daq_main(["replay", str(garbage), "--save", str(tmp_path / "g.rrd"), "--no-progress"]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    (tmp_path / "exists.rrd").write_bytes(b"")
    assert daq_main(["replay", str(mcap), "--save", str(tmp_path / "exists.rrd"), "--no-progress"]) == 2
    assert "--force" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        daq_main(["replay", str(mcap), "--save", str(tmp_path / "x.rrd"), "--exaggeration", "-1"])


def test_colour_map_and_stride():
    c = deflection_colors(np.array([-2.0, -1.0, 0.0, 0.5, 1.0]), 1.0)
    assert tuple(c[0, :3]) == tuple(c[1, :3]) == (59, 76, 192)  # saturates below -scale
    assert tuple(c[2, :3]) == (221, 221, 221) and tuple(c[4, :3]) == (180, 4, 38)
    # half way up: linear between the grey of 0 and the red of +scale
    np.testing.assert_array_equal(c[3, :3], np.round((np.array([221, 221, 221]) + [180, 4, 38]) / 2))
    assert (c[:, 3] == 255).all()
    assert mesh_decimation_stride(1 / 200, 100.0) == 2 and mesh_decimation_stride(1 / 200, 500.0) == 1
    assert mesh_decimation_stride(1 / 2000, 60.0) == 33
