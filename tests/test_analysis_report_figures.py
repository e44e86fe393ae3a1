"""The report's figures are right by test: each figure's data (analysis.report.figure_data) against known signals.

A synthetic sweep of pure sinusoidal LCOs of known amplitude goes through the same path the report takes
(analyse_dwells -> figure_data functions -> plots); the numbers drawn are checked, not only that a PNG exists.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.calibration.factors import Calibration
from analysis.report import plots
from analysis.report.figure_data import dwell_series, dwells_nearest, normalised_amplitude_data, onset_data
from analysis.report.pipeline import analyse_dwells, analyse_flutter
from analysis.report.theory import theory_from_objects
from support.synthetic import DwellSpec, synthetic_sweep

H = 0.00239
CAL = Calibration(0.9, 0.001, 0.3, 1.0 / 40.0, 1e-4, 0.05, None)
F_LCO = 23.37  # not on a bin of the dwell's FFT


def _amplitude_over_h(u: float) -> float:
    return 2.0 + 0.5 * (u - 44.0)


@pytest.fixture(scope="module")
def sweep():
    # 40, 42 buffeting; LCO (pure sinusoid) from 44 m/s, amplitude 2 + 0.5 (U - 44) h
    specs = [DwellSpec(u, 0.0, (_amplitude_over_h(u) * H,) if u >= 44.0 else (), F_LCO, 27.0, 0.03, 0.02 * H, 0.0, 20.0)
             for u in (40.0, 42.0, 44.0, 46.0, 48.0)]
    rec = synthetic_sweep(np.random.default_rng(7), specs, sensitivity_v_per_mps=0.9)
    dwells = analyse_dwells(rec, CAL)
    return rec, dwells, analyse_flutter(dwells, turbulence_intensity=0.0)


def test_spectrum_of_a_sinusoid_peaks_at_its_amplitude(sweep):
    rec, dwells, _ = sweep
    (r,) = dwells_nearest(dwells, 48.0)
    assert r.dwell.speed_set_mps == 48.0
    th, sp = dwell_series(rec, CAL, r)
    a = _amplitude_over_h(48.0)
    assert sp.peak_over_h == pytest.approx(a, rel=0.01)  # not a / 2 (the Hann window's coherent gain)
    assert sp.peak_frequency_hz == pytest.approx(F_LCO, abs=sp.resolution_hz / 4)
    assert sp.cycle_amplitude_over_h == pytest.approx(a, rel=0.02)
    assert sp.resolution_hz == pytest.approx(1.5 / (r.dwell.end_s - r.dwell.start_s), rel=0.01)
    # the time history is the dynamic deflection at the sensor, of the same amplitude, without the static part
    assert np.sqrt(2.0) * np.std(th.dynamic_over_h) == pytest.approx(a, rel=0.03)
    assert abs(np.mean(th.dynamic_over_h)) < 0.05 * a
    assert th.times_s[0] == 0.0
    # the figure draws those numbers
    fig = plots.plot_spectra([sp], 48.0)
    drawn = fig.axes[0].get_lines()
    assert max(np.max(ln.get_ydata()) for ln in drawn) == pytest.approx(a, rel=0.02)
    assert any(f"FFT peak {sp.peak_over_h:.3g} h" in (ln.get_label() or "") for ln in drawn)


def test_normalised_amplitude_divides_both_sides_by_the_same_speed(sweep):
    _, _, angles = sweep
    (angle,) = angles
    assert angle.onset.onset_speed_mps == 44.0
    u_model = 43.0
    theory = theory_from_objects([
        {"alpha_deg": 0, "inplane_bc": "zero", "flutter_speed_mps": u_model, "flutter_frequency_hz": 23.0},
        {"alpha_deg": 0, "speed_mps": [44.0, 46.0, 48.0], "amplitude_over_h": [2.0, 3.0, 4.0]},
    ])
    (s,) = normalised_amplitude_data(angles, theory, theory.lco)
    np.testing.assert_allclose(s.speed_mps, [44.0, 46.0, 48.0])
    np.testing.assert_allclose(s.by_model, s.speed_mps / u_model)
    np.testing.assert_allclose(s.theory_by_model, np.array([44.0, 46.0, 48.0]) / u_model)
    np.testing.assert_allclose(s.by_onset, s.speed_mps / 44.0)
    # experiment and theory that agree in m/s coincide on the figure's common axis
    np.testing.assert_allclose(s.amplitude_over_h, [2.0, 3.0, 4.0], rtol=0.03)
    fig = plots.plot_normalised_amplitude([s])
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    exp = next(v for k, v in lines.items() if k.startswith("experiment") and "U_f model (43.0 m/s)" in k)
    thy = next(v for k, v in lines.items() if k.startswith("theory") and "U_f model (43.0 m/s)" in k)
    np.testing.assert_allclose(exp.get_xdata(), thy.get_xdata())
    assert any("U_onset measured (44.0 m/s)" in k for k in lines)


def test_normalised_amplitude_without_theory_has_only_the_onset_curve(sweep):
    _, _, angles = sweep
    (s,) = normalised_amplitude_data(angles, theory_from_objects([{"alpha_deg": 3, "flutter_speed_mps": 50.0}]))
    assert s.model_flutter_speed_mps is None and s.by_model is None
    labels = [ln.get_label() for ln in plots.plot_normalised_amplitude([s]).axes[0].get_lines()]
    assert all("U_f model" not in k for k in labels) and any("U_onset" in k for k in labels)


def test_onset_figure_shows_the_bracket_of_one_speed_step(sweep):
    _, _, angles = sweep
    od = onset_data(angles)
    np.testing.assert_allclose(od.onset_speed_mps, [44.0])
    np.testing.assert_allclose(od.last_stable_speed_mps, [42.0])
    np.testing.assert_allclose(od.bracket_below_mps, [2.0])
    np.testing.assert_allclose(od.onset_frequency_hz, [F_LCO], atol=0.05)
    fig = plots.plot_flutter_speed(od)
    ax = fig.axes[0]
    # the error bar's segment runs from the last stable speed to the onset
    segs = [seg for coll in ax.collections for seg in coll.get_segments()]
    assert any(np.allclose(sorted(seg[:, 1]), [42.0, 44.0]) for seg in segs)
    fig = plots.plot_flutter_frequency(od)
    (line,) = [ln for ln in fig.axes[0].get_lines() if ln.get_label().startswith("experiment")]
    np.testing.assert_allclose(line.get_ydata(), od.onset_frequency_hz, atol=1e-9)


def test_lco_points_separate_the_limit_cycles_from_the_buffeting(sweep):
    from analysis.report.figure_data import lco_points

    _, _, angles = sweep
    (p,) = lco_points(angles).values()
    np.testing.assert_allclose(p.speed_mps, [44.0, 46.0, 48.0])
    np.testing.assert_allclose(p.amplitude_over_h, [_amplitude_over_h(u) for u in p.speed_mps], rtol=0.02)
    assert np.all(p.spread_over_h < 0.1 * p.amplitude_over_h)  # a steady sinusoid barely varies
    np.testing.assert_allclose(p.buffet_speed_mps, [40.0, 42.0])
    np.testing.assert_allclose(p.buffet_frequency_hz, [27.0, 27.0], atol=0.5)  # the buffeting mode
    fig = plots.plot_lco_amplitude({0.0: (p.speed_mps, p.amplitude_over_h)}, (), "accelerometer",
                                   spread={0.0: p.spread_over_h},
                                   buffeting={0.0: (p.buffet_speed_mps, p.buffet_amplitude_over_h)})
    crosses = [ln for ln in fig.axes[0].get_lines() if (ln.get_label() or "").startswith("no LCO")]
    assert len(crosses) == 1 and list(crosses[0].get_xdata()) == [40.0, 42.0]
