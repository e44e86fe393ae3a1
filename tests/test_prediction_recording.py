"""From a recording to identified dwells: the known buffeting mode of a synthetic sweep, and bad channels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import Signal
from analysis.prediction.recording import DwellIdentifier, identify_recording, prediction_document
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


@pytest.mark.slow
@pytest.mark.e2e
def test_near_flutter_the_identification_meets_the_linear_root_only_when_the_response_is_small(tmp_path):
    """The decisive experiment of docs/CLEARANCE.md ("What limits the accuracy"): dwells at 42 and 44 m/s
    (0.95 and 0.997 U_f; 0 deg, ROM node, seed 4, 30 s), flown with the standard turbulence (0.5 %) and with it
    ten times weaker, identified the same way and set beside the ROM's linear root at 44 m/s (22.83 Hz, 0.0021).

    About two minutes of CPU: ``pytest -m slow tests/test_prediction_recording.py``. Measured: weak turbulence
    22.91 Hz, 0.0035 +- 0.0009 (on the root); standard turbulence 24.14 Hz, 0.027 +- 0.004 (the plate's amplitude
    stiffening: frequency and damping above the root)."""
    from tunnel_sim.aeroelastic import root_sweep
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.campaign import CampaignOptions, CampaignPlan, run_campaign
    from tunnel_sim.config import SimConfig, TurbulenceConfig

    from analysis.calibration.io import load_calibration
    from analysis.inputs.daq_input import load_recordings

    lam = root_sweep(build_setup().model("rom"), np.array([44.0]), 0.0).lam[0]
    crit = lam[np.argmin(np.abs(np.abs(lam) / (2 * np.pi) - 23.0))]
    f_root, z_root = abs(crit) / (2 * np.pi), -crit.real / abs(crit)
    found = {}
    for name, intensity in (("weak", 0.0005), ("standard", 0.005)):
        base = SimConfig()
        cfg = dataclasses.replace(base, tunnel=dataclasses.replace(base.tunnel, turbulence=TurbulenceConfig(
            intensity=intensity)))
        plan = CampaignPlan(alphas_deg=(0.0,), speeds_mps=(42.0, 44.0), dwell_s=30.0)
        res = run_campaign(CampaignOptions(plan=plan, out_dir=tmp_path / name, model="rom", seed=4, theory=False,
                                           replay=False, config=cfg), log=lambda m: None)
        assert res.completed
        (rec,) = [r for r in load_recordings(str(res.recording), None) if r.tunnel is not None]
        dwells, _ = identify_recording(rec, load_calibration(res.calibration))
        top = next(d for d in dwells if d.speed_mps == 44.0)
        found[name] = min(top.modes, key=lambda m: abs(m.frequency_hz - f_root))
    print({k: (m.frequency_hz, m.damping_ratio, m.damping_ratio_sd) for k, m in found.items()}, f_root, z_root)
    weak, standard = found["weak"], found["standard"]
    assert weak.frequency_hz == pytest.approx(f_root, rel=0.01)
    assert abs(weak.damping_ratio - z_root) < 3.0 * weak.damping_ratio_sd + 0.001
    assert standard.frequency_hz > f_root * 1.02
    assert standard.damping_ratio > z_root + 0.01


def test_dwells_identified_in_two_processes_are_the_ones_identified_in_one(sweep):
    """``jobs=2`` (``analysis report --jobs 2``, the split campaign's merge): the same identifications, in the
    same order, field for field; a dwell that cannot be identified is named the same way."""
    one, skipped_one = identify_recording(sweep, CAL)
    two, skipped_two = identify_recording(sweep, CAL, jobs=2)
    assert len(one) == 3 and skipped_one == skipped_two == []
    np.testing.assert_equal([dataclasses.asdict(d) for d in two], [dataclasses.asdict(d) for d in one])  # exact
    flat = dataclasses.replace(sweep, strain_v=Signal(sweep.strain_v.times_s, np.full(sweep.strain_v.values.size, 0.5),
                                                      "V", "strain"))
    lines_one: list[str] = []
    lines_two: list[str] = []
    assert identify_recording(flat, CAL, warn=lines_one.append)[1] == identify_recording(
        flat, CAL, warn=lines_two.append, jobs=2)[1]
    assert lines_one == lines_two and len(lines_one) == 3


def test_recordings_identified_while_the_next_is_read_are_identified_as_one_by_one(sweep):
    """:class:`DwellIdentifier` (``analysis report`` over several recordings, ``--jobs 2``): each recording's
    dwells go to the pool as soon as it is read; the results, in the order submitted, are those of
    :func:`identify_recording` of each in turn, field for field, and so are the warnings; a recording the
    caller discards is not among them."""
    flat = dataclasses.replace(sweep, strain_v=Signal(sweep.strain_v.times_s, np.full(sweep.strain_v.values.size, 0.5),
                                                      "V", "strain"))
    one_by_one, skipped_one, lines_one = [], [], []
    for rec in (sweep, flat, sweep):
        found, skipped = identify_recording(rec, CAL, warn=lines_one.append)
        one_by_one += found
        skipped_one += skipped
    for jobs in (1, 2):
        lines: list[str] = []
        with DwellIdentifier(jobs) as ident:
            for rec in (sweep, flat, sweep):
                ident.submit(rec, CAL, warn=lines.append)
            ident.submit(sweep, CAL, warn=lines.append)
            ident.discard_last()
            found, skipped = ident.results()
        assert len(found) == 6 and len(skipped) == 3
        np.testing.assert_equal([dataclasses.asdict(d) for d in found], [dataclasses.asdict(d) for d in one_by_one])
        assert skipped == skipped_one and lines == lines_one
