"""Theory data set loading, the figures' data, and the report from analysed synthetic dwells."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.report import plots
from analysis.inputs.recording import AnalysisInputError
from analysis.report.theory import load_theory, theory_from_objects
from daq.wire import strict_json


def test_theory_records_found_in_nested_and_parallel_list_forms(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps({
        "flutter_boundary": {"zero": [{"alpha_deg": 0, "flutter_speed_mps": 42.8, "flutter_frequency_hz": 23.1,
                                       "inplane_bc": "zero"},
                                      {"alpha_deg": 2, "flutter_speed_mps": 46.0, "flutter_frequency_hz": 23.6,
                                       "inplane_bc": "zero"}]},
        "lco": [{"alpha_deg": 3, "speed_mps": [52, 46], "amplitude_over_h": [2.4, 1.0], "frequency_hz": [24, 23.5]}],
    }))
    (tmp_path / "b.json").write_text(json.dumps({"alpha_deg": 2, "inplane_bc": "full", "flutter_speed_mps": 58.5}))
    th = load_theory(tmp_path)
    labels = [c.label for c in th.flutter]
    assert labels == ["full", "zero"]
    zero = th.flutter[1]
    np.testing.assert_allclose(zero.alpha_deg, [0, 2])
    assert th.flutter_speed_at(1.0, "zero") == pytest.approx(44.4)
    (lco,) = th.lco
    np.testing.assert_allclose(lco.speed_mps, [46, 52])  # sorted by speed
    np.testing.assert_allclose(lco.amplitude_over_h, [1.0, 2.4])


def test_theory_without_records_is_an_error(tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"hello": 1}))
    with pytest.raises(AnalysisInputError, match="no flutter"):
        load_theory(tmp_path)
    with pytest.raises(AnalysisInputError, match="no theory JSON"):
        load_theory(tmp_path / "empty_dir_that_does_not_exist")


def test_figures_carry_the_data_they_were_given():
    data = {0.0: (np.array([44.0, 48.0]), np.array([0.7, 1.6])), 3.0: (np.array([46.0]), np.array([1.5]))}
    th = theory_from_objects([{"alpha_deg": 0, "speed_mps": [44, 52], "amplitude_over_h": [0.6, 1.8]}])
    fig = plots.plot_lco_amplitude(data, th.lco)
    ax = fig.axes[0]
    ys = [tuple(np.round(line.get_ydata(), 6)) for line in ax.get_lines()]
    assert (0.7, 1.6) in ys and (1.5,) in ys and (0.6, 1.8) in ys
    # experiment and theory of one angle share a colour; the paper's marker per angle
    colours = {tuple(np.round(line.get_ydata(), 6)): line.get_color() for line in ax.get_lines()}
    assert colours[(0.7, 1.6)] == colours[(0.6, 1.8)]
    assert plots.marker_for(0.0) == "o" and plots.marker_for(3.0) == "^" and plots.marker_for(4.0) == "*"
    from analysis.report.figure_data import OnsetData

    nan = np.nan
    fig = plots.plot_flutter_speed(OnsetData(np.array([0.0, 3.0]), np.array([44.0, nan]), np.array([42.0, nan]),
                                             np.array([1.0, nan]), np.array([23.0, nan]), np.array([nan, nan]),
                                             np.array([nan, nan])))
    drawn = [(tuple(ln.get_xdata()), tuple(ln.get_ydata())) for ln in fig.axes[0].get_lines()]
    assert ((0.0,), (44.0,)) in drawn
    # the angle without an onset is left out, not drawn as 0 or NaN
    assert all(3.0 not in x for x, _ in drawn)


def test_reads_the_theory_json_of_tunnel_sim_theory(tmp_path):
    # the records exactly as tunnel-sim theory writes them (FlutterRecord / LcoRecord .to_dict())
    from tunnel_sim.aeroelastic.solvers.theory import FlutterRecord, LcoRecord

    flutter = [FlutterRecord(a, bc, "full", 0.04, u, f, s, "ok", 0.05, [0.6, 0.3, 0.1]).to_dict()
               for a, bc, u, f, s in [(0.0, "zero", 42.8, 23.1, 0.0), (2.0, "zero", 46.0, 23.6, 10.0),
                                      (0.0, "full", 42.8, 23.1, 0.0), (2.0, "full", 58.5, 26.0, 8.0)]]
    lco = [LcoRecord(0.0, u, amp, 0.0, 23.3, {"2": 0.01, "3": 0.02}, True, 0.0, "rom").to_dict()
           for u, amp in [(44.0, 0.8), (48.0, 1.6)]]
    lco.append(LcoRecord(0.0, 52.0, float("nan"), 0.0, float("nan"), {}, False, 0.0, "rom", "diverged").to_dict())
    (tmp_path / "theory.json").write_text(strict_json.dumps({"flutter": flutter, "lco": lco, "frequencies_hz": [7.5, 30.0]}))
    th = load_theory(tmp_path)
    assert [c.label for c in th.flutter] == ["full", "zero"]
    assert th.flutter_speed_at(2.0) == pytest.approx(46.0)  # the zero in-plane curve by default
    assert th.flutter_speed_at(2.0, "full") == pytest.approx(58.5)
    (c,) = th.lco
    np.testing.assert_allclose(c.speed_mps, [44.0, 48.0])  # the diverged run is left out
    np.testing.assert_allclose(c.amplitude_over_h, [0.8, 1.6])


def test_theory_at_a_point_is_compared_only_at_that_point():
    """A theory taken at (0.355, 0.33) m compares with a recording whose accelerometer was there, not with one
    whose accelerometer was elsewhere; the tip/point ratio off the theory's LCO range comes from the nearest
    LCO speed."""
    nan = float("nan")
    doc = {"point_m": [0.355, 0.33], "point_label": "accelerometer", "lco_model": "full", "lco": [
        {"alpha_deg": 1, "speed_mps": 44, "amplitude_over_h": 0.0, "amplitude_at_point_over_h": 0.0,
         "frequency_hz": nan, "tip_over_point_ratio": None, "model": "full"},
        {"alpha_deg": 1, "speed_mps": 46, "amplitude_over_h": 4.0, "amplitude_at_point_over_h": 3.0,
         "frequency_hz": 24.0, "frequency_at_point_hz": 24.0, "tip_over_point_ratio": 4.0 / 3.0},
        {"alpha_deg": 1, "speed_mps": 50, "amplitude_over_h": 8.0, "amplitude_at_point_over_h": 5.0,
         "frequency_hz": 25.0, "frequency_at_point_hz": 25.0, "tip_over_point_ratio": 1.6}]}
    th = theory_from_objects([doc])
    assert th.point_matches((0.355, 0.33)) and not th.point_matches((0.33, 0.20)) and not th.point_matches(None)
    assert th.lco_model == "full"
    at = th.lco_at(1.0, 48.0)
    assert at.amplitude_at_point_over_h == pytest.approx(4.0) and at.amplitude_tip_over_h == pytest.approx(6.0)
    assert at.tip_over_point_ratio == pytest.approx(0.5 * (4.0 / 3.0 + 1.6)) and at.ratio_speed_mps == 48.0
    low = th.lco_at(1.0, 44.0)
    assert low.tip_over_point_ratio == pytest.approx(4.0 / 3.0) and low.ratio_speed_mps == 46.0
    assert th.lco_at(1.0, 52.0) is None and th.lco_at(2.0, 46.0) is None
