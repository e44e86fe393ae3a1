"""From a recording to identified dwells: the known buffeting mode of a synthetic sweep, and bad channels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import Signal
from analysis.prediction.recording import identify_recording, prediction_document
from tests.support.synthetic import DwellSpec, synthetic_sweep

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
