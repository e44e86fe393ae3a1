"""From a recording to identified dwells: the known buffeting mode of a synthetic sweep, and bad channels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import Signal
from analysis.prediction.recording import identify_recording, prediction_document
from support.synthetic import DwellSpec, synthetic_sweep

CAL = Calibration(1.0, 0.0, 0.3, 1.0 / 40.0, 0.0, 0.0, 0.00239)


@pytest.fixture(scope="module")
def sweep():
    specs = [DwellSpec(u, 0.0, buffet_frequency_hz=27.0, buffet_damping=z, duration_s=25.0)
             for u, z in ((30.0, 0.05), (34.0, 0.04), (38.0, 0.03))]
    return synthetic_sweep(np.random.default_rng(8), specs)


def test_the_buffeting_mode_of_each_dwell_is_identified_with_its_damping(sweep):
    dwells, skipped = identify_recording(sweep, CAL)
    assert not skipped and [d.speed_mps for d in dwells] == [30.0, 34.0, 38.0]
    for d, zeta in zip(dwells, (0.05, 0.04, 0.03)):
        m = min(d.modes, key=lambda m: abs(m.frequency_hz - 27.0))
        assert m.frequency_hz == pytest.approx(27.0, rel=0.01)
        assert abs(m.damping_ratio - zeta) < max(3 * m.damping_ratio_sd, 0.005)
        assert d.dynamic_pressure_pa == pytest.approx(0.5 * 1.225 * d.speed_mps ** 2)
    doc = prediction_document(dwells, skipped)
    (angle,) = doc["angles"]
    de = next(p for p in angle["predictions"] if p["method"] == "damping_extrapolation")
    assert de["dwells_used"] == [30.0, 34.0, 38.0]


def test_a_constant_channel_is_named_for_every_dwell(sweep):
    flat = dataclasses.replace(sweep, strain_v=Signal(sweep.strain_v.times_s, np.full(sweep.strain_v.values.size, 0.5),
                                                      "V", "strain"))
    lines = []
    dwells, skipped = identify_recording(flat, CAL, warn=lines.append)
    assert dwells == [] and len(skipped) == 3
    assert all("channel 1: constant" in s.reason for s in skipped)
    assert len(lines) == 3 and all("30" in lines[0] and "not identified" in x for x in lines)


def test_non_finite_samples_cannot_enter_a_recording():
    with pytest.raises(ValueError, match="non-finite"):
        Signal(np.arange(4.0), np.array([0.0, np.nan, 1.0, 2.0]), "V", "strain")


@pytest.mark.slow
@pytest.mark.e2e
def test_a_flown_subcritical_campaign_predicts_the_models_flutter_speed(tmp_path):
    """Fly 20-40 m/s at 0 deg (30 s dwells, ROM node, seed 6: not one of the five seeds of docs/CLEARANCE.md),
    predict from every dwell (the last is 0.91 U_f) and compare with the model's own U_f = 44.13 m/s.

    About a minute of CPU: ``pytest -m slow tests/test_prediction_recording.py``. Measured (seed 6): ARMA/Jury
    44.15 m/s [43.2, 45.4], lower bound 43.4; ZW 49.3 (interval unbounded above), lower bound 42.4; damping
    extrapolation 50.6, lower bound 40.0; envelope: no LCO, lower bound 40. The assertions are what the five seeds
    of docs/CLEARANCE.md support: ARMA/Jury within 3 %, and every method's 90 % lower bound at or below U_f."""
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record
    from tunnel_sim.campaign import CampaignOptions, CampaignPlan, run_campaign

    from analysis.prediction import predict_from_recording

    plan = CampaignPlan(alphas_deg=(0.0,), speeds_mps=tuple(float(u) for u in range(20, 42, 2)), dwell_s=30.0)
    res = run_campaign(CampaignOptions(plan=plan, out_dir=tmp_path / "out", model="rom", seed=6, theory=False,
                                       replay=False), log=lambda m: None)
    assert res.completed
    u_f = flutter_record(build_setup(), 0.0, "zero", 0.04, "rom", (20.0, 80.0), max_frequency_hz=60.0).flutter_speed_mps
    doc = predict_from_recording(res.recording, res.calibration)
    preds = {p["method"]: p for p in doc["angles"][0]["predictions"]}
    print({m: (p["flutter_speed_mps"], p["interval_90_mps"], p["lower_bound_90_mps"]) for m, p in preds.items()}, u_f)
    assert preds["arma_jury"]["flutter_speed_mps"] == pytest.approx(u_f, rel=0.03)
    for p in preds.values():
        assert p["lower_bound_90_mps"] is None or p["lower_bound_90_mps"] <= u_f
