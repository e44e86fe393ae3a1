"""The discrete aeroelastic machinery on small synthetic systems with known answers.

These checks do not need the plate or the lattice: in-vacuo trapezoidal roots, consistency of the time
marcher with the transition matrix, static equilibrium = settled march, the exact tangent, energy decay.
"""

from __future__ import annotations

import numpy as np
import pytest

from tunnel_sim.aero.state_space import StateSpace
from tunnel_sim.aero.transfer import ModalTransfer
from tunnel_sim.aeroelastic import AeroelasticModel, MarchState, ModalStructure, march, static_equilibrium


def _sym4(t: np.ndarray) -> np.ndarray:
    import itertools

    return sum(np.transpose(t, p) for p in itertools.permutations(range(4))) / 24.0


def _toy_model(
    aero_scale: float = 1.0, cubic_scale: float = 1e6, seed: int = 0, previous_input: bool = False
) -> AeroelasticModel:
    """3 modes, 6 aerodynamic states, 4 collocation points; random but stable aerodynamics.

    With ``previous_input`` the aerodynamics also depends on w^t (the B0 / D0 terms of a ROM)."""
    rng = np.random.default_rng(seed)
    n, ns, npts = 3, 6, 4
    omega = 2 * np.pi * np.array([7.5, 30.0, 35.0])
    zeta = np.full(n, 0.04)
    g = np.zeros((n, n, n, n))
    for o in range(n):
        g[o, o, o, o] = cubic_scale * (1.0 + o)
    g += _sym4(0.2 * cubic_scale * np.abs(rng.standard_normal((n, n, n, n))))
    a = np.diag(rng.uniform(0.2, 0.8, ns))
    b = aero_scale * rng.standard_normal((ns, npts)) * 0.1
    c = aero_scale * rng.standard_normal((npts, ns)) * 0.1
    d = aero_scale * np.eye(npts) * 0.05
    b0 = 0.5 * aero_scale * rng.standard_normal((ns, npts)) * 0.1 if previous_input else np.zeros((ns, npts))
    c1 = 0.5 * aero_scale * rng.standard_normal((npts, ns)) * 0.1 if previous_input else np.zeros((npts, ns))
    d0 = aero_scale * np.eye(npts) * 0.02 if previous_input else np.zeros((npts, npts))
    aero = StateSpace(Ad=a, B1=b, B0=b0, C1=c1, C0=c, D1=d, D0=d0)
    tr = ModalTransfer(
        w_colloc=rng.standard_normal((npts, n)),
        dw_dx_colloc=rng.standard_normal((npts, n)),
        w_load=rng.standard_normal((npts, n)),
    )
    return AeroelasticModel(ModalStructure(omega, zeta, _sym4(g)), aero, tr, grid_step_m=0.0254, air_density_kg_m3=1.225)


def test_in_vacuo_roots_are_the_trapezoidal_map_of_the_modes():
    model = _toy_model(aero_scale=0.0)
    system = model.at_speed(40.0)
    z = system.eigenvalues()
    st = model.structure
    lam = -st.damping_ratio * st.omega_rad_s + 1j * st.omega_rad_s * np.sqrt(1 - st.damping_ratio**2)
    dt = system.dt_s
    z_expected = (1 + lam * dt / 2) / (1 - lam * dt / 2)  # trapezoidal rule = bilinear map
    for ze in np.concatenate([z_expected, z_expected.conj()]):
        assert np.min(np.abs(z - ze)) < 1e-10
    # and the aerodynamic roots are untouched
    for za in np.diag(model.aero.Ad):
        assert np.min(np.abs(z - za)) < 1e-12


@pytest.mark.parametrize("previous_input", [False, True])
def test_linear_march_equals_powers_of_the_transition_matrix(previous_input):
    model = _toy_model(previous_input=previous_input)
    system = model.at_speed(30.0)
    rng = np.random.default_rng(1)
    x0 = MarchState(rng.standard_normal(6) * 1e-3, rng.standard_normal(3) * 1e-3, rng.standard_normal(3) * 1e-2)
    w_ext = np.zeros(4)
    res = march(system, x0, 50, w_ext, nonlinear=False)
    tm = system.transition_matrix()
    x = np.concatenate([x0.s, x0.q, x0.v])
    for _ in range(50):
        x = tm @ x
    np.testing.assert_allclose(np.concatenate([res.state.s, res.state.q, res.state.v]), x, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("previous_input", [False, True])
@pytest.mark.parametrize("nonlinear", [False, True])
@pytest.mark.parametrize("long_march", [False, True])
def test_a_varying_input_marched_at_once_equals_it_step_by_step(previous_input, nonlinear, long_march, monkeypatch):
    """The input terms of a march are computed for all its steps at once (one matrix product); fed one
    step at a time (a constant input per call, its terms from the step loop's own sums) the same input
    must give the same history to rounding, with the ``w^t`` term of a ROM carried across calls. A march
    longer than the limit of those products (here lowered to 10 steps) computes its terms step by step
    inside the kernel: the same history too."""
    import tunnel_sim.aeroelastic.marchers.marching as marching

    if long_march:
        monkeypatch.setattr(marching, "INPUT_TERMS_MAX_STEPS", 10)
    model = _toy_model(cubic_scale=1e7, previous_input=previous_input)
    system = model.at_speed(30.0)
    rng = np.random.default_rng(7)
    n_steps = 60
    w_rows = 0.05 * rng.standard_normal((n_steps, 4)) + system.w_ext(np.radians(2.0))
    w_start = 0.05 * rng.standard_normal(4)
    x0 = MarchState(rng.standard_normal(6) * 1e-3, rng.standard_normal(3) * 1e-3, rng.standard_normal(3) * 1e-2)
    at_once = march(system, x0, n_steps, w_rows, nonlinear=nonlinear, w_ext_prev=w_start)
    state, w_prev, q_steps = x0, w_start, []
    for k in range(n_steps):
        one = march(system, state, 1, w_rows[k], nonlinear=nonlinear, w_ext_prev=w_prev)
        state, w_prev = one.state, w_rows[k]
        q_steps.append(one.q[0])
    scale = np.abs(at_once.q).max()
    assert scale > 0.0
    np.testing.assert_allclose(at_once.q, np.array(q_steps), rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(at_once.state.s, state.s, rtol=0, atol=1e-11 * np.abs(state.s).max())
    if previous_input:  # the w^t term matters: without it the history differs far beyond rounding
        other = march(system, x0, n_steps, w_rows, nonlinear=nonlinear, w_ext_prev=w_rows[0])
        assert np.abs(other.q - at_once.q).max() > 1e-6 * scale


def test_tangent_matches_finite_differences():
    st = _toy_model().structure
    q = np.array([1e-3, -2e-3, 5e-4])
    jac = st.nonlinear_tangent(q)
    eps = 1e-8
    fd = np.column_stack([(st.nonlinear_force(q + eps * e) - st.nonlinear_force(q - eps * e)) / (2 * eps) for e in np.eye(3)])
    np.testing.assert_allclose(jac, fd, rtol=1e-6)


@pytest.mark.parametrize("previous_input", [False, True])
def test_static_equilibrium_is_where_the_nonlinear_march_settles(previous_input):
    model = _toy_model(cubic_scale=1.0, previous_input=previous_input)
    system = model.at_speed(20.0)
    alpha = np.radians(3.0)
    lin = static_equilibrium(system, alpha, nonlinear=False)
    # scale the cubic term so that it stiffens the plate by O(1) at this deflection
    st = model.structure
    scale = st.omega_rad_s[0] ** 2 / (np.abs(st.cubic).max() * np.abs(lin.q).max() ** 2)
    model = model.with_structure(ModalStructure(st.omega_rad_s, st.damping_ratio, st.cubic * scale))
    system = model.at_speed(20.0)
    static = static_equilibrium(system, alpha)
    k_a, k_w = system.steady_aero_matrices()
    res = system.stiffness @ static.q + model.structure.nonlinear_force(static.q) - k_a @ static.q - k_w @ system.w_ext(alpha)
    assert np.linalg.norm(res) < 1e-9 * np.linalg.norm(k_w @ system.w_ext(alpha))
    assert np.linalg.norm(lin.q - static.q) > 0.05 * np.linalg.norm(static.q)  # the nonlinearity matters
    # march from rest with the angle applied suddenly: the damped transient settles on the same state
    res = march(system, MarchState.at_rest(6, 3), 40000, system.w_ext(alpha))
    np.testing.assert_allclose(res.state.q, static.q, rtol=1e-6, atol=1e-12 * np.abs(static.q).max())
    np.testing.assert_allclose(res.state.s, static.aero_state, rtol=1e-6, atol=1e-9)


def test_undamped_nonlinear_free_vibration_conserves_energy():
    """Trapezoidal rule with the implicit cubic term: energy is conserved to the Newton tolerance per step."""
    model = _toy_model(aero_scale=0.0, cubic_scale=1e9)
    st = model.structure
    st0 = ModalStructure(st.omega_rad_s, np.zeros(3), st.cubic)
    system = model.with_structure(st0).at_speed(30.0)
    q0 = np.array([3e-3, 1e-3, -1e-3])
    res = march(system, MarchState(np.zeros(6), q0, np.zeros(3)), 5000, np.zeros(4))

    def energy(q, v):
        return 0.5 * v @ v + 0.5 * np.sum(st.omega_rad_s**2 * q**2) + 0.25 * q @ st.nonlinear_force(q)

    e0 = energy(q0, np.zeros(3))
    e = np.array([energy(q, v) for q, v in zip(res.q[::250], res.v[::250])])
    # the trapezoidal rule conserves the quadratic part exactly; the quartic part to O(dt^2) drift-free
    assert np.max(np.abs(e - e0)) / e0 < 2e-3
    assert res.newton_iterations.max() <= 6
