"""One recording object for users (analysis.open_recording), its tables, and ``analysis export`` in three formats.

Checked against independent truth: the sample counts ``daq info`` reports, the configuration TOML the node
recorded (RunInfo), the dwells the analysis finds, and the volts read back from each written file.
"""

from __future__ import annotations

import importlib.util
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from analysis.calibration.io import load_calibration
from analysis.cli import main as analysis_main
from analysis.data import open_recording
from analysis.data.export import export_table
from analysis.data.frames import MissingOptionalDependency
from analysis.report.pipeline import analyse_dwells
from daq.recording.info import describe
from daq.recording.reader import load_recording

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "recordings" / "samples" / "alpha0-onset"
REC, CAL = SAMPLE / "recording.mcap", SAMPLE / "calibration.json"


def _have(*modules: str) -> bool:
    return all(importlib.util.find_spec(m) is not None for m in modules)


@pytest.fixture(scope="module")
def opened():
    return open_recording(REC)


@pytest.fixture(scope="module")
def table(opened):
    return opened.table(load_calibration(CAL))


def _daq_info_samples() -> dict[str, int]:
    return {ch["topic"].rsplit("/", 1)[-1]: ch["samples"] for ch in describe(REC)["channels"] if "samples" in ch}


def test_the_recording_object_holds_runs_channels_dwells_events_and_the_recorded_configuration(opened):
    run = opened.run()
    assert opened.run_ids == [run.run_id] == ["campaign-default-seed1"]
    assert opened.channels == ["accelerometer", "strain"] and run.channels["accelerometer"] is run.accelerometer_v
    # the configuration as recorded: the node's TOML in RunInfo, read independently here
    raw = load_recording(REC, include_truth=False).run()
    config = tomllib.loads(raw.info.config_toml)
    assert run.config["tunnel"]["turbulence"] == config["tunnel"]["turbulence"] == run.turbulence
    assert run.turbulence_intensity == config["tunnel"]["turbulence"]["intensity"]
    acc = run.instruments["accelerometer"]
    (info,) = [i for i in raw.info.instruments if i.name == "accelerometer"]
    assert (acc["x_m"], acc["y_m"], acc["sample_rate_hz"]) == (info.x_m, info.y_m, info.sample_rate_hz)
    assert acc["highpass_hz"] == config["instruments"]["accelerometer"]["highpass_hz"]
    assert run.run_info["seed"] == raw.info.seed and run.run_info["n_modes"] == raw.info.n_modes
    # the dwells are the analysis' dwells; the events are the run's
    analysed = analyse_dwells(run, load_calibration(CAL))
    assert [d.start_s for _, d in opened.dwells()] == [r.dwell.start_s for r in analysed]
    assert len(opened.events) == len(raw.events)
    with pytest.raises(ValueError, match="no run matches"):
        opened.run("nope")


def test_the_table_has_one_row_per_sample_with_state_dwell_and_calibrated_columns(opened, table):
    n = _daq_info_samples()
    assert n == {"accelerometer": 282000, "strain": 282000}
    assert table.n_rows == n["accelerometer"] == n["strain"]
    run = opened.run()
    np.testing.assert_array_equal(table.columns["accelerometer_v"], run.accelerometer_v.values)
    cal = load_calibration(CAL)
    np.testing.assert_allclose(table.columns["accelerometer_velocity_mps"],
                               run.accelerometer_v.values / cal.accelerometer_sensitivity_v_per_mps)
    assert table.units["accelerometer_velocity_mps"] == "m/s" and table.units["strain_tip_deflection_m"] == "m"
    # inside the k-th dwell the set speed is that dwell's
    for k, (_, d) in enumerate(opened.dwells()):
        sel = table.columns["dwell"] == k
        t = table.columns["time_s"][sel]
        assert t.min() >= d.start_s and t.max() < d.end_s
        assert np.all(table.columns["speed_set_mps"][sel] == d.speed_set_mps)
        assert np.all(table.columns["alpha_deg"][sel] == d.alpha_deg)
    assert np.sum(table.columns["dwell"] >= 0) > 0.1 * table.n_rows


@pytest.mark.skipif(not _have("pandas"), reason="pandas not installed (pip install '.[data]')")
def test_to_pandas_carries_units_and_the_run_id(opened):
    df = opened.to_pandas(load_calibration(CAL))
    assert len(df) == _daq_info_samples()["accelerometer"]
    assert df.attrs["units"]["speed_mps"] == "m/s" and df.attrs["run_ids"] == ["campaign-default-seed1"]
    assert set(df["run_id"].unique()) == {"campaign-default-seed1"}


@pytest.mark.skipif(not _have("xarray"), reason="xarray not installed (pip install '.[data]')")
def test_to_xarray_carries_units_and_the_run_id(opened):
    ds = opened.to_xarray(load_calibration(CAL))
    assert ds.sizes["sample"] == _daq_info_samples()["strain"]
    assert ds["speed_mps"].attrs["units"] == "m s-1" and ds["time_s"].attrs["units"] == "s"
    assert ds.attrs["run_ids"] == "campaign-default-seed1"


def test_csv_export_rows_equal_the_samples_and_read_back(tmp_path, table, capsys):
    out = tmp_path / "all.csv"
    assert analysis_main(["export", str(REC), "--calibration", str(CAL), "--format", "csv", "--out", str(out)]) == 0
    assert f"{table.n_rows} samples" in capsys.readouterr().out
    lines = out.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    header, *rows = [ln for ln in lines if not ln.startswith("#")]
    assert len(rows) == _daq_info_samples()["accelerometer"]
    assert "# column speed_mps: unit m/s; actual test-section speed" in comments
    names = header.split(",")
    k = names.index("accelerometer_v")
    volts = np.array([float(r.split(",")[k]) for r in rows[:5000]], dtype=np.float32)
    np.testing.assert_array_equal(volts, table.columns["accelerometer_v"][:5000].astype(np.float32))


@pytest.mark.skipif(not _have("pyarrow"), reason="pyarrow not installed: pip install '.[export]'")
def test_parquet_export_rows_and_units(tmp_path, table):
    import pyarrow.parquet as pq

    out = tmp_path / "all.parquet"
    assert analysis_main(["export", str(REC), "--calibration", str(CAL), "--format", "parquet", "--out", str(out)]) == 0
    pt = pq.read_table(out)
    assert pt.num_rows == _daq_info_samples()["accelerometer"]
    assert pt.schema.field("strain_tip_deflection_m").metadata[b"units"] == b"m"
    assert b"campaign-default-seed1" in pt.schema.metadata[b"run_ids"]
    np.testing.assert_array_equal(pt.column("strain_v").to_numpy(), table.columns["strain_v"])


@pytest.mark.skipif(not _have("xarray", "h5netcdf"), reason="xarray/h5netcdf not installed: pip install '.[export]'")
def test_netcdf_export_rows_and_units(tmp_path, table):
    import xarray as xr

    out = tmp_path / "all.nc"
    assert analysis_main(["export", str(REC), "--calibration", str(CAL), "--format", "netcdf", "--out", str(out)]) == 0
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds.sizes["sample"] == _daq_info_samples()["strain"]
        assert ds["accelerometer_velocity_mps"].attrs["units"] == "m s-1"
        assert ds["run_id"].attrs["flag_meanings"] == "campaign-default-seed1"
        np.testing.assert_array_equal(ds["dwell"].values, table.columns["dwell"])


def test_a_missing_extra_is_named(tmp_path, table, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow now raises ImportError
    with pytest.raises(MissingOptionalDependency, match=r'pip install "\.\[export\]"'):
        export_table(table, "parquet", tmp_path / "x.parquet")
    assert analysis_main(["export", str(REC), "--format", "parquet", "--out", str(tmp_path / "x.parquet")]) == 2
    assert "pip install" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_export_refuses_bad_inputs_with_one_line(tmp_path, capsys):
    assert analysis_main(["export", str(tmp_path / "none.mcap"), "--format", "csv", "--out", str(tmp_path / "x")]) == 2
    assert analysis_main(["export", str(REC), "--format", "csv", "--out", str(tmp_path / "no" / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "no such directory" in err and "Traceback" not in err


def test_several_runs_are_stacked_with_their_run_ids_and_their_own_dwells():
    from dataclasses import replace

    from analysis.data.opened import RecordingFile
    from analysis.data.samples import sample_table
    from support.synthetic import DwellSpec, synthetic_sweep

    a = replace(synthetic_sweep(np.random.default_rng(1), [DwellSpec(30.0, 0.0, duration_s=20.0)]), run_id="run-a")
    b = replace(synthetic_sweep(np.random.default_rng(2), [DwellSpec(34.0, 1.0, duration_s=20.0),
                                                           DwellSpec(36.0, 1.0, duration_s=20.0)]), run_id="run-b")
    rec = RecordingFile(Path("two-runs.mcap"), (a, b))
    table = rec.table()
    n_a, n_b = a.accelerometer_v.values.size, b.accelerometer_v.values.size
    assert table.n_rows == n_a + n_b and table.attrs["run_ids"] == ["run-a", "run-b"]
    run = table.columns["run_id"]
    assert np.all(run[:n_a] == "run-a") and np.all(run[n_a:] == "run-b")
    dwell = table.columns["dwell"]
    assert set(dwell[:n_a]) == {-1, 0} and set(dwell[n_a:]) == {-1, 0, 1}  # each run counts its own dwells
    assert np.all(table.columns["speed_set_mps"][n_a:][dwell[n_a:] == 1] == 36.0)
    np.testing.assert_array_equal(table.columns["strain_v"][n_a:], sample_table(b).columns["strain_v"])
    assert [rid for rid, _ in rec.dwells()] == ["run-a", "run-b", "run-b"]


def test_opening_what_is_not_a_recording_is_one_classed_error(tmp_path):
    from analysis import AnalysisInputError

    with pytest.raises(AnalysisInputError, match="no such file"):
        open_recording(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(AnalysisInputError, match="junk.mcap"):
        open_recording(junk)
    with pytest.raises(AnalysisInputError, match="rig"):
        open_recording(REC, rig="no-such-rig")
