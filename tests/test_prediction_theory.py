"""The theory's root sweep (V-g, V-f) read beside the identified modes: like with like, same speed and angle."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.prediction import DwellIdentification, IdentifiedMode
from analysis.prediction.predict import predict_angle
from analysis.report.document import identification_theory_rows
from analysis.report.pipeline import AngleResult
from analysis.report.theory import load_theory


def _sweep_doc(alpha):
    u = [30.0, 32.0, 34.0]
    return {"alpha_deg": alpha, "flutter_speed_mps": 44.1, "flutter_frequency_hz": 22.8, "inplane_bc": "zero",
            "modal_damping": 0.04, "sweep": {"speeds_mps": u, "frequency_hz": [[9.7, 27.7], [10.0, 27.2], [10.4, 26.6]],
                                             "damping_ratio": [[0.27, 0.061], [0.29, 0.062], [0.30, 0.061]],
                                             "damping_per_s": [[0, 0]] * 3}}


def test_root_sweep_is_read_and_interpolated_at_the_dwell_speed(tmp_path):
    (tmp_path / "sweep.json").write_text(json.dumps(_sweep_doc(0.0)))
    th = load_theory(tmp_path)
    assert th.sweep_at(0.0) is not None and th.sweep_at(2.0) is None
    f, z = th.modes_at(0.0, 31.0)
    assert z == pytest.approx([0.28, 0.0615])
    # the undamped natural frequency |lambda| / 2 pi (the sweep's is the damped one), like the identification's
    fn30, fn32 = 9.7 / np.sqrt(1 - 0.27 ** 2), 10.0 / np.sqrt(1 - 0.29 ** 2)
    assert f[0] == pytest.approx(0.5 * (fn30 + fn32))
    assert th.modes_at(0.0, 40.0) is None  # outside the sweep: no number made up
    assert th.flutter_speed_at(0.0) == pytest.approx(44.1)


def test_identified_modes_are_set_beside_the_nearest_branch_at_the_same_speed(tmp_path):
    (tmp_path / "sweep.json").write_text(json.dumps(_sweep_doc(0.0)))
    th = load_theory(tmp_path)
    shape = np.array([1.0, 0.0], dtype=complex)
    dwells = [DwellIdentification(u, 0.0, 0.5 * 1.225 * u * u, 30.0,
                                  (IdentifiedMode(f, 0.055, 0.2, 0.005, shape),)) for u, f in ((32.0, 27.1),)]
    angle = AngleResult(0.0, None, None, (), (), predict_angle(dwells))
    (row,) = identification_theory_rows([angle], th)
    (m,) = row["dwells"][0]["modes"]
    assert m["model_branch"] == 2 and m["model_frequency_hz"] == pytest.approx(27.2 / np.sqrt(1 - 0.062 ** 2))
    assert m["model_damping_ratio"] == pytest.approx(0.062)
    assert m["damping_error_over_sd"] == pytest.approx((0.055 - 0.062) / 0.005)


def test_tunnel_sim_theory_root_sweeps_are_the_models_roots_and_read_by_the_analysis(tmp_path):
    """``tunnel-sim theory --sweep rom`` writes per angle the roots the analysis sets identified modes beside."""
    from tunnel_sim.aeroelastic import root_sweep
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.theory import theory_dataset

    setup = build_setup()
    from daq.wire import strict_json

    data = theory_dataset(setup, [0.0], [30.0, 36.0], "rom", "rom", duration_s=2.5, sweep_model="rom")
    (tmp_path / "theory.json").write_text(strict_json.dumps(data))  # as tunnel-sim theory writes it
    th = load_theory(tmp_path)
    truth = root_sweep(setup.model("rom"), np.array([30.0, 36.0]))
    f, z = th.modes_at(0.0, 36.0)
    assert f == pytest.approx(np.abs(truth.lam[1]) / (2 * np.pi)) and z == pytest.approx(truth.damping_ratio[1])
    assert th.flutter_speed_at(0.0) is not None  # the flutter records still read
