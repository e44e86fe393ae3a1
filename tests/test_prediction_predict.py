"""Flutter predictions against the model's truth and against synthetic dwells of known trend."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.prediction import DwellIdentification, IdentifiedMode, predict_flutter
from analysis.prediction.identify import dynamic_pressure_pa
from analysis.prediction.margins import zimmerman_weissenburger, zw_margin_of_modes

RHO = 1.225


def _mode(f_hz, zeta, f_sd=None, z_sd=None, shape=(1.0, 0.0)):
    s = np.asarray(shape, dtype=complex)
    return IdentifiedMode(float(f_hz), float(zeta), f_sd if f_sd is not None else 1e-4 * f_hz,
                          z_sd if z_sd is not None else 1e-4, s / np.linalg.norm(s))


def _dwell(u, modes, alpha=0.0):
    return DwellIdentification(float(u), alpha, dynamic_pressure_pa(RHO, u), 30.0, tuple(modes))


def test_zw_margin_is_zero_when_one_mode_has_no_decay_and_positive_when_both_decay():
    assert zimmerman_weissenburger(0.0, 60.0, 3.0, 150.0) == pytest.approx(0.0, abs=1e-6)
    assert zimmerman_weissenburger(2.0, 60.0, 0.0, 150.0) == pytest.approx(0.0, abs=1e-6)
    assert zimmerman_weissenburger(2.0, 60.0, 3.0, 150.0) > 0.0
    assert zimmerman_weissenburger(2.0, 60.0, -0.5, 150.0) < 0.0
    f, sd = zw_margin_of_modes(10.0, 0.2, 25.0, 0.03, (0.1, 0.01, 0.1, 0.005))
    assert f > 0 and sd > 0


@pytest.fixture(scope="module")
def setup():
    from tunnel_sim.aeroelastic.options.build import build_setup

    return build_setup()


@pytest.mark.parametrize("alpha_deg", [0.0, 2.0])
def test_zw_on_the_models_exact_roots_below_090_uf_predicts_uf_within_half_a_percent(setup, alpha_deg):
    """The model's own roots (ROM, 0.04 modal damping) at 30, 32, ... m/s below 0.90 U_f, as if identified exactly.

    Measured: -0.10 % at 0 deg, -0.08 % at 2 deg (from 20 m/s instead of 30: -0.5 %, -0.4 %; the quadratic
    in q is a local model of F near the boundary)."""
    from tunnel_sim.aeroelastic import root_sweep
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record

    rec = flutter_record(setup, alpha_deg, "zero", 0.04, "rom", (20.0, 80.0), max_frequency_hz=60.0)
    u_f = rec.flutter_speed_mps
    sweep = root_sweep(setup.model("rom"), np.arange(30.0, 0.9 * u_f, 2.0), np.radians(alpha_deg))
    dwells = []
    for i, u in enumerate(sweep.speeds_mps):
        lam = sweep.lam[i, :3]
        modes = [_mode(abs(x) / (2 * np.pi), -x.real / abs(x), shape=(1.0, 0.3 * k - 0.5)) for k, x in enumerate(lam)]
        dwells.append(_dwell(u, modes, alpha_deg))
    zw, de = predict_flutter(dwells, methods=["zimmerman_weissenburger", "damping_extrapolation"])
    print(f"U_f {u_f:.3f}; ZW {zw.flutter_speed_mps}; damping extrapolation {de.flutter_speed_mps}")
    assert zw.flutter_speed_mps == pytest.approx(u_f, rel=0.005)
    assert zw.dwells_used == tuple(float(u) for u in sweep.speeds_mps)


def _trend_dwells(rng, speeds, u_f, zeta0=0.06, sd=0.004):
    q_f = dynamic_pressure_pa(RHO, u_f)
    out = []
    for u in speeds:
        z_true = zeta0 * (1.0 - dynamic_pressure_pa(RHO, u) / q_f)
        out.append(_dwell(u, [_mode(10.0 + 0.05 * u, 0.3, 0.2, 0.05, (1.0, 1.0)),
                              _mode(30.0 - 0.1 * u, z_true + sd * rng.standard_normal(), 0.1, sd, (1.0, -1.0))]))
    return out


def test_the_fits_interval_covers_a_known_trend_about_90_percent_of_the_time():
    """200 synthetic angles: damping linear in q reaching zero at 44 m/s, sd 0.004 per dwell, dwells 26..38 m/s.

    The weighted quadratic in q alone (:func:`zero_crossing_speed`): measured, its 90 % interval covers U_f in 0.945
    of them, its one-sided 90 % bound is below U_f in 0.955 (0.875 and 0.925 from the covariance alone, before the
    bootstrap over dwells widened them where it is wider). The ``damping_extrapolation`` method takes the union
    with the line's (model-form error): measured 0.990 and 0.990, wider, never narrower."""
    from analysis.prediction.extrapolate import zero_crossing_speed

    rng = np.random.default_rng(7)
    u_f = 44.0
    n = 200
    cover = below = cover_m = below_m = 0
    for _ in range(n):
        dwells = _trend_dwells(rng, np.arange(26.0, 39.0, 2.0), u_f)
        q = np.array([d.dynamic_pressure_pa for d in dwells])
        z = np.array([d.modes[1].damping_ratio for d in dwells])
        zc = zero_crossing_speed(q, z, np.full(q.size, 0.004), RHO, degree=2)
        p = predict_flutter(dwells, methods=["damping_extrapolation"])[0]
        for iv, lb, is_method in ((zc.interval_90_mps, zc.lower_bound_90_mps, False),
                                  (p.interval_90_mps, p.lower_bound_90_mps, True)):
            ok = (iv[0] <= u_f <= iv[1]) if iv is not None else (lb is not None and lb <= u_f)
            low = lb is not None and lb <= u_f
            if is_method:
                cover_m += ok
                below_m += low
            else:
                cover += ok
                below += low
    print(f"quadratic: coverage {cover / n:.3f}, lower bound below U_f {below / n:.3f}; "
          f"method (union): {cover_m / n:.3f}, {below_m / n:.3f}")
    assert 0.82 <= cover / n <= 0.97
    assert 0.82 <= below / n <= 0.97
    assert cover_m >= cover and below_m >= below


def test_below_under_every_dwell_and_too_few_dwells_say_not_enough_dwells_naming_them():
    rng = np.random.default_rng(1)
    dwells = _trend_dwells(rng, [30.0, 32.0], 44.0)
    for p in predict_flutter(dwells, below_mps=20.0):
        assert p.flutter_speed_mps is None and p.lower_bound_90_mps is None
        assert "not enough dwells" in p.note and "30, 32" in p.note
    de = predict_flutter(dwells, methods=["damping_extrapolation"])[0]
    assert de.flutter_speed_mps is None and "not enough dwells" in de.note and "30, 32 m/s" in de.note


def test_dwells_all_past_the_onset_are_left_out_and_named():
    dwells = [_dwell(u, [_mode(12.0, 0.3, 0.2, 0.05, (1.0, 1.0)), _mode(22.0, -0.02, 0.1, 0.002, (1.0, -1.0))])
              for u in (46.0, 48.0, 50.0)]
    for p in predict_flutter(dwells, methods=["zimmerman_weissenburger", "damping_extrapolation"]):
        assert p.flutter_speed_mps is None
        assert "past the onset" in p.note and "46, 48, 50 m/s" in p.note
        assert "not enough dwells" in p.note


def test_no_crossing_gives_none_and_still_a_lower_bound():
    rng = np.random.default_rng(3)
    dwells = []
    for u in np.arange(20.0, 34.0, 2.0):  # damping rising with speed: no crossing in sight
        z = 0.03 + 0.0005 * u + 0.001 * rng.standard_normal()
        dwells.append(_dwell(u, [_mode(10.0, 0.3, 0.2, 0.05), _mode(28.0, z, 0.1, 0.001, (1.0, -1.0))]))
    de = predict_flutter(dwells, methods=["damping_extrapolation"])[0]
    assert de.flutter_speed_mps is None
    assert de.lower_bound_90_mps is not None and de.lower_bound_90_mps >= 32.0
    assert math.isfinite(de.lower_bound_90_mps)


def test_zw_interval_coverage_on_the_models_roots_with_identification_noise(setup):
    """200 synthetic angles: the model's roots (ROM, 0 deg) at 30..38 m/s perturbed by Gaussian noise of the sizes
    identified on a ROM recording (mode 1: f sd 0.4 Hz, zeta sd 0.04; mode 2: f sd 0.2 Hz, zeta sd 0.006), each
    dwell carrying those sds. Measured: the 90 % interval (or, when unbounded above, the lower bound) covers U_f in
    0.935 of them, the 90 % lower bound is below U_f in 0.96; 72 % of them see a crossing at all."""
    from tunnel_sim.aeroelastic import root_sweep
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record

    u_f = flutter_record(setup, 0.0, "zero", 0.04, "rom", (20.0, 80.0), max_frequency_hz=60.0).flutter_speed_mps
    sweep = root_sweep(setup.model("rom"), np.arange(30.0, 0.9 * u_f, 2.0))
    f_true = np.abs(sweep.lam[:, :2]) / (2 * np.pi)
    z_true = -sweep.lam[:, :2].real / np.abs(sweep.lam[:, :2])
    sd_f, sd_z = np.array([0.4, 0.2]), np.array([0.04, 0.006])
    rng = np.random.default_rng(11)
    cover = below = crossed = 0
    n = 200
    for _ in range(n):
        dwells = []
        for i, u in enumerate(sweep.speeds_mps):
            f = f_true[i] + sd_f * rng.standard_normal(2)
            z = z_true[i] + sd_z * rng.standard_normal(2)
            dwells.append(_dwell(u, [_mode(f[0], z[0], sd_f[0], sd_z[0], (1.0, 1.0)),
                                     _mode(f[1], z[1], sd_f[1], sd_z[1], (1.0, -1.0))]))
        (p,) = predict_flutter(dwells, methods=["zimmerman_weissenburger"])
        crossed += p.flutter_speed_mps is not None
        if p.interval_90_mps is not None:
            cover += p.interval_90_mps[0] <= u_f <= p.interval_90_mps[1]
        elif p.lower_bound_90_mps is not None:
            cover += p.lower_bound_90_mps <= u_f
        below += p.lower_bound_90_mps is not None and p.lower_bound_90_mps <= u_f
    print(f"ZW coverage {cover / n:.3f}, lower bound below U_f {below / n:.3f}, crossing found {crossed / n:.2f}")
    assert 0.82 <= cover / n <= 0.98
    assert 0.82 <= below / n <= 0.98


def test_an_unstable_looking_dwell_below_stable_ones_is_an_outlier_not_the_onset():
    dwells = []
    for u in np.arange(26.0, 40.0, 2.0):
        z = -0.10 if u == 28.0 else 0.05 * (1 - (u / 44.0) ** 2)
        dwells.append(_dwell(u, [_mode(10.0 + 0.1 * u, 0.3, 0.3, 0.05, (1.0, 1.0)),
                                 _mode(30.0 - 0.15 * u, z, 0.2, 0.03 if u == 28.0 else 0.004, (1.0, -1.0))]))
    (de,) = predict_flutter(dwells, methods=["damping_extrapolation"])
    assert "past the onset" not in de.note and "kept although unstable-looking" in de.note and "28 m/s" in de.note
    assert 28.0 in de.dwells_used


def _env(kind):
    from analysis.prediction.envelope import EnvelopeStatistics

    alpha = {"resonance": -1.0, "undecided": 0.1, "lco": 3.0}[kind]
    return EnvelopeStatistics(alpha, 0.2, 0.0 if kind == "resonance" else 0.5, 3.0, 25.0, kind)


def test_dwells_whose_envelope_is_no_longer_a_significant_resonance_are_left_out_at_the_top():
    """The amplitude-stiffened dwell nearest flutter (envelope "undecided", its damping biased upward, as the ROM's
    turbulence-driven plate shows at 0.97-1.0 U_f) is not fitted; an undecided dwell below resonances is kept.

    Truth: damping linear in q reaching zero at 44 m/s, exact (sd 1e-4); the top dwell at 42 m/s carries the
    stiffened damping 0.03 instead of the line's 0.0054. With it the crossing moves far above 44 m/s; without it
    the prediction is the truth."""
    u_f = 44.0
    q_f = dynamic_pressure_pa(RHO, u_f)
    dwells = []
    for u in np.arange(26.0, 44.0, 2.0):
        z = 0.06 * (1.0 - dynamic_pressure_pa(RHO, u) / q_f)
        kind = "resonance"
        if u == 42.0:
            z, kind = 0.03, "undecided"
        if u == 30.0:
            kind = "undecided"
        d = _dwell(u, [_mode(10.0 + 0.1 * u, 0.3, 0.3, 0.05, (1.0, 1.0)), _mode(30.0 - 0.15 * u, z, 0.05, 1e-4, (1.0, -1.0))])
        dwells.append(DwellIdentification(d.speed_mps, d.alpha_deg, d.dynamic_pressure_pa, d.duration_s, d.modes,
                                          envelope=_env(kind)))
    (de,) = predict_flutter(dwells, methods=["damping_extrapolation"])
    assert 42.0 not in de.dwells_used and 30.0 in de.dwells_used
    assert "42 m/s (42: envelope not a significant resonance)" in de.note
    assert de.flutter_speed_mps == pytest.approx(u_f, rel=1e-3)
    (with_top,) = predict_flutter([DwellIdentification(d.speed_mps, d.alpha_deg, d.dynamic_pressure_pa, d.duration_s,
                                                       d.modes) for d in dwells], methods=["damping_extrapolation"])
    assert 42.0 in with_top.dwells_used
    assert with_top.flutter_speed_mps is None or with_top.flutter_speed_mps > 1.02 * u_f


def test_the_bootstrap_over_dwells_lowers_the_bound_when_the_top_dwells_carry_a_bias_their_sds_do_not_say():
    """200 synthetic angles: damping linear in q reaching zero at 44 m/s, sd 0.004 per dwell, dwells 20..40 m/s,
    the two fastest biased upward by 0.006 (1.5 sd: the amplitude-stiffened dwells nearest flutter, whose
    bootstrap sd does not see it). The quadratic then bends away (its 90 % interval is unbounded in nearly all),
    and its one-sided 90 % lower bound is below U_f in 0.41 of them from the covariance alone, in 0.55 with the
    bootstrap over dwells: not the 0.9 of unbiased dwells (the test above), but less often a bound above flutter."""
    from analysis.prediction.extrapolate import zero_crossing_speed

    rng = np.random.default_rng(3)
    u_f, n = 44.0, 200
    speeds = np.arange(20.0, 41.0, 2.0)
    q = dynamic_pressure_pa(RHO, speeds)
    bias = np.where(speeds >= 38.0, 0.006, 0.0)
    below = {0: 0, 1000: 0}
    for _ in range(n):
        z = 0.06 * (1.0 - q / dynamic_pressure_pa(RHO, u_f)) + bias + 0.004 * rng.standard_normal(q.size)
        for n_boot in below:
            lb = zero_crossing_speed(q, z, np.full(q.size, 0.004), RHO, degree=2, n_boot=n_boot).lower_bound_90_mps
            below[n_boot] += lb is not None and lb <= u_f
    print({k: v / n for k, v in below.items()})
    assert below[1000] >= below[0] + 0.08 * n
