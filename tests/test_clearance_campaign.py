"""The clearance campaign's loop on loopback: a lockstep ROM node, the DAQ recording, the campaign's link, with
a predictor defined here (a test double of the analysis process: it checks each record it is given and answers
with a fixed flutter speed), so that the loop's mechanics are tested apart from the identification."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from analysis.calibration.records import calibrate_recording
from analysis.clearance.records import last_dwell, load_record
from analysis.prediction.recording import dwell_channels
from analysis.inputs.recording import AnalysisInputError
from daq.recording.reader import load_recording
from tunnel_sim.campaign import QUICK_PLAN, CampaignError, CampaignOptions
from tunnel_sim.campaign.clearance.analyst import PredictorError
from tunnel_sim.campaign.clearance.flight import run_clearance_campaign
from tunnel_sim.campaign.clearance.planner import ClearancePlanConfig

U_DOUBLE = 27.0
"""The double's flutter speed, m/s (low, so that the test is short)."""


class RecordCheckingPredictor:
    """Calibrates from the calibration record with the analysis' own code, checks that each dwell record holds
    its dwell (the set point flown, calibrated channels), and predicts ``U_DOUBLE`` with an interval that
    narrows as the dwells come close."""

    def __init__(self) -> None:
        self.calibration = None
        self.dwells: dict[str, tuple[float, float, float]] = {}

    def calibrate(self, record: Path) -> dict:
        self.calibration = calibrate_recording(load_record(record).recording).calibration
        return {"accelerometer_sensitivity_v_per_mps": self.calibration.accelerometer_sensitivity_v_per_mps}

    def identify(self, record: Path, key: str) -> dict:
        rec = load_record(record)
        try:
            dwell = last_dwell(rec)
            y, _ = dwell_channels(rec.recording, self.calibration, dwell)
        except AnalysisInputError as exc:
            raise PredictorError(str(exc)) from None
        set_points = np.unique(rec.recording.tunnel.speed_set_mps[rec.recording.tunnel.running])
        assert set_points.size == 1, set_points  # one dwell per record, whatever was flown before
        assert abs(dwell.speed_mean_mps - set_points[0]) < 0.3
        assert y.shape[1] == 2 and np.all(np.std(y, axis=0) > 0)
        self.dwells[key] = (float(set_points[0]), dwell.alpha_deg, dwell.end_s - dwell.start_s)
        return {"identification": {"speed_mps": float(set_points[0]), "modes": []},
                "settled_s": [dwell.start_s, dwell.end_s]}

    def predict(self, alpha_deg: float) -> list[dict]:
        speeds = [u for u, a, _ in self.dwells.values() if abs(a - alpha_deg) < 0.05]
        if len(speeds) < 2:
            raise PredictorError("not enough dwells")
        half = 0.3 * (U_DOUBLE - max(speeds)) + 0.3
        return [{"method": "zimmerman_weissenburger", "flutter_speed_mps": U_DOUBLE,
                 "interval_90_mps": [U_DOUBLE - half, U_DOUBLE + half], "lower_bound_90_mps": U_DOUBLE - 0.8 * half,
                 "note": ""}]

    def close(self) -> None:
        pass


@pytest.mark.slow
def test_clearance_loop_on_loopback_records_one_coherent_campaign(tmp_path):
    """Two angles flown by the loop (25-35 s on two shared cores; ``pytest -m slow tests/test_clearance_campaign.py``)."""
    plan = dataclasses.replace(QUICK_PLAN, alphas_deg=(0.0, 1.0), calibration_s=4.0, settle_s=4.0, spin_down_s=8.0)
    cfg = ClearancePlanConfig(start_speed_mps=18.0, blind_step_mps=4.0, dwell_s=18.0, max_dwell_s=24.0,
                              extension_s=6.0, max_extensions=1)
    opts = CampaignOptions(plan=plan, out_dir=tmp_path / "c", model="rom", seed=5, theory=False, replay=False)
    predictor = RecordCheckingPredictor()
    res = run_clearance_campaign(opts, cfg, log=lambda m: None, predictor=predictor)
    out = tmp_path / "c"
    doc = json.loads((out / "clearance.json").read_text())
    assert res.completed and res.step_status("calibrate:default") == "ok", res.steps
    assert (out / "recording.mcap").exists() and (out / "calibration.json").exists()
    report = (out / "report" / "report.md").read_text()
    assert "## Clearance plan" in report and "alpha = 1 deg" in report
    flown = {}
    for angle in doc["angles"]:
        rows = angle["rows"]
        assert rows[0]["speed_mps"] == 18.0 and rows[-1]["action"] == "stop" and angle["stop_reason"]
        speeds = [r["speed_mps"] for r in rows if r["action"] == "dwell"]
        assert max(speeds) < U_DOUBLE and speeds == sorted(speeds)
        # the guard: no dwell above the fraction of the lower bound it was decided with
        for r in rows:
            if r["action"] == "dwell" and r["lower_bound_mps"] is not None:
                assert r["speed_mps"] <= cfg.bound_fraction * r["lower_bound_mps"] + 1e-9
        flown[angle["alpha_deg"]] = (speeds, angle)
    # the recording holds the same campaign: one run, its dwells at the set points flown, in time order
    rec = load_recording(out / "recording.mcap")
    (run,) = rec.runs
    st = run.state
    for alpha, (speeds, angle) in flown.items():
        inside = (st.t_s >= angle["t_start_s"]) & (st.t_s < angle["t_stop_s"])
        slewed = inside & (st.t_s >= angle["t_start_s"] + 1.5)  # the mount turns at 1 deg/s
        assert np.allclose(st.alpha_deg[slewed], alpha)
        assert sorted(set(np.round(st.speed_set_mps[inside], 6))) == speeds
    kinds = [e.text for e in run.events if e.kind == "command"]
    assert sum(t.startswith("run_until") for t in kinds) >= sum(len(a["rows"]) for a in doc["angles"])
    assert any(e.kind == "run_end" for e in run.events)


class DyingPredictor(RecordCheckingPredictor):
    """The analysis process dies at the second dwell."""

    def identify(self, record: Path, key: str) -> dict:
        if key.endswith("d02"):
            raise CampaignError("the clearance analysis process ended (exit -9)")
        return super().identify(record, key)


@pytest.mark.slow
def test_a_failed_analysis_ends_the_run_with_what_was_flown(tmp_path):
    """The run fails in one line, the recording is closed and ``clearance.json`` holds the dwells flown
    (``pytest -m slow tests/test_clearance_campaign.py``)."""
    plan = dataclasses.replace(QUICK_PLAN, alphas_deg=(0.0,), calibration_s=4.0, settle_s=4.0, spin_down_s=8.0)
    cfg = ClearancePlanConfig(start_speed_mps=18.0, dwell_s=18.0, max_dwell_s=24.0)
    opts = CampaignOptions(plan=plan, out_dir=tmp_path / "c", model="rom", seed=5, theory=False, replay=False)
    with pytest.raises(CampaignError, match="analysis process ended"):
        run_clearance_campaign(opts, cfg, log=lambda m: None, predictor=DyingPredictor())
    doc = json.loads((tmp_path / "c" / "clearance.json").read_text())
    assert doc["ended"].startswith("failed: the clearance analysis process ended")
    assert [r["speed_mps"] for r in doc["angles"][0]["rows"]] == [18.0, 22.0]
    (run,) = load_recording(tmp_path / "c" / "recording.mcap").runs
    assert any(e.kind == "run_end" for e in run.events)
