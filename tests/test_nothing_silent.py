"""Issue 32, cases 9-10: nothing wrong in silence.

Case 9: sensor blocks whose length is not the run's declared block size (``instruments.daq.block_samples``
of the RunInfo) are flagged, kept out of the data and the analysis, and ``daq info`` counts them. Case 10:
every set point of the sweep is either analysed or listed in ``skipped_dwells`` with the reason: a dwell cut
by the end of the recording, one lost in a gap, one that touches lost data.

The recordings are real MCAP files written by the DAQ's recorder (:mod:`support.synthetic_mcap`) from
synthetic sweeps with a known static deflection and LCO amplitude.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json

import numpy as np
import pytest

from analysis.inputs.recording import Event, Recording
from support.synthetic import DwellSpec, synthetic_calibration, synthetic_sweep
from support.synthetic_mcap import write_recording_mcap

H = 0.00239
SPEEDS = (40.0, 44.0, 48.0, 52.0)
STATIC_TIP_M = 0.073 * H


def _specs(duration_s: float = 20.0):
    return [DwellSpec(u, 0.0, (0.3 * H,) if u > 46 else (), 23.0, 27.0, 0.02, 0.05 * H, STATIC_TIP_M, duration_s)
            for u in SPEEDS]


def _with_commands(rec: Recording) -> Recording:
    """The sweep's set points as the node records them: ``command`` events with action ``set_speed``."""
    events = tuple(Event(e.time_s, "command", {"action": "set_speed", "ok": True,
                                               "params": {"speed_mps": e.payload["speed_mps"]}})
                   for e in rec.events)
    return dataclasses.replace(rec, events=events)


@pytest.fixture(scope="module")
def cal_json(tmp_path_factory):
    d = tmp_path_factory.mktemp("silent")
    cal = write_recording_mcap(synthetic_calibration(np.random.default_rng(2)), d / "cal.mcap")
    from analysis.cli import main

    assert main(["calibrate", str(cal), "--out", str(d / "cal.json")]) == 0
    return d / "cal.json"


def _lco(path, cal_json, capsys) -> tuple[int, dict, list[str]]:
    from analysis.cli import main

    capsys.readouterr()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["lco", str(path), "--calibration", str(cal_json), "--json"])
    err = capsys.readouterr().err.splitlines()
    return code, (json.loads(buf.getvalue()) if code == 0 else {}), err


def _daq_info(path) -> dict:
    from daq.recording.info import describe

    return describe(path)


# ---------------------------------------------------------------- case 9: blocks of the wrong length

def test_short_strain_blocks_are_counted_by_daq_info_and_kept_out_of_the_static_deflection(tmp_path, cal_json,
                                                                                            capsys):
    rec = synthetic_sweep(np.random.default_rng(1), _specs())
    good = write_recording_mcap(rec, tmp_path / "good.mcap")
    # a faulty strain card: every block carries only the first 75 of its 200 samples
    bad = write_recording_mcap(rec, tmp_path / "short.mcap",
                               block_values=lambda ch, seq, v: v[:75] if ch == "strain" else v)
    n_strain_blocks = int(np.ceil(rec.strain_v.times_s.size / 200))

    assert _daq_info(good)["malformed_blocks"] == []
    (entry,) = _daq_info(bad)["malformed_blocks"]
    assert entry["topic"].endswith("/sensor/strain") and entry["declared_samples"] == 200
    assert entry["count"] == n_strain_blocks and entry["lengths"] == {"75": n_strain_blocks}

    code, whole, _ = _lco(good, cal_json, capsys)
    assert code == 0
    statics = [d["static_tip_deflection_over_h"] for d in whole["dwells"]]
    # from intact blocks: a number near the synthetic 0.073 h (the synthetic calibration's strain sign is its own)
    assert all(isinstance(x, float) and 0.06 < abs(x) < 0.09 for x in statics), statics

    code, part, err = _lco(bad, cal_json, capsys)
    assert code == 0
    warning = [line for line in err if "strain block(s) of 75 samples" in line]
    assert len(warning) == 1 and "declared 200" in warning[0] and "not analysed" in warning[0]
    # no wrong number in silence: the accelerometer's results stand, the strain gives none
    assert [d["speed_mps"] for d in part["dwells"]] == list(SPEEDS)
    assert all(d["static_tip_deflection_over_h"] is None for d in part["dwells"])
    for a, b in zip(whole["dwells"], part["dwells"]):
        assert b["amplitude_over_h"] == a["amplitude_over_h"]


def test_a_few_short_accelerometer_blocks_skip_only_the_dwell_they_touch(tmp_path, cal_json, capsys):
    rec = synthetic_sweep(np.random.default_rng(1), _specs())
    fs = 2000.0
    t_bad = 10.0 + 2 * 20.0 + 15.0  # inside the settled part of the third (48 m/s) dwell
    k_bad = int(t_bad * fs) // 200
    path = write_recording_mcap(rec, tmp_path / "acc.mcap",
                                block_values=lambda ch, seq, v: v[:150] if ch == "accelerometer" and
                                k_bad <= seq < k_bad + 3 else v)
    (entry,) = _daq_info(path)["malformed_blocks"]
    assert entry["count"] == 3 and entry["lengths"] == {"150": 3}

    from daq.recording.reader import load_recording

    ch = load_recording(path).runs[0].sensors["accelerometer"]
    assert list(ch.malformed_sequence) == [k_bad, k_bad + 1, k_bad + 2]
    assert np.all(ch.block_samples == 200) and ch.t_s.size == 200 * ch.block_samples.size
    assert not ch.gaps  # received, not lost on the way

    code, out, err = _lco(path, cal_json, capsys)
    assert code == 0 and any("3 accelerometer block(s) of 150 samples" in line for line in err)
    assert [d["speed_mps"] for d in out["dwells"]] == [40.0, 44.0, 52.0]
    (sk,) = out["skipped_dwells"]
    assert sk["speed_mps"] == 48.0 and sk["reason"] == "data lost"
    lo, hi = sk["lost_spans_s"][0]
    assert lo == pytest.approx(k_bad * 0.1) and hi == pytest.approx((k_bad + 3) * 0.1)


# ---------------------------------------------------------------- case 10: every dwell analysed or listed

def _cut(rec: Recording, t_end: float) -> Recording:
    """The recording as if it stopped at ``t_end`` (every channel and event)."""
    def sig(s):
        keep = s.times_s < t_end
        return dataclasses.replace(s, times_s=s.times_s[keep], values=s.values[keep])

    st = rec.tunnel
    keep = st.times_s < t_end
    tunnel = dataclasses.replace(st, times_s=st.times_s[keep], speed_set_mps=st.speed_set_mps[keep],
                                 speed_mps=st.speed_mps[keep], alpha_deg=st.alpha_deg[keep],
                                 running=st.running[keep])
    return dataclasses.replace(rec, accelerometer_v=sig(rec.accelerometer_v), strain_v=sig(rec.strain_v),
                               tunnel=tunnel, events=tuple(e for e in rec.events if e.time_s < t_end))


def test_a_dwell_cut_by_the_end_of_the_recording_is_listed_with_the_reason(tmp_path, cal_json, capsys):
    rec = _with_commands(synthetic_sweep(np.random.default_rng(1), _specs()))
    # the last (52 m/s) dwell starts at 70 s; the fan settles after ~5 s and 5 s more are discarded: cut at 80 s
    path = write_recording_mcap(_cut(rec, 80.0), tmp_path / "cut.mcap")
    code, out, err = _lco(path, cal_json, capsys)
    assert code == 0
    assert [d["speed_mps"] for d in out["dwells"]] == [40.0, 44.0, 48.0]
    (sk,) = out["skipped_dwells"]
    assert sk["speed_mps"] == 52.0 and sk["reason"].startswith("cut by the end of the recording")
    assert sk["status"] == f"skipped: {sk['reason']}" and sk["lost_spans_s"] == []
    assert any("52 m/s" in line and "cut by the end of the recording" in line for line in err)


def test_a_set_point_lost_in_a_gap_and_its_neighbour_are_listed(tmp_path, cal_json, capsys):
    rec = _with_commands(synthetic_sweep(np.random.default_rng(1), _specs()))
    # the recorder lost the sensor and state messages from 49 s to 71 s (the events' key came through): the
    # whole 48 m/s set point (50-70 s) and the ends of its neighbours
    path = write_recording_mcap(rec, tmp_path / "gap.mcap",
                                drop=lambda kind, t: kind != "event" and 49.0 <= t < 71.0)
    assert _daq_info(path)["gaps"], "the recording shows the gap"
    code, out, err = _lco(path, cal_json, capsys)
    assert code == 0
    analysed = {d["speed_mps"] for d in out["dwells"]}
    listed = {s["speed_mps"]: s for s in out["skipped_dwells"]}
    assert analysed | set(listed) == set(SPEEDS) and not analysed & set(listed)
    assert listed[48.0]["reason"] == "no tunnel state recorded at this set point (lost in a gap)"
    assert 40.0 in analysed
    for u in set(listed) - {48.0}:
        assert listed[u]["reason"] == "data lost" and listed[u]["lost_spans_s"]


def test_report_lists_the_dwells_not_analysed(tmp_path, cal_json, capsys):
    from analysis.cli import main

    rec = _with_commands(synthetic_sweep(np.random.default_rng(1), _specs()))
    path = write_recording_mcap(_cut(rec, 80.0), tmp_path / "cut.mcap")
    out_dir = tmp_path / "report"
    assert main(["report", str(path), "--calibration", str(cal_json), "--out", str(out_dir)]) == 0
    printed = capsys.readouterr().out
    assert "dwell at 52 m/s, alpha 0 deg not analysed: cut by the end of the recording" in printed
    md = (out_dir / "report.md").read_text(encoding="utf-8")
    row = [line for line in md.splitlines() if "| not analysed |" in line]
    assert len(row) == 1 and row[0].startswith("| 0 | 52.0 |") and "cut by the end of the recording" in row[0]
    assert row[0].count("|") == md.splitlines()[[i for i, x in enumerate(md.splitlines())
                                                 if x.startswith("| alpha (deg) | U (m/s) | LCO")][0]].count("|")
    doc = json.loads((out_dir / "lco_comparison.json").read_text(encoding="utf-8"))
    assert [s["speed_mps"] for s in doc["skipped_dwells"]] == [52.0]
