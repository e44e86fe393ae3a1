"""Aerodynamic options: Polhamus vortex lift, the lattice on the deformed static shape, their config keys."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tunnel_sim.aero import build_lattice, build_vortex_system
from tunnel_sim.aero.deformed import (
    DeformedShape,
    deformed_steady_influence,
    deformed_vortex_system,
    ring_normal_influence_3d,
)
from tunnel_sim.aero.kernel import ring_w
from tunnel_sim.aero.polhamus import build_leading_edge_vortex, polhamus_lift_coefficient, rigid_wing_coefficients
from tunnel_sim.config import AeroConfig, ConfigError, SimConfig
from tunnel_sim.config_toml import config_from_dict


@pytest.fixture(scope="module")
def full_delta():
    """The paper's plate with the reflection plane: the full-span 45 deg delta of aspect ratio 4."""
    cfg = SimConfig()
    aero = dataclasses.replace(cfg.aero, mirror=True)
    lat = build_lattice(cfg.planform, aero)
    system = build_vortex_system(lat, aero.wake_relaxation)
    return cfg, system, build_leading_edge_vortex(system, cfg.planform.leading_edge_sweep_deg)


# ----------------------------------------------------------------------------------------------- config
def test_options_default_off_and_validated():
    a = AeroConfig()
    assert a.leading_edge_vortex is False and a.deformed_static_lattice is False
    cfg = config_from_dict({"aero": {"leading_edge_vortex": True, "deformed_static_lattice": True}})
    assert cfg.aero.leading_edge_vortex and cfg.aero.deformed_static_lattice
    with pytest.raises(ConfigError, match="aero.leading_edge_vortex"):
        config_from_dict({"aero": {"leading_edge_vortex": 1}})
    with pytest.raises(ConfigError, match="aero.deformed_static_tolerance"):
        config_from_dict({"aero": {"deformed_static_tolerance": 0.5}})
    with pytest.raises(ConfigError, match="aero.deformed_static_lattice"):
        AeroConfig(deformed_static_lattice="yes")


# ----------------------------------------------------------------------------------------------- Polhamus
def test_strip_suction_matches_polhamus_identity_with_trefftz_drag(full_delta):
    """Near-field per-strip suction vs K_v = (K_p - K_p^2 K_i) / cos(Lambda) with the far-field K_i."""
    _, _, lev = full_delta
    c = rigid_wing_coefficients(lev, 0.381)
    assert c.aspect_ratio == pytest.approx(4.0, rel=1e-9)
    # induced drag close to (and not below) the elliptic minimum 1 / (pi A)
    assert 1.0 <= c.k_i * math.pi * c.aspect_ratio < 1.05
    assert c.k_v_strip == pytest.approx(c.k_v_identity, rel=0.02)
    # lattice potential slope below Helmbold's low-aspect-ratio estimate (a delta carries less than that)
    helmbold = 2 * math.pi * 4 / (2 + math.sqrt(4**2 + 4))
    assert 0.8 * helmbold < c.k_p < helmbold


def test_rigid_delta_lift_curve_is_polhamus(full_delta):
    """The per-strip option at finite incidence (tangency sin(alpha), chordwise flow cos(alpha)) gives
    C_L = K_p sin a cos^2 a + K_v cos a sin^2 a with the analogy's K_v, to 2 % over 0..20 deg, odd in alpha."""
    _, system, lev = full_delta
    c = rigid_wing_coefficients(lev, 0.381)
    lat = system.lattice
    scale = 2 * lat.grid_step_m**2 / lat.planform_area_m2
    for deg in (-12.0, 2.0, 5.0, 10.0, 15.0, 20.0):
        a = math.radians(deg)
        w = np.full(lat.n_plate, -math.sin(a))
        pot, vor = lev.steady_forces(w, w)
        c_n = scale * (np.sum(pot) * math.cos(a) + np.sum(vor))
        c_l = c_n * math.cos(a)
        assert c_l == pytest.approx(float(polhamus_lift_coefficient(a, c.k_p, c.k_v_identity)), rel=0.02)
        assert np.sum(vor) * np.sign(a) > 0.0  # vortex lift on the suction side


def test_vortex_lift_is_quadratic_in_incidence(full_delta):
    _, system, lev = full_delta
    n = system.n_plate
    f1 = lev.vortex_panel_forces(system.steady_state(np.full(n, -0.01)), np.full(n, -0.01))
    f2 = lev.vortex_panel_forces(system.steady_state(np.full(n, -0.02)), np.full(n, -0.02))
    np.testing.assert_allclose(f2, 4.0 * f1, rtol=1e-9, atol=1e-15)


# ----------------------------------------------------------------------------------------------- 3-D lattice
def _flat_shape(lat, offset=0.0):
    n, m = lat.n_plate, lat.n_wake
    z = np.full((n, 4), offset)
    zero = np.zeros(n)
    return DeformedShape(z, np.full((m, 4), offset), zero + offset, zero, zero, zero + offset, zero, zero)


@pytest.mark.parametrize("mirror", [False, True])
def test_3d_influence_reduces_to_the_planar_kernel(mirror):
    cfg = SimConfig()
    aero = dataclasses.replace(cfg.aero, mirror=mirror, panels_per_root_chord=6)
    lat = build_lattice(cfg.planform, aero)
    flat = build_vortex_system(lat, aero.wake_relaxation)
    for offset in (0.0, 0.05):  # a rigid vertical shift changes nothing
        vs, bound = deformed_vortex_system(lat, _flat_shape(lat, offset), aero.wake_relaxation)
        np.testing.assert_allclose(vs.K_pp, flat.K_pp, atol=1e-13 * np.abs(flat.K_pp).max())
        np.testing.assert_allclose(vs.K_pw, flat.K_pw, atol=1e-13 * np.abs(flat.K_pp).max())
        lev = build_leading_edge_vortex(flat, 45.0)
        np.testing.assert_allclose(bound, lev.bound_influence, atol=1e-13 * np.abs(flat.K_pp).max())
        k_s, _ = deformed_steady_influence(lat, _flat_shape(lat, offset))
        np.testing.assert_allclose(np.linalg.inv(k_s), flat.steady_matrix[: lat.n_plate], rtol=1e-10, atol=1e-12)


def test_3d_kernel_sign_matches_planar_for_points_off_plane():
    """A point slightly above the plane sees the planar downwash in the limit of zero height."""
    rings = np.array([[[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]]])
    pts = np.array([[2.0, 0.5], [-1.0, 0.3], [0.5, 0.5]])
    planar = ring_w(pts, rings)
    rings3 = np.concatenate([rings, np.zeros((1, 4, 1))], axis=-1)
    pts3 = np.concatenate([pts, np.full((3, 1), 1e-7)], axis=-1)
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    np.testing.assert_allclose(ring_normal_influence_3d(pts3, normals, rings3), planar, rtol=1e-5)


# ----------------------------------------------------------------------------------------------- aeroelastic
@pytest.fixture(scope="module")
def setups():
    from tunnel_sim.aeroelastic.options.build import build_setup

    base = SimConfig()
    out = {}
    for name, keys in {"linear": {}, "lev": {"leading_edge_vortex": True}, "deformed": {"deformed_static_lattice": True}}.items():
        out[name] = build_setup(base.replace(aero=dataclasses.replace(base.aero, **keys)))
    return out


def _tip(setup, alpha_deg, speed=40.0):
    from tunnel_sim.aeroelastic.model.static import static_equilibrium

    st = static_equilibrium(setup.model("full").at_speed(speed), math.radians(alpha_deg))
    return float(setup.tip_mode_values @ st.q)


@pytest.mark.parametrize("option", ["lev", "deformed"])
def test_options_reduce_to_linear_as_deflection_vanishes(setups, option):
    """Relative change of the static tip from the linear model -> 0 with the incidence (and deflection):
    linearly for the vortex lift (~alpha), quadratically for the geometry (~deflection^2)."""
    assert setups["linear"].aero_options is None
    rel = []
    for a in (1.0, 0.1):
        lin, opt = _tip(setups["linear"], a), _tip(setups[option], a)
        rel.append(abs(opt / lin - 1.0))
    assert rel[0] > 1e-4  # the option does act at 1 deg
    assert rel[1] < (0.2 if option == "lev" else 0.05) * rel[0]


def test_numba_marcher_refuses_the_deformed_lattice_and_rom_is_not_deformed(setups):
    """The compiled marcher carries the vortex lift (tests/test_vortex_lift_march.py), not the lattice rebuilt
    about a static shape: it says so instead of marching the flat lattice under that option's name."""
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco
    from tunnel_sim.aeroelastic.marchers.marching import MarchState, march

    model = setups["deformed"].model("full")
    system = model.at_speed(40.0)
    with pytest.raises(ConfigError, match="aero.deformed_static_lattice"):
        march(system, MarchState.at_rest(model.aero.n_states, model.n_modes), 5, system.w_ext(0.0))
    setup = setups["deformed"]
    with pytest.raises(ConfigError, match="aero.deformed_static_lattice"):
        simulate_lco(setup.model("rom"), setup.tip_mode_values, 0.00239, 40.0, 0.01, 0.05, 0.02)


def test_option_marcher_equals_numba_marcher_without_options(setups):
    from tunnel_sim.aeroelastic.marchers.marching import MarchState, march
    from tunnel_sim.aeroelastic.marchers.option_march import march_with_force

    model = setups["linear"].model("full")
    system = model.at_speed(50.0)
    state = MarchState.at_rest(model.aero.n_states, model.n_modes)
    state.q[0] = 1e-3
    w = system.w_ext(math.radians(3.0))
    ref = march(system, state.copy(), 300, w, tol=1e-10)
    got = march_with_force(system, state.copy(), 300, w, tol=1e-10)
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=1e-9 * np.abs(ref.q).max())
    np.testing.assert_allclose(got.state.s, ref.state.s, rtol=0, atol=1e-9 * np.abs(ref.state.s).max())


def test_frozen_vortex_lift_equals_option_static_force(setups):
    """The march's quasi-static vortex lift is the static equilibrium's (flat lattice, any q)."""
    from tunnel_sim.aeroelastic.marchers.option_march import frozen_vortex_lift

    setup = setups["lev"]
    opt = setup.aero_options
    rng = np.random.default_rng(3)
    q = 1e-3 * rng.standard_normal(setup.structure.n_modes)
    a = math.radians(2.0)
    f = frozen_vortex_lift(opt, 7.0, np.zeros_like(q), a)
    np.testing.assert_allclose(f(q), opt.steady_generalised_force(7.0, q, a, vortex_only=True), rtol=1e-9,
                               atol=1e-14)


@pytest.mark.slow
def test_flutter_with_options_equals_linear_at_zero_angle_and_differs_at_four(setups):
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record

    lin0 = flutter_record(setups["linear"], 0.0, aero_model="rom")
    lev0 = flutter_record(setups["lev"], 0.0, aero_model="rom")
    assert lev0.flutter_speed_mps == pytest.approx(lin0.flutter_speed_mps, abs=2e-3)
    lin4 = flutter_record(setups["linear"], 4.0, aero_model="rom")
    lev4 = flutter_record(setups["lev"], 4.0, aero_model="rom")
    assert lev4.status == "found" and abs(lev4.flutter_speed_mps - lin4.flutter_speed_mps) > 0.5


def test_compiled_kernel_equals_numpy_kernel():
    from tunnel_sim.aero.moving import ring_normal_influence_compiled
    from tunnel_sim.aero.deformed import unit_normals

    rng = np.random.default_rng(1)
    pts = rng.standard_normal((30, 3))
    nrm = unit_normals(0.3 * rng.standard_normal(30), 0.3 * rng.standard_normal(30))
    rings = rng.standard_normal((12, 4, 3))
    horse = np.zeros(12, bool)
    horse[-3:] = True
    for mirror in (False, True):
        np.testing.assert_allclose(ring_normal_influence_compiled(pts, nrm, rings, horse, mirror),
                                   ring_normal_influence_3d(pts, nrm, rings, horse, mirror), rtol=1e-12, atol=1e-12)


def test_geometric_march_reduces_to_linear_march_as_deflection_vanishes():
    """The lattice following the plate equals the flat lattice as the deflection -> 0 (relative difference
    ~ deflection: 1e-2 deg gives ~1e-6, 1 deg ~4e-3 over 150 steps from rest)."""
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.marchers.geometric_march import GeometricState, march_geometric
    from tunnel_sim.aeroelastic.marchers.marching import MarchState, march

    base = SimConfig()
    setup = build_setup(base.replace(aero=dataclasses.replace(base.aero, geometric_nonlinear_march=True)))
    model = setup.model("full")
    linear = dataclasses.replace(model, aero_options=None)
    rel = []
    for a_deg in (0.01, 1.0):
        a = math.radians(a_deg)
        sy = linear.at_speed(45.0)
        ref = march(sy, MarchState.at_rest(linear.aero.n_states, linear.n_modes), 150, sy.w_ext(a))
        got, _ = march_geometric(model.at_speed(45.0), model.aero_options,
                                 GeometricState.at_rest(model.n_modes, setup.lattice), 150, a)
        tip_ref, tip_got = ref.q @ setup.tip_mode_values, got.q @ setup.tip_mode_values
        rel.append(np.abs(tip_got - tip_ref).max() / np.abs(tip_ref).max())
    assert rel[0] < 1e-4
    assert rel[0] < 1e-2 * rel[1]


def test_vortex_lift_application_keeps_each_strip_total(full_delta):
    """Spreading the vortex lift like the potential loading moves it, but keeps every strip's total."""
    _, system, lev = full_delta
    spread = dataclasses.replace(lev, application="strip_loading")
    n = system.n_plate
    w = np.full(n, -0.05)
    g = system.steady_state(w)
    f_le, f_sp = lev.vortex_panel_forces(g, w), spread.vortex_panel_forces(g, w)
    strips = system.lattice.panel_strip
    np.testing.assert_allclose(np.bincount(strips, f_sp), np.bincount(strips, f_le), rtol=1e-12)
    assert np.count_nonzero(f_sp) > np.count_nonzero(f_le)
    with pytest.raises(ConfigError, match="aero.vortex_lift_application"):
        config_from_dict({"aero": {"vortex_lift_application": "tip"}})


def test_lco_with_an_option_reports_the_response_at_the_point_asked_for(setups):
    """``tunnel-sim lco --point`` with an option on: the point's history is its mode values applied to the same
    march (so at the tip it equals the tip's), and a point nearer the root moves less."""
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco

    setup = setups["lev"]
    model = setup.model("full")
    h = setup.cfg.material.thickness_m
    at_tip = simulate_lco(model, setup.tip_mode_values, h, 48.0, math.radians(1.0), 0.3, 0.1,
                          point_mode_values=setup.tip_mode_values, point_m=[0.381, 0.381])
    np.testing.assert_array_equal(at_tip.point_over_h, at_tip.tip_over_h)
    assert at_tip.static_point_over_h == pytest.approx(at_tip.static_tip_over_h, rel=1e-12)
    inboard = simulate_lco(model, setup.tip_mode_values, h, 48.0, math.radians(1.0), 0.3, 0.1,
                           point_mode_values=setup.mode_values_at([0.30, 0.15]), point_m=[0.30, 0.15])
    assert inboard.point_metrics is not None and np.array_equal(inboard.point_m, [0.30, 0.15])
    assert 0.0 < abs(inboard.static_point_over_h) < abs(inboard.static_tip_over_h)
