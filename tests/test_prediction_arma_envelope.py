"""The ARMA/Jury stability parameter and the Noiray envelope test on synthetic signals of known character."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.prediction import IdentifiedMode, predict_flutter
from analysis.prediction.arma import fit_ar, jury_determinant, stability_parameter
from analysis.prediction.envelope import envelope_statistics, fit_envelope_pdf
from analysis.prediction.identify import DwellIdentification, dynamic_pressure_pa
from analysis.prediction.synthetic import modal_response

FS = 200.0


def test_jury_determinant_is_the_product_over_root_pairs_and_vanishes_on_the_unit_circle():
    rng = np.random.default_rng(0)
    for _ in range(20):
        r = rng.uniform(0.3, 0.99, 3)
        t = rng.uniform(0.1, 3.0, 3)
        z = np.concatenate([r * np.exp(1j * t), r * np.exp(-1j * t)])
        a = np.real(np.poly(z))
        prod = np.prod([1 - z[i] * z[j] for i in range(6) for j in range(i + 1, 6)]).real
        assert jury_determinant(a) == pytest.approx(prod, rel=1e-9, abs=1e-12)
    z = np.array([np.exp(0.7j), np.exp(-0.7j), 0.5 * np.exp(1.5j), 0.5 * np.exp(-1.5j)])
    assert jury_determinant(np.real(np.poly(z))) == pytest.approx(0.0, abs=1e-12)


def test_ar_fit_recovers_a_known_ar2():
    rng = np.random.default_rng(1)
    e = rng.standard_normal(20000)
    y = np.zeros_like(e)
    for t in range(2, e.size):
        y[t] = 1.6 * y[t - 1] - 0.8 * y[t - 2] + e[t]
    a, cov = fit_ar(y, 2)
    assert a[1] == pytest.approx(-1.6, abs=4 * np.sqrt(cov[0, 0]))
    assert a[2] == pytest.approx(0.8, abs=4 * np.sqrt(cov[1, 1]))


def test_stability_parameter_falls_as_the_critical_damping_falls_and_its_fit_crosses_near_the_truth():
    """Critical mode's damping linear in q to zero at 44 m/s, 60 s records: the Jury parameter of AR(4) on a
    two-mode signal falls with it; its extrapolation from 26-38 m/s lands within 10 % of 44 m/s (measured)."""
    phi = np.array([[1.0, 0.5], [0.3, -1.0]])
    u_f, rho = 44.0, 1.225
    dwells = []
    for k, u in enumerate(np.arange(26.0, 39.0, 2.0)):
        zeta = 0.05 * (1 - (u / u_f) ** 2)
        y = modal_response([12.0, 25.0], [0.2, zeta], phi, 60.0, FS, noise_fraction=0.02, seed=10 + k)
        y = (y - y.mean(0)) / y.std(0)
        value, sd = stability_parameter(y, FS, order=4)
        assert sd > 0
        dwells.append(DwellIdentification(float(u), 0.0, dynamic_pressure_pa(rho, u), 60.0, (), FS, (), value, sd))
    values = [d.stability_parameter for d in dwells]
    assert values[-1] < values[0]
    (p,) = predict_flutter(dwells, methods=["arma_jury"])
    print(f"arma_jury {p.flutter_speed_mps} {p.interval_90_mps} {p.lower_bound_90_mps}")
    assert p.flutter_speed_mps == pytest.approx(u_f, rel=0.10)


def test_envelope_pdf_of_gaussian_noise_is_rayleigh_and_of_a_noisy_limit_cycle_is_not():
    rng = np.random.default_rng(2)
    g = rng.standard_normal(200000) + 1j * rng.standard_normal(200000)
    alpha, beta = fit_envelope_pdf(np.abs(g))
    assert alpha == pytest.approx(-1.0, abs=0.05) and beta < 0.05
    lco = np.abs(3.0 + 0.5 * g)
    alpha, beta = fit_envelope_pdf(lco)
    assert alpha > 0 and beta > 0


def _mode(f, z):
    return IdentifiedMode(f, z, 0.1, 0.005, np.array([1.0, 0.0], dtype=complex))


def test_envelope_test_tells_a_forced_resonance_from_an_lco():
    t = np.arange(int(30 * FS)) / FS
    resonance = modal_response([24.0], [0.02], np.array([[1.0], [0.5]]), 30.0, FS, seed=4)
    rng = np.random.default_rng(5)
    lco = np.column_stack([np.sin(2 * np.pi * 24.0 * t), 0.5 * np.sin(2 * np.pi * 24.0 * t + 0.3)])
    lco = lco + 0.3 * modal_response([24.0], [0.02], np.array([[1.0], [0.5]]), 30.0, FS, seed=6) / resonance.std()
    lco += 0.05 * rng.standard_normal(lco.shape)
    r = envelope_statistics(resonance / resonance.std(0), FS, [_mode(24.0, 0.02)])
    c = envelope_statistics(lco / lco.std(0), FS, [_mode(24.0, 0.0)])
    print(r, c)
    assert r.classification == "resonance" and r.alpha < 0 and r.kurtosis == pytest.approx(3.0, abs=0.5)
    assert c.classification == "lco" and c.alpha > 0 and c.kurtosis < 2.5
