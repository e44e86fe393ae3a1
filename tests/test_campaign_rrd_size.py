"""Issue 32, case 3: the campaign's ``.rrd`` is no larger than a plain replay's.

The campaign replays its recording with the calibration; logging the calibrated channels in volts AND in
physical units doubled the sensors' share of the file (0.112 against 0.065 MB per simulated second on the
sample campaign). The campaign now asks for physical units only (``--physical-only``), rounded to float32
(the 16-bit samples lose nothing). Measured on the committed sample campaign recording (141 s simulated).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "samples" / "alpha0-onset"
SIMULATED_S = 141.0


def _replay(out: Path, **options) -> float:
    """MB of the .rrd per simulated second, and the summary."""
    import rerun as rr

    from viewer.replay.convert import ReplayOptions, convert_recording

    rec = rr.RecordingStream("vwt-test-rrd-size")
    rec.save(str(out))
    convert_recording(SAMPLE / "recording.mcap", rec, ReplayOptions(progress=False, **options))
    rec.flush()
    rec.disconnect()
    return out.stat().st_size / 1e6 / SIMULATED_S


def test_campaign_replay_is_the_size_of_a_plain_replay(tmp_path):
    from analysis.calibration.io import load_calibration

    cal = load_calibration(SAMPLE / "calibration.json")
    plain = _replay(tmp_path / "plain.rrd")
    both = _replay(tmp_path / "both.rrd", calibration=cal)
    campaign = _replay(tmp_path / "campaign.rrd", calibration=cal, volts=False)
    assert both > 1.5 * plain  # what the campaign wrote before (the test can tell)
    assert campaign <= 1.10 * plain, (plain, campaign)
    assert campaign <= 0.08  # the target, MB per simulated second


def test_campaign_asks_its_replay_for_physical_units_only(tmp_path, monkeypatch):
    import tunnel_sim.campaign.postprocess as post
    from tunnel_sim.campaign.options import CampaignOptions
    from tunnel_sim.campaign.plan import CampaignPlan

    seen: list[list[str]] = []
    monkeypatch.setattr(post, "run_checked", lambda cmd, log, what: seen.append(cmd))
    opts = CampaignOptions(plan=CampaignPlan(alphas_deg=(0.0,), speeds_mps=(40.0,), dwell_s=10.0), out_dir=tmp_path)
    replays = post._Replays(opts, tmp_path / "recording.mcap", {"default": tmp_path}, log=lambda m: None)
    replays.start("default", tmp_path / "calibration.json")
    replays.start("default", None)
    replays._pool.shutdown(wait=True)
    with_cal, without = sorted(seen, key=len, reverse=True)
    assert with_cal[with_cal.index("--calibration") + 1] == str(tmp_path / "calibration.json")
    assert "--physical-only" in with_cal and "--physical-only" not in without


def test_physical_only_logs_the_same_samples_in_physical_units():
    from analysis.calibration.io import load_calibration
    from viewer.replay.log import physical_values

    cal = load_calibration(SAMPLE / "calibration.json")
    volts = np.arange(-32768, 32768, 97, dtype=np.float32) * np.float32(20.0 / 65536)
    exact = physical_values("accelerometer", volts.astype(np.float64), cal)
    rounded = exact.astype(np.float32).astype(np.float64)
    # float32 keeps 24 bits: the rounding is below 1 % of one digitiser step (20 V / 2^16) in physical units
    step = 20.0 / 65536 / cal.accelerometer_sensitivity_v_per_mps
    assert np.max(np.abs(rounded - exact)) < 1e-2 * step
    assert pytest.approx(exact[100]) == rounded[100]
