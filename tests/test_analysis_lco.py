"""Per-dwell response: LCO amplitudes in thicknesses, frequency, and the LCO-versus-buffeting decision."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.processing.lco import RAYLEIGH_ENVELOPE_CV, cycle_half_peak_to_peak, envelope_cv, response_metrics
from support.synthetic import harmonic_displacement, oscillator_response

FS = 2000.0
H = 0.00239


def _lco(rng, amp_h=2.0, f=24.0, ratios=(0.2, 0.1), buffet_h=0.1, duration=20.0, noise_h=0.005):
    t = np.arange(int(duration * FS)) / FS
    z, _ = harmonic_displacement(t, [amp_h * H, ratios[0] * amp_h * H, ratios[1] * amp_h * H], f, [0.0, 0.4, 1.3])
    zb, _ = oscillator_response(rng, t.size, FS, 7.5, 0.04, buffet_h * H)  # buffeting of first bending
    return z, z + zb + noise_h * H * rng.standard_normal(t.size)


def test_lco_amplitude_frequency_and_harmonics_recovered_with_buffeting_and_noise():
    rng = np.random.default_rng(0)
    clean, x = _lco(rng)
    m = response_metrics(x, FS, H)
    assert m.is_lco
    assert m.frequency_hz == pytest.approx(24.0, abs=0.01)
    half_ptp_true = 0.5 * np.ptp(clean) / H  # the waveform's, harmonics included
    assert m.amplitude_over_h == pytest.approx(half_ptp_true, rel=0.03)
    assert m.amplitude_rms_over_h == pytest.approx(2.0, rel=0.02)  # the fundamental alone
    assert m.harmonic_ratio_2 == pytest.approx(0.2, abs=0.01)
    assert m.harmonic_ratio_3 == pytest.approx(0.1, abs=0.01)
    assert m.envelope_cv < 0.1


def test_per_cycle_half_peak_to_peak_median_ignores_a_gust():
    t = np.arange(int(20 * FS)) / FS
    x = 1.0 * np.sin(2 * np.pi * 25.0 * t)
    x[10000:10400] *= 3.0  # a gust inflating 5 cycles of 500
    halves = cycle_half_peak_to_peak(x, FS, 25.0)
    assert np.median(halves) == pytest.approx(1.0, rel=1e-3)
    assert halves.size == pytest.approx(499, abs=2)


@pytest.mark.parametrize("zeta", [0.04, 0.01, 0.005])
def test_narrow_band_buffeting_is_not_an_lco(zeta):
    # a lightly damped 27 Hz mode driven by white noise, RMS 1 h (larger than the amplitude floor): its
    # envelope is Rayleigh (CV 0.52), whatever the damping, so the decision is 'buffeting'
    rng = np.random.default_rng(3)
    x, _ = oscillator_response(rng, int(30 * FS), FS, 27.0, zeta, 1.0 * H)
    m = response_metrics(x, FS, H)
    assert not m.is_lco
    assert m.envelope_cv == pytest.approx(RAYLEIGH_ENVELOPE_CV, abs=0.15)
    assert m.frequency_hz == pytest.approx(27.0, rel=0.03)


def test_small_clean_oscillation_below_the_amplitude_floor_is_not_an_lco():
    t = np.arange(int(20 * FS)) / FS
    m = response_metrics(0.05 * H * np.sin(2 * np.pi * 24.0 * t), FS, H)
    assert m.envelope_cv < 0.05 and not m.is_lco


def test_envelope_cv_of_a_sinusoid_is_small_and_of_gaussian_noise_rayleigh():
    rng = np.random.default_rng(4)
    t = np.arange(int(20 * FS)) / FS
    assert envelope_cv(np.sin(2 * np.pi * 24 * t) + 0.01 * rng.standard_normal(t.size), FS, 24.0) < 0.02
    assert envelope_cv(rng.standard_normal(t.size), FS, 24.0) == pytest.approx(RAYLEIGH_ENVELOPE_CV, abs=0.05)


def test_a_growing_lco_is_an_lco_and_a_decaying_transient_is_not():
    # near onset the LCO may still grow during the dwell: envelope 0.5 h -> 2 h over 20 s (g = ln 4 / 20 s)
    t = np.arange(int(20 * FS)) / FS
    g = np.log(4.0) / 20.0
    rng = np.random.default_rng(6)
    noise = 0.005 * H * rng.standard_normal(t.size)
    growing = 0.5 * H * np.exp(g * t) * np.sin(2 * np.pi * 24.0 * t) + noise
    m = response_metrics(growing, FS, H)
    assert m.is_lco and m.envelope_growth_per_s == pytest.approx(g, rel=0.05)
    decaying = 2.0 * H * np.exp(-g * t) * np.sin(2 * np.pi * 24.0 * t) + noise
    m = response_metrics(decaying, FS, H)
    assert m.envelope_cv < 0.05 and not m.is_lco


@pytest.mark.parametrize("change, verdict", [(1.0, "growing"), (0.3, "growing"), (0.0, "settled"), (0.05, "settled"),
                                             (-0.05, "settled"), (-0.4, "decaying")])
def test_envelope_trend_verdict_from_a_known_exponential_envelope(change, verdict):
    """A sinusoid whose envelope changes by ``change`` over a 20 s dwell, with the rig's sensor noise: the
    fitted change is recovered (within 0.03) and the verdict is the one the +/- 10 % rule gives."""
    t = np.arange(int(20 * FS)) / FS
    g = np.log1p(change) / 20.0
    noise = 0.005 * H * np.random.default_rng(11).standard_normal(t.size)
    x = 1.5 * H * np.exp(g * (t - 10.0)) * np.sin(2 * np.pi * 24.0 * t) + noise
    m = response_metrics(x, FS, H)
    assert m.envelope_change == pytest.approx(change, abs=0.03)
    assert m.envelope_trend == verdict


def test_a_real_growing_lco_from_the_simulator_is_reported_growing_then_settled():
    """The coupled nonlinear model (ROM) at 45 m/s, 0 deg, marched from a 0.1 h disturbance: the LCO builds up
    over the first seconds (a dwell taken then is "growing"), and has settled 6 s later ("settled"), the
    envelope then constant to 1 %."""
    from scipy.interpolate import CubicSpline

    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco

    setup = build_setup()
    h = setup.cfg.material.thickness_m
    r = simulate_lco(setup.model("rom"), setup.tip_mode_values, h, 45.0, 0.0, 12.0, 2.0, "rest", 0.1)
    spline = CubicSpline(r.t_s, r.tip_over_h * h)
    early = response_metrics(spline(np.arange(1.0 * FS, 7.0 * FS) / FS), FS, h)
    late = response_metrics(spline(np.arange(6.0 * FS, 12.0 * FS) / FS), FS, h)
    assert early.envelope_trend == "growing" and early.envelope_change > 0.5
    assert late.envelope_trend == "settled" and abs(late.envelope_change) < 0.01 and late.is_lco


def test_a_modulated_lco_without_trend_is_settled_though_its_fitted_change_exceeds_ten_percent():
    """An LCO whose amplitude swings +/- 30 % with a 10 s period (a turbulence-like slow modulation) over a
    17 s dwell: the straight-line fit of its log envelope changes by more than 10 %, but by less than two of
    its standard uncertainties, so the verdict is "settled", not "decaying"."""
    t = np.arange(int(17 * FS)) / FS
    x = 2.0 * H * (1.0 + 0.3 * np.sin(2 * np.pi * 0.1 * t)) * np.sin(2 * np.pi * 24.0 * t)
    m = response_metrics(x, FS, H)
    assert abs(m.envelope_change) > 0.1
    assert abs(np.log1p(m.envelope_change)) < 2.0 * m.envelope_growth_uncertainty_per_s * 17.0
    assert m.envelope_trend == "settled" and m.is_lco
