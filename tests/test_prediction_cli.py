"""``analysis predict-flutter`` end to end on the shipped sample recording (42-52 m/s at 0 deg, ROM U_f 44.1 m/s)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from analysis.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "samples" / "alpha0-onset"
REC, CAL = str(SAMPLE / "recording.mcap"), str(SAMPLE / "calibration.json")


def _run(capsys, *argv):
    code = main(["predict-flutter", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_dwells_past_the_onset_give_the_json_shape_and_not_enough_dwells_with_exit_2(capsys):
    code, out, err = _run(capsys, REC, "--calibration", CAL, "--json")
    assert code == 2 and "nothing could be predicted" in err and "Traceback" not in err
    doc = json.loads(out)
    (angle,) = doc["angles"]
    assert angle["alpha_deg"] == pytest.approx(0.0)
    methods = {p["method"]: p for p in angle["predictions"]}
    assert {"zimmerman_weissenburger", "damping_extrapolation", "arma_jury", "noiray_envelope"} <= set(methods)
    for p in angle["predictions"]:
        assert set(p) >= {"method", "flutter_speed_mps", "interval_90_mps", "lower_bound_90_mps", "dwells_used"}
        assert p["flutter_speed_mps"] is None  # nothing from too little data
    zw = methods["zimmerman_weissenburger"]
    assert "not enough dwells" in zw["note"] and "past the onset" in zw["note"] and "48, 50, 52 m/s" in zw["note"]
    # the envelope test sees the LCOs of the sample (ROM U_f 44.1 m/s; 46 m/s is undecided in its 7 s)
    assert "48: lco" in methods["noiray_envelope"]["note"] and "50: lco" in methods["noiray_envelope"]["note"]
    speeds = [d["speed_mps"] for d in angle["identified"]]
    assert speeds == sorted(speeds) and 46.0 in speeds
    for d in angle["identified"]:
        for m in d["modes"]:
            assert set(m) >= {"frequency_hz", "damping_ratio", "damping_ratio_sd", "frequency_hz_sd"}
            assert m["damping_ratio_sd"] > 0
    # the flutter mode is identified near the model's flutter frequency (22.8 Hz at U_f, rising past it)
    assert any(22.0 < m["frequency_hz"] < 26.0 for d in angle["identified"] for m in d["modes"])


def test_below_under_every_dwell_is_a_one_line_error_with_exit_2(capsys):
    code, out, err = _run(capsys, REC, "--calibration", CAL, "--below", "30")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "under every dwell" in err and "44, 46" in err


def test_dwells_too_short_to_identify_are_named_and_exit_2(capsys):
    code, out, err = _run(capsys, REC, "--calibration", CAL, "--settle-s", "7.5")
    assert code == 2 and "Traceback" not in err
    assert "shorter than" in err and "no dwell could be identified" in err


@pytest.mark.parametrize("argv, message", [
    (["--calibration", "/nonexistent/cal.json"], "cal.json"),
    (["--calibration", CAL, "--below-fraction", "1.5"], "--below-fraction"),
    (["--calibration", CAL, "--below", "-3"], "--below"),
])
def test_bad_options_are_one_line_errors(capsys, argv, message):
    code, out, err = _run(capsys, REC, *argv)
    assert code == 2 and message in err and "Traceback" not in err


def test_a_missing_recording_is_a_one_line_error(capsys, tmp_path):
    code, _, err = _run(capsys, str(tmp_path / "none.mcap"), "--calibration", CAL)
    assert code == 2 and "no such file" in err
