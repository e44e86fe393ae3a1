"""The campaign's measured LCO against the THEORY it reports beside it, like with like.

A short campaign (tunnel node + DAQ node as processes over loopback Zenoh, calibrations, the analysis) at an
angle and speeds no other test flies (1 deg, 47 and 50 m/s), ROM aerodynamics in the node and in the theory so
that the same model is on both sides, turbulence at 0.1 % (as tests/test_campaign.py: at the default 0.5 % the
buffeting modulates the young LCO). The analysis' LCO amplitude at the accelerometer must agree with the
theory's amplitude at the accelerometer (theory.json, at the position the recording's own RunInfo gives) within
10 %, the frequency within 2 %, and the model-based tip estimate with the theory's tip amplitude within 15 %;
then the same with the accelerometer moved elsewhere on the plate through --config. The strain gauge's static
tip deflection, corrected by the model from the calibration's tip-load shape to the aerodynamic load's, must
agree with the simulator's truth (mean tip deflection over the dwell) within 5 %; the raw estimate is about
twice the truth on this rig (docs/EXPERIMENT.md).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from daq.recording.reader import load_recording
from tunnel_sim.campaign import CampaignOptions, CampaignPlan, run_campaign

PLAN = CampaignPlan(alphas_deg=(1.0,), speeds_mps=(47.0, 50.0), dwell_s=20.0)


def _campaign(tmp_path, extra_toml: str = ""):
    cfg = tmp_path / "rig.toml"
    cfg.write_text("[tunnel.turbulence]\nintensity = 0.001\n" + extra_toml)
    res = run_campaign(CampaignOptions(plan=PLAN, out_dir=tmp_path / "out", model="rom", theory_flutter_model="rom",
                                       config=str(cfg), replay=False), log=lambda m: None)
    assert res.completed and res.theory is not None and res.calibration is not None
    return res


def _check_against_theory(res, expected_position_m):
    (run,) = load_recording(res.recording).runs
    (acc,) = [i for i in run.info.instruments if i.name == "accelerometer"]
    position = (acc.x_m, acc.y_m)
    assert position == pytest.approx(expected_position_m)
    theory = json.loads(res.theory.read_text())
    assert theory["point_m"] == pytest.approx(position) and theory["point_label"] == "accelerometer"
    assert theory["lco_model"] == "rom"
    th = {(r["alpha_deg"], r["speed_mps"]): r for r in theory["lco"]}
    from tunnel_sim.config_toml import load_config
    from tunnel_sim.structure import load_structural_model

    cfg = load_config(res.out_dir.parent / "rig.toml")
    h = cfg.material.thickness_m
    tip_phi = load_structural_model(cfg).evaluate(np.array([theory["tip_point_m"]])).w[0]
    out = subprocess.run([sys.executable, "-m", "analysis.cli", "lco", str(res.recording), "--calibration",
                          str(res.calibration), "--theory", str(res.theory.parent), "--json"],
                         capture_output=True, text=True, check=True)
    dwells = json.loads(out.stdout)["dwells"]
    assert sorted(d["speed_mps"] for d in dwells) == [47.0, 50.0]
    for d in dwells:
        t = th[(d["alpha_deg"], d["speed_mps"])]
        assert t["status"] == "lco" and d["is_lco"], (d, t)
        assert d["accelerometer_position_m"] == pytest.approx(position)
        assert d["recording_aero_model"] == "rom" and d["same_aero_model"] is True
        assert d["theory_at_accelerometer"] is True
        assert d["amplitude_at_accelerometer_over_h"] == pytest.approx(t["amplitude_at_point_over_h"], rel=0.10), d
        assert d["frequency_at_accelerometer_hz"] == pytest.approx(t["frequency_at_point_hz"], rel=0.02), d
        assert d["amplitude_tip_model_based_over_h"] == pytest.approx(t["amplitude_over_h"], rel=0.15), d
        # the point matters: the tip's amplitude is not the sensor's (else this test could not tell them apart)
        assert abs(t["tip_over_point_ratio"] - 1.0) > 0.15
        sel = (run.truth.t_s >= d["start_s"]) & (run.truth.t_s <= d["end_s"])
        truth_static = float(np.mean(run.truth.q_modal[sel] @ tip_phi)) / h
        assert d["static_tip_deflection_model_corrected_over_h"] == pytest.approx(truth_static, rel=0.05), d
    # summary.json carries the same like-with-like comparison
    summary = json.loads((res.out_dir / "summary.json").read_text())
    (row,) = summary["summary"]
    assert {d["speed_mps"] for d in row["lco"]} == {47.0, 50.0}
    for d in row["lco"]:
        assert abs(d["rel_diff_amplitude_at_accelerometer"]) < 0.10
        assert abs(d["rel_diff_amplitude_tip_model_based"]) < 0.15
    report = res.report.read_text()
    assert "at the accelerometer" in report and "model-based" in report
    return dwells


@pytest.mark.e2e
def test_campaign_lco_agrees_with_the_theory_at_the_accelerometer(tmp_path):
    _check_against_theory(_campaign(tmp_path), (0.355, 0.33))


@pytest.mark.e2e
def test_campaign_lco_agrees_with_the_theory_with_the_accelerometer_moved(tmp_path):
    """Accelerometer at (0.33, 0.20) m, on the trailing part of the plate away from the tip: the analysis finds
    the position in the recording and the theory is taken there."""
    _check_against_theory(_campaign(tmp_path, "[instruments.accelerometer]\nx_m = 0.33\ny_m = 0.2\n"), (0.33, 0.20))


@pytest.mark.e2e
def test_campaign_flies_the_vortex_lift_and_its_theory_has_it_too(tmp_path):
    """``[aero] leading_edge_vortex = true`` through --config: the node flies it, the theory beside the
    measurement is computed with it, both say so, and the measured LCO is the theory's within the same
    tolerances as the default model's."""
    res = _campaign(tmp_path, "[aero]\nleading_edge_vortex = true\n")
    dwells = _check_against_theory(res, (0.355, 0.33))
    for d in dwells:
        assert d["recording_aero_options"] == ["leading_edge_vortex"], d
        assert d["theory_aero_options"] == ["leading_edge_vortex"] and d["same_aero_options"] is True, d
    assert "recording made with leading_edge_vortex; theory with leading_edge_vortex." in res.report.read_text()
