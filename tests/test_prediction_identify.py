"""SSI-cov identification against synthetic responses of known modes (analysis.prediction.identify)."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.inputs.recording import AnalysisInputError
from analysis.prediction import identify_dwell
from analysis.prediction.synthetic import modal_response

FS = 200.0
PHI3 = np.array([[1.0, 0.6, 0.3], [0.4, -0.9, 0.8]])


def _nearest(d, f_hz):
    return min(d.modes, key=lambda m: abs(m.frequency_hz - f_hz))


def test_three_modes_with_noise_are_found_at_their_frequencies_and_dampings():
    y = modal_response([9.5, 27.0, 35.0], [0.05, 0.02, 0.03], PHI3, 60.0, FS, noise_fraction=0.1, seed=3)
    d = identify_dwell(y, FS, 30.0, 0.0, 1.225, stability=False, envelope=False)
    assert d.dynamic_pressure_pa == pytest.approx(0.5 * 1.225 * 900.0)
    for f, z in [(9.5, 0.05), (27.0, 0.02), (35.0, 0.03)]:
        m = _nearest(d, f)
        assert m.frequency_hz == pytest.approx(f, rel=0.01)
        assert abs(m.damping_ratio - z) < max(4 * m.damping_ratio_sd, 0.01)
        assert m.damping_ratio_sd > 0 and m.frequency_hz_sd > 0
        assert np.linalg.norm(m.shape) == pytest.approx(1.0)


def test_two_close_modes_are_separated_by_two_channels():
    phi = np.array([[1.0, 1.0], [1.0, -1.0]])
    y = modal_response([24.0, 25.5], [0.02, 0.02], phi, 120.0, FS, noise_fraction=0.05, seed=1)
    d = identify_dwell(y, FS, 30.0, 0.0, 1.225, stability=False, envelope=False)
    near = sorted((m for m in d.modes if 22 < m.frequency_hz < 28), key=lambda m: m.frequency_hz)
    assert len(near) == 2
    assert near[0].frequency_hz == pytest.approx(24.0, rel=0.01)
    assert near[1].frequency_hz == pytest.approx(25.5, rel=0.01)


def test_a_growing_mode_is_kept_with_its_negative_damping():
    phi = np.array([[1.0, 0.5], [0.3, -1.0]])
    y = modal_response([9.0, 23.0], [0.1, -0.002], phi, 20.0, FS, noise_fraction=0.05, seed=2)
    d = identify_dwell(y, FS, 45.0, 0.0, 1.225, stability=False, envelope=False)
    m = _nearest(d, 23.0)
    assert m.frequency_hz == pytest.approx(23.0, rel=0.005)
    assert m.damping_ratio < 0.0
    assert m.damping_ratio == pytest.approx(-0.002, abs=0.002)


def test_the_2khz_record_is_decimated_to_about_200hz():
    y = modal_response([9.5, 27.0], [0.05, 0.02], PHI3[:, :2], 30.0, 2000.0, seed=4)
    d = identify_dwell(y, 2000.0, 30.0, 0.0, 1.225, stability=False, envelope=False)
    assert d.sample_rate_hz == pytest.approx(200.0)
    assert _nearest(d, 27.0).frequency_hz == pytest.approx(27.0, rel=0.01)


def test_damping_sd_covers_the_truth_over_seeded_records():
    """Coverage of the block-bootstrap sd: |zeta_hat - zeta| < 1.645 sd should hold in about 90 % of records.

    40 seeded 30 s records of three modes (the critical one 27 Hz at 0.04 between a heavily damped bending
    mode and a 35 Hz mode), 5 % noise. Measured: 0.875 (35/40) for the damping, 0.900 (36/40) for the frequency.
    The bounds are what a binomial(40, 0.9) allows at about 3 sigma.
    """
    hits_z, hits_f, n = 0, 0, 0
    for seed in range(40):
        y = modal_response([9.5, 27.0, 35.0], [0.25, 0.04, 0.1], PHI3, 30.0, FS, seed=100 + seed,
                           amplitudes=[3.0, 1.0, 1.0])
        d = identify_dwell(y, FS, 30.0, 0.0, 1.225, n_bootstrap=40, stability=False, envelope=False)
        cand = [m for m in d.modes if abs(m.frequency_hz - 27.0) < 2.0]
        n += 1
        if cand:
            m = cand[0]
            hits_z += abs(m.damping_ratio - 0.04) < 1.645 * m.damping_ratio_sd
            hits_f += abs(m.frequency_hz - 27.0) < 1.645 * m.frequency_hz_sd
    coverage_z, coverage_f = hits_z / n, hits_f / n
    print(f"coverage of the 90 % damping interval {coverage_z:.3f}, frequency {coverage_f:.3f} over {n} records")
    assert 0.75 <= coverage_z <= 0.99
    assert 0.75 <= coverage_f <= 0.99


@pytest.mark.parametrize("bad, message", [
    ("nan", "non-finite"), ("constant", "constant"), ("short", "shorter than"),
])
def test_bad_channels_and_short_dwells_are_one_line_errors(bad, message):
    y = modal_response([9.5, 27.0], [0.05, 0.02], PHI3[:, :2], 30.0, FS, seed=5)
    if bad == "nan":
        y[100, 1] = np.nan
    elif bad == "constant":
        y[:, 0] = 0.25
    else:
        y = y[: int(2 * FS)]
    with pytest.raises(AnalysisInputError, match=message):
        identify_dwell(y, FS, 30.0, 0.0, 1.225)
