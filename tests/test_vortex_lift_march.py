"""The vortex lift (``aero.leading_edge_vortex``) in the compiled marcher and the tunnel node.

The compiled evaluation equals the numpy reference and its tangent is the derivative of its force; the
compiled march equals the numpy option marcher; a varying wash (gusts) enters each step at its own time;
the node flies the option and its LCO is the theory's with the same option, while the two geometric options
are refused in one line naming the key.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.aeroelastic.marchers.marching import MarchState, march
from tunnel_sim.aeroelastic.options.vortex_lift import STRIP_LOADING, vortex_lift_terms
from tunnel_sim.aeroelastic.options.vortex_lift_kernel import pack_vortex_lift, vortex_lift_eval
from tunnel_sim.config import ConfigError, SimConfig


def _setup(**aero_keys):
    base = SimConfig()
    return build_setup(base.replace(aero=dataclasses.replace(base.aero, **aero_keys)))


@pytest.fixture(scope="module")
def lev_setup():
    return _setup(leading_edge_vortex=True)


@pytest.mark.parametrize("application", ["leading_edge", "strip_loading"])
def test_compiled_vortex_lift_equals_numpy_reference_and_its_tangent_is_its_derivative(application):
    setup = _setup(leading_edge_vortex=True, vortex_lift_application=application)
    terms = vortex_lift_terms(setup.aero_options)
    assert (terms.application == STRIP_LOADING) == (application == "strip_loading")
    n, n_plate = setup.structure.n_modes, setup.lattice.n_plate
    rng = np.random.default_rng(7)
    q = 2e-3 * rng.standard_normal(n)
    rows = -math.radians(3.0) + 0.01 * rng.standard_normal((3, n_plate))  # a mean incidence and a gust
    lev = pack_vortex_lift(terms, 11.0, rows[1:], rows[0])
    line_e, normal_e = terms.external(rows)
    for row in range(3):
        f_ref, t_ref = terms.force_and_tangent(11.0, q, line_e[row], normal_e[row])
        f, t = np.empty(n), np.empty((n, n))
        vortex_lift_eval(lev, q, row, f, t, True)
        np.testing.assert_allclose(f, f_ref, rtol=1e-11, atol=1e-13 * np.abs(f_ref).max())
        np.testing.assert_allclose(t, t_ref, rtol=1e-10, atol=1e-12 * np.abs(t_ref).max())
    # the tangent is the force's derivative (central differences, step 1e-6 of the state; last row)
    h = 1e-6 * np.linalg.norm(q)
    fd = np.column_stack([(terms.force_and_tangent(11.0, q + h * e, line_e[2], normal_e[2])[0]
                           - terms.force_and_tangent(11.0, q - h * e, line_e[2], normal_e[2])[0]) / (2 * h)
                          for e in np.eye(n)])
    np.testing.assert_allclose(t_ref, fd, rtol=0, atol=1e-7 * np.abs(fd).max())


def test_vortex_lift_terms_are_the_options_steady_vortex_lift(lev_setup):
    """On the flat lattice the march's force is the static equilibrium's vortex lift, at any q."""
    opt = lev_setup.aero_options
    terms = opt.march_terms
    rng = np.random.default_rng(3)
    q = 1e-3 * rng.standard_normal(lev_setup.structure.n_modes)
    a = math.radians(2.0)
    line_e, normal_e = terms.external(np.full((1, lev_setup.lattice.n_plate), -a))
    f, _ = terms.force_and_tangent(7.0, q, line_e[0], normal_e[0])
    np.testing.assert_allclose(f, opt.steady_generalised_force(7.0, q, a, vortex_only=True), rtol=1e-10,
                               atol=1e-14)


@pytest.mark.parametrize("aero_model", ["full", "rom"])
def test_compiled_march_with_vortex_lift_equals_the_option_marcher(lev_setup, aero_model):
    from tunnel_sim.aeroelastic.marchers.option_march import frozen_vortex_lift, march_with_force

    model = lev_setup.model(aero_model)
    system = model.at_speed(52.2)
    a = math.radians(3.0)
    state = MarchState.at_rest(model.aero.n_states, model.n_modes)
    state.q[0] = 1e-3
    force = frozen_vortex_lift(model.aero_options, system.dynamic_factor, np.zeros(model.n_modes), a)
    ref = march_with_force(system, state.copy(), 400, system.w_ext(a), force, force.tangent(state.q), tol=1e-11)
    got = march(system, state.copy(), 400, system.w_ext(a), tol=1e-11)
    np.testing.assert_allclose(got.q, ref.q, rtol=0, atol=1e-8 * np.abs(ref.q).max())
    np.testing.assert_allclose(got.state.s, ref.state.s, rtol=0, atol=1e-8 * np.abs(ref.state.s).max())
    # and the option does act: the same march without it differs at the percent level
    linear = dataclasses.replace(model, aero_options=None).at_speed(52.2)
    lin = march(linear, state.copy(), 400, linear.w_ext(a), tol=1e-11)
    assert np.abs(lin.q - got.q).max() > 1e-2 * np.abs(got.q).max()


def _reference_march_with_rows(system, terms, state, w_rows, w_prev, tol=1e-12):
    """Trapezoidal march with the vortex lift at each time level's own wash (numpy, exact tangent)."""
    model = system.model
    st, aero = model.structure, model.aero
    line_e, normal_e = terms.external(np.vstack([w_prev[None, :], w_rows]))
    qd = system.dynamic_factor
    s, q, v = state.s.copy(), state.q.copy(), state.v.copy()
    out = []
    for k in range(w_rows.shape[0]):
        w0, w1 = (w_prev if k == 0 else w_rows[k - 1]), w_rows[k]
        fv0, _ = terms.force_and_tangent(qd, q, line_e[k], normal_e[k])
        rhs = (system.mq @ q + system.mv @ v + system.cq @ s + system.dq1 @ w1 + system.dq0 @ w0
               - 0.5 * st.nonlinear_force(q) + 0.5 * fv0)
        q1 = q.copy()
        for _ in range(40):
            fv1, tv1 = terms.force_and_tangent(qd, q1, line_e[k + 1], normal_e[k + 1])
            r = system.jacobian_linear @ q1 + 0.5 * st.nonlinear_force(q1) - 0.5 * fv1 - rhs
            dq = np.linalg.solve(system.jacobian_linear + 0.5 * st.nonlinear_tangent(q1) - 0.5 * tv1, r)
            q1 = q1 - dq
            if np.abs(dq).max() <= tol * np.abs(q1).max():
                break
        v1 = 2.0 / system.dt_s * (q1 - q) - v
        s = (aero.Ad @ s + system.b_eq @ q1 + system.b_ev @ v1 + system.b0_eq @ q + system.b0_ev @ v
             + aero.B1 @ w1 + aero.B0 @ w0)
        q, v = q1, v1
        out.append(q)
    return np.array(out)


def test_a_varying_wash_enters_each_step_at_its_own_time(lev_setup):
    """Gust rows: the compiled march equals a numpy march that evaluates the vortex lift at each time level's
    own wash; rows all equal to the constant wash give the constant-wash march."""
    model = lev_setup.model("rom")
    system = model.at_speed(48.0)
    a = math.radians(3.0)
    n_plate = lev_setup.lattice.n_plate
    state = MarchState.at_rest(model.aero.n_states, model.n_modes)
    state.q[0] = 1e-3
    const = march(system, state.copy(), 60, system.w_ext(a), tol=1e-12)
    same_rows = march(system, state.copy(), 60, np.repeat(system.w_ext(a)[None, :], 60, axis=0), tol=1e-12)
    np.testing.assert_allclose(same_rows.q, const.q, rtol=0, atol=1e-13 * np.abs(const.q).max())
    rng = np.random.default_rng(5)
    gust = 0.02 * np.cumsum(rng.standard_normal((61, n_plate)), axis=0) / 8.0
    rows = -a - gust  # upward gust over U at the collocation points
    got = march(system, state.copy(), 60, rows[1:], w_ext_prev=rows[0], tol=1e-12)
    ref = _reference_march_with_rows(system, model.aero_options.march_terms, state, rows[1:], rows[0])
    np.testing.assert_allclose(got.q, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    assert np.abs(got.q - const.q).max() > 1e-3 * np.abs(const.q).max()  # the gust did something


@pytest.mark.parametrize("key", ["deformed_static_lattice", "geometric_nonlinear_march"])
def test_node_refuses_the_geometric_options_in_one_line(key):
    from tunnel_sim.rig.simulation import RigSimulation

    with pytest.raises(ConfigError, match=f"aero.{key}") as err:
        RigSimulation(_setup(**{key: True}), 0, aero_model="full")
    assert "\n" not in str(err.value) and "the tunnel node" in str(err.value)


def _node_tip_amplitude(setup, speed_mps, alpha_deg, seconds, aero_model="rom"):
    from tunnel_sim.rig.simulation import RigSimulation

    sim = RigSimulation(setup, 2, aero_model=aero_model)
    sim.set_alpha(alpha_deg)
    while sim.mount_moving:  # the mount turns with the tunnel off, then the fan starts
        sim.step_block()
    sim.set_speed(speed_mps)
    sim.start()
    blocks = [sim.step_block() for _ in range(int(round(seconds / sim.block_duration_s)))]
    tail = blocks[-int(round(2.0 / sim.block_duration_s)):]
    tip = np.concatenate([b.truth.q_modal @ setup.tip_mode_values for b in tail]) / setup.cfg.material.thickness_m
    return sim, 0.5 * (tip.max() - tip.min())


def _still_air_setup(**aero_keys):
    """No turbulence: the settled LCO is then a pure limit cycle (half its peak-to-peak is its amplitude)."""
    base = SimConfig()
    turbulence = dataclasses.replace(base.tunnel.turbulence, intensity=0.0)
    return build_setup(base.replace(aero=dataclasses.replace(base.aero, **aero_keys),
                                    tunnel=dataclasses.replace(base.tunnel, turbulence=turbulence)))


def test_node_flies_the_vortex_lift_and_its_lco_is_the_theorys():
    """The node's LCO with the option (truth at the tip, ROM, set to 52.2 m/s, 3 deg, no turbulence) is the
    theory's LCO with the same option on the node's own model at the fan's speed within 3 % (measured:
    15.42 against 15.57 h), and 20 % or more above the node without it (10.49 h; theory 10.59 h)."""
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco

    setup = _still_air_setup(leading_edge_vortex=True)
    h = setup.cfg.material.thickness_m
    sim, node_amp = _node_tip_amplitude(setup, 52.2, 3.0, 12.0)
    assert sim.model.aero_options is not None
    theory = simulate_lco(sim.model, setup.tip_mode_values @ sim.basis, h, sim.fan_speed_mps, math.radians(3.0),
                          8.0, 2.0)
    assert node_amp == pytest.approx(theory.metrics.amplitude_over_h, rel=0.03)
    _, linear_amp = _node_tip_amplitude(_still_air_setup(), 52.2, 3.0, 12.0)
    assert node_amp > 1.2 * linear_amp
