"""The analysis CLI end to end on MCAP files written through the DAQ's own recorder and read by its reader.

The recordings are synthetic (known calibration, LCO above 42.8 m/s, a buffeted 27 Hz mode below), written
as wire-schema messages by :class:`daq.recorder.recorder.Recorder` (offline) and loaded by :func:`daq.recording.reader.load_recording`.
The end-to-end test on a recording of the real nodes belongs to the campaign.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.cli import main
from support.synthetic import DwellSpec, synthetic_calibration, synthetic_sweep
from support.synthetic_mcap import write_recording_mcap

H = 0.00239
U_F = {0.0: 42.8, 3.0: 45.0}
SENSITIVITY = 0.9
STRAIN_V_PER_M = -40.0


def _lco_amp_h(u, alpha):
    return 1.5 * (1 + alpha / 3) * np.sqrt((u - U_F[alpha]) / 5.0) if u > U_F[alpha] else 0.0


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    specs = []
    for alpha in (0.0, 3.0):
        for u in range(40, 53, 2):
            a = _lco_amp_h(u, alpha) * H
            lco = (a, 0.3 * a * alpha / 3, 0.05 * a) if a else ()
            specs.append(DwellSpec(u, alpha, lco, 23.0 - 0.3 * alpha, 27.0, max(0.002, 0.04 * (1 - u / U_F[alpha])),
                                   0.05 * H, 3 * alpha * H, 20.0))
    sweep = write_recording_mcap(
        synthetic_sweep(np.random.default_rng(1), specs, sensitivity_v_per_mps=SENSITIVITY,
                        strain_volts_per_m=STRAIN_V_PER_M), d / "sweep.mcap")
    cal = write_recording_mcap(
        synthetic_calibration(np.random.default_rng(2), SENSITIVITY, strain_volts_per_m=STRAIN_V_PER_M), d / "cal.mcap")
    return d, sweep, cal


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_calibrate_lco_flutter_and_report(files, capsys):
    d, sweep, cal_mcap = files
    cal = d / "cal.json"
    c = _json(capsys, ["calibrate", str(cal_mcap), "--out", str(cal), "--json"])
    assert c["accelerometer_sensitivity_v_per_mps"] == pytest.approx(SENSITIVITY, rel=2e-3)
    assert c["strain_factor_m_per_v"] == pytest.approx(1.0 / STRAIN_V_PER_M, rel=0.02)
    assert c["thickness_m"] == H  # from the recorded run description

    out = _json(capsys, ["lco", str(sweep), "--calibration", str(cal), "--json"])
    dwells = out["dwells"]
    assert len(dwells) == 14
    for key in ("speed_mps", "alpha_deg", "amplitude_over_h", "frequency_hz", "static_tip_deflection_over_h"):
        assert all(key in r for r in dwells)
    for r in dwells:
        assert r["accelerometer_clipped_fraction"] == 0.0  # the digitiser range came through the reader
        lco_true = _lco_amp_h(r["speed_mps"], r["alpha_deg"])
        assert r["is_lco"] == (lco_true > 0)
        if lco_true:
            assert r["amplitude_rms_over_h"] == pytest.approx(lco_true, rel=0.03)
            assert r["frequency_hz"] == pytest.approx(23.0 - 0.3 * r["alpha_deg"], abs=0.02)
        # static deflection 3 alpha h (strain drift ~0.05 h over the run)
        assert r["static_tip_deflection_over_h"] == pytest.approx(3 * r["alpha_deg"], abs=0.15)

    fl = _json(capsys, ["flutter", str(sweep), "--calibration", str(cal), "--json"])
    by_alpha = {a["alpha_deg"]: a for a in fl["angles"]}
    assert by_alpha[0.0]["onset_speed_mps"] == 44.0 and by_alpha[3.0]["onset_speed_mps"] == 46.0
    assert by_alpha[0.0]["onset_frequency_hz"] == pytest.approx(23.0, abs=0.02)
    assert "subcritical_estimate_mps" in by_alpha[0.0]

    theory = d / "theory"
    theory.mkdir()
    (theory / "flutter.json").write_text(json.dumps(
        {"flutter": [{"alpha_deg": 0, "flutter_speed_mps": 42.8, "flutter_frequency_hz": 23.1, "inplane_bc": "zero"}]}))
    onset = d / "onset.json"
    assert main(["report", str(sweep), "--calibration", str(cal), "--theory", str(theory), "--out", str(d / "rep"),
                 "--flutter-json", str(onset)]) == 0
    assert "flutter onset written to" in capsys.readouterr().out
    # the report's onset document is flutter's, from the same dwell analysis (the campaign runs only the report)
    assert json.loads(onset.read_text()) == fl
    assert not onset.with_name("onset.json.part").exists()
    text = (d / "rep" / "report.md").read_text()
    assert "| 0 | 44 | " in text and "| 3 | 46 | " in text
    pngs = sorted(p.name for p in (d / "rep").glob("*.png"))
    # the paper's eight, the model-based tip figure and the tracked critical mode's damping (damping_trend.png),
    # plus one V-g/V-f figure of the identified modes per angle
    assert len([p for p in pngs if not p.startswith("vg_vf_")]) == 9
    assert {f"vg_vf_alpha{a:g}.png" for a in by_alpha} <= set(pngs)
    assert (d / "rep" / "identification_vs_theory.json").exists()
    for p in (d / "rep").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({p.name})" in text


def test_bad_input_gives_a_specific_error_and_status_2(files, tmp_path, capsys):
    d, sweep, cal_mcap = files
    assert main(["report", str(sweep), "--calibration", str(tmp_path / "none.json"), "--out", str(tmp_path / "r"),
                 "--flutter-json", str(tmp_path / "no" / "such" / "onset.json")]) == 2
    assert "--flutter-json" in capsys.readouterr().err and not (tmp_path / "r").exists()
    assert main(["lco", str(sweep), "--calibration", str(tmp_path / "none.json")]) == 2
    assert "cannot read calibration file" in capsys.readouterr().err
    assert main(["lco", str(tmp_path / "missing.mcap"), "--calibration", str(tmp_path / "none.json")]) == 2
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    assert main(["calibrate", str(garbage), "--out", str(tmp_path / "c.json")]) == 2
    assert "garbage.mcap" in capsys.readouterr().err
    # a sweep has no fixtures: calibrate says which event is missing
    assert main(["calibrate", str(sweep), "--out", str(tmp_path / "c.json")]) == 2
    assert "no piston calibration event" in capsys.readouterr().err


def test_the_theory_read_on_stdin_once_the_dwells_are_analysed_gives_the_same_report(files, tmp_path, capsys,
                                                                                       monkeypatch):
    """``--theory-on-stdin`` (the split campaign's merge, which starts the report before the theory is written):
    the folder named on standard input gives the report ``--theory DIR`` gives, file for file; an empty line
    gives the report without the theory; the two options together are refused."""
    import io

    d, sweep, cal_mcap = files
    cal = tmp_path / "cal.json"
    assert main(["calibrate", str(cal_mcap), "--out", str(cal)]) == 0
    theory = tmp_path / "theory"
    theory.mkdir()
    (theory / "flutter.json").write_text(json.dumps(
        {"flutter": [{"alpha_deg": 0, "flutter_speed_mps": 42.8, "flutter_frequency_hz": 23.1, "inplane_bc": "zero"}]}))
    common = ["report", str(sweep), "--calibration", str(cal)]
    assert main(common + ["--theory", str(theory), "--out", str(tmp_path / "given")]) == 0
    assert main(common + ["--out", str(tmp_path / "none")]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO(f"{theory}\n"))
    assert main(common + ["--theory-on-stdin", "--out", str(tmp_path / "stdin")]) == 0
    monkeypatch.setattr("sys.stdin", io.StringIO("\n"))
    assert main(common + ["--theory-on-stdin", "--out", str(tmp_path / "stdin-none")]) == 0
    capsys.readouterr()
    for a, b in (("given", "stdin"), ("none", "stdin-none")):
        names = sorted(p.name for p in (tmp_path / a).iterdir() if p.suffix in (".json", ".md"))
        assert names == sorted(p.name for p in (tmp_path / b).iterdir() if p.suffix in (".json", ".md"))
        for name in names:
            assert (tmp_path / a / name).read_bytes() == (tmp_path / b / name).read_bytes(), (a, name)
    assert (tmp_path / "given" / "report.md").read_text() != (tmp_path / "none" / "report.md").read_text()
    with pytest.raises(SystemExit) as exc:
        main(common + ["--theory", str(theory), "--theory-on-stdin", "--out", str(tmp_path / "both")])
    assert exc.value.code == 2 and "not allowed with" in capsys.readouterr().err
