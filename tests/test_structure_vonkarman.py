"""von Karman condensation: a closed-form large-deflection result, the in-plane modal expansion that
converges to the condensed coefficients, and the energy consistency of force and tangent."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from tunnel_sim.config import MeshConfig, PlanformConfig, SimConfig
from tunnel_sim.structure import build_structural_model, load_structural_model
from tunnel_sim.structure.geometry import planform_from_config
from tunnel_sim.structure.mesh import boundary_facets_where, build_plate_mesh, clamp_facets
from tunnel_sim.structure.model import clamp_end_vertices
from tunnel_sim.structure.modes import assemble_plate_matrices, edge_dofs, plate_basis, solve_plate_modes
from tunnel_sim.structure.vonkarman import (
    build_membrane_problem,
    condensed_quartic_tensor,
    cubic_force,
    cubic_tangent,
    expanded_quartic_tensor,
    inplane_fixed_dofs,
    membrane_stiffness_voigt,
    quartic_energy,
)


@pytest.fixture(scope="module")
def default_model(tmp_path_factory):
    # built once per test session (a cache private to the session), shared by the structure tests
    return load_structural_model(SimConfig(), cache_dir=tmp_path_factory.getbasetemp() / "structure-cache")


# ---------------------------------------------------------------- closed form: simply supported plate


def chu_herrmann_membrane_energy(a_m, b_m, e_pa, h_m, nu, amplitude_m):
    """Exact membrane energy of w = W sin(pi x / a) sin(pi y / b) on a simply supported rectangle whose
    edges are immovable normal to themselves and free tangentially (Chu & Herrmann 1956).

    The Airy function ``F = E h W^2 / 32 [(b/a)^2 cos(2 pi x / a) + (a/b)^2 cos(2 pi y / b)]`` plus the
    uniform stresses ``N_x0 = E h W^2 (al^2 + nu be^2) / (8 (1 - nu^2))`` (and x <-> y) that make the
    normal edge displacements vanish solves compatibility, equilibrium and the edge conditions exactly
    (no shear stress anywhere), so ``U_m = a b E h W^4 / 128 [(al^4 + be^4 + 2 nu al^2 be^2) / (1 - nu^2)
    + (al^4 + be^4) / 2]`` with al = pi / a, be = pi / b.
    """
    al, be = math.pi / a_m, math.pi / b_m
    return (
        a_m * b_m * e_pa * h_m * amplitude_m**4 / 128.0
        * ((al**4 + be**4 + 2.0 * nu * al**2 * be**2) / (1.0 - nu**2) + 0.5 * (al**4 + be**4))
    )


@pytest.mark.parametrize("aspect", [1.0, 1.5])
def test_simply_supported_plate_matches_chu_herrmann(aspect):
    a_m, e_pa, h_m, nu, rho = 0.3, 3.3e9, 0.00239, 0.45, 1145.0
    b_m = aspect * a_m
    cfg = PlanformConfig(root_chord_m=a_m, tip_chord_m=a_m, semi_span_m=b_m, leading_edge_sweep_deg=0.0,
                         clamp_fraction=1.0)
    pf = planform_from_config(cfg)
    mesh = build_plate_mesh(pf, 10, 0)
    basis = plate_basis(mesh, "argyris")
    d = e_pa * h_m**3 / (12 * (1 - nu**2))
    k, m = assemble_plate_matrices(basis, d, nu, rho * h_m)
    tol = 1e-9
    on_y_edges = lambda x, y: (np.abs(y) < tol) | (np.abs(y - b_m) < tol)  # noqa: E731 (edges along x)
    on_x_edges = lambda x, y: (np.abs(x) < tol) | (np.abs(x - a_m) < tol)  # noqa: E731 (edges along y)
    f_alx = boundary_facets_where(mesh, on_y_edges)
    f_aly = boundary_facets_where(mesh, on_x_edges)
    fixed = np.union1d(edge_dofs(basis, "argyris", f_alx, "simple", "x"), edge_dofs(basis, "argyris", f_aly, "simple", "y"))
    omega, phi = solve_plate_modes(k, m, fixed, 1)
    # linear check: omega = pi^2 (1/a^2 + 1/b^2) sqrt(D / m_p)
    omega_exact = math.pi**2 * (1 / a_m**2 + 1 / b_m**2) * math.sqrt(d / (rho * h_m))
    assert math.isclose(omega[0], omega_exact, rel_tol=1e-6)
    problem = build_membrane_problem(mesh, basis, phi, membrane_stiffness_voigt(e_pa, nu, h_m))
    vb = problem.basis
    normal_fixed = np.union1d(vb.get_dofs(f_aly).all(["u^1"]), vb.get_dofs(f_alx).all(["u^2"]))
    g = condensed_quartic_tensor(problem, normal_fixed)
    from tunnel_sim.structure.modes import evaluate_mode_shapes

    w_centre = evaluate_mode_shapes(basis, phi, np.array([[a_m / 2, b_m / 2]])).w[0, 0]
    # V = 1/4 G q^4 with W = q w_centre
    fe_energy_per_w4 = 0.25 * g[0, 0, 0, 0] / w_centre**4
    exact = chu_herrmann_membrane_energy(a_m, b_m, e_pa, h_m, nu, 1.0)
    assert fe_energy_per_w4 >= exact * (1 - 1e-9)  # Ritz in u, v: from above
    assert math.isclose(fe_energy_per_w4, exact, rel_tol=2e-3)


# ---------------------------------------------------------------- expansion versus condensation


@pytest.mark.parametrize("bc", ["full", "zero"])
def test_inplane_modal_expansion_converges_to_condensation(bc):
    """The paper's explicit in-plane modal expansion (mxy modes) converges to the condensation from above.

    A coarse mesh and P2 in-plane element keep the dense in-plane eigenproblem small; the property holds
    on any mesh.
    """
    cfg = SimConfig(mesh=MeshConfig(divisions=8, clamp_refinement_levels=2))
    cfg = dataclasses.replace(cfg, structure=dataclasses.replace(cfg.structure, n_modes=4))
    model = build_structural_model(cfg)
    basis = model.fe_basis()
    mesh = basis.mesh
    mat = cfg.material
    problem = build_membrane_problem(
        mesh, basis, model.phi_dofs,
        membrane_stiffness_voigt(mat.youngs_modulus_pa, mat.poisson_ratio, mat.thickness_m), inplane_order=2,
    )
    fixed = inplane_fixed_dofs(problem, clamp_facets(mesh, model.planform), clamp_end_vertices(mesh, model.planform), bc)
    g_exact = condensed_quartic_tensor(problem, fixed)
    sizes = [10, 50, 150, 600, 10**9]  # the paper used mxy = 600; the last is every free in-plane DOF
    expanded = expanded_quartic_tensor(problem, fixed, sizes)
    rng = np.random.default_rng(1)
    qs = rng.normal(size=(20, 4))
    v_exact = np.array([quartic_energy(g_exact, q) for q in qs])
    errors = []
    for g_m in expanded:
        v_m = np.array([quartic_energy(g_m, q) for q in qs])
        assert np.all(v_m >= v_exact * (1 - 1e-9))  # restricting u, v overestimates the membrane energy
        errors.append(np.max(v_m / v_exact - 1.0))
    assert all(e1 <= e0 + 1e-12 for e0, e1 in zip(errors, errors[1:])), errors  # monotone
    assert errors[0] > 1e-2  # a small expansion is visibly too stiff ...
    assert errors[-1] < 1e-8  # ... and the complete one is the condensation
    np.testing.assert_allclose(expanded[-1], g_exact, rtol=1e-7, atol=1e-9 * np.abs(g_exact).max())


@pytest.mark.slow
def test_paper_sized_expansion_on_default_model(default_model):
    """On the default mesh (P3 in-plane), mxy = 600 membrane eigenmodes are far from converged.

    Mode-1 bending of the cantilevered delta is nearly inextensional: the condensed membrane energy is
    a small difference of two large terms, so a truncated in-plane expansion overestimates it grossly.
    """
    model = default_model
    basis = model.fe_basis()
    mat = SimConfig().material
    problem = build_membrane_problem(
        basis.mesh, basis, model.phi_dofs[:, :3],
        membrane_stiffness_voigt(mat.youngs_modulus_pa, mat.poisson_ratio, mat.thickness_m), inplane_order=3,
    )
    for bc in ("full", "zero"):
        fixed = inplane_fixed_dofs(
            problem, clamp_facets(basis.mesh, model.planform), clamp_end_vertices(basis.mesh, model.planform), bc
        )
        g_exact = condensed_quartic_tensor(problem, fixed)
        np.testing.assert_allclose(g_exact, model.quartic_tensors[bc][:3, :3, :3, :3], rtol=1e-8)
        g600, g2000, g_all = expanded_quartic_tensor(problem, fixed, [600, 2000, 10**9])
        ratios = [g[0, 0, 0, 0] / g_exact[0, 0, 0, 0] for g in (g600, g2000, g_all)]
        assert ratios[0] > 10.0 and ratios[0] > ratios[1] > ratios[2], ratios
        assert abs(ratios[2] - 1.0) < 1e-5, ratios


# ---------------------------------------------------------------- energy consistency and symmetry


@pytest.mark.parametrize("bc", ["zero", "full"])
def test_force_is_energy_gradient_and_tangent_its_jacobian(default_model, bc):
    m = default_model
    rng = np.random.default_rng(7)
    q = rng.normal(size=m.n_modes) * 2e-3
    f = m.nonlinear_force(q, bc)
    jac = m.nonlinear_tangent(q, bc)
    eye = np.eye(m.n_modes)
    step = 1e-6 * np.linalg.norm(q)
    grad_fd = np.array(
        [(m.nonlinear_energy(q + step * e, bc) - m.nonlinear_energy(q - step * e, bc)) / (2 * step) for e in eye]
    )
    jac_fd = np.array([(m.nonlinear_force(q + step * e, bc) - m.nonlinear_force(q - step * e, bc)) / (2 * step) for e in eye]).T
    np.testing.assert_allclose(grad_fd, f, rtol=1e-6, atol=1e-7 * np.abs(f).max())
    np.testing.assert_allclose(jac_fd, jac, rtol=1e-6, atol=1e-7 * np.abs(jac).max())
    np.testing.assert_allclose(jac, jac.T, atol=1e-12 * np.abs(jac).max())
    # cubic homogeneity: f(2q) = 8 f(q), V(q) = q.f(q) / 4 (Euler)
    np.testing.assert_allclose(m.nonlinear_force(2 * q, bc), 8 * f, rtol=1e-12)
    assert math.isclose(m.nonlinear_energy(q, bc), 0.25 * q @ f, rel_tol=1e-12)
    # the membrane energy is non-negative
    assert all(m.nonlinear_energy(rng.normal(size=m.n_modes), bc) > 0 for _ in range(20))


def test_quartic_tensor_fully_symmetric(default_model):
    for bc, g in default_model.quartic_tensors.items():
        ref = np.abs(g).max()
        for perm in itertools.permutations(range(4)):
            np.testing.assert_allclose(g.transpose(perm), g, atol=1e-12 * ref, err_msg=f"{bc} {perm}")


def test_full_root_constraint_is_stiffer_than_zero(default_model):
    """u = v = 0 on the clamp minimises the membrane energy over a subset of the free-root fields."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = rng.normal(size=default_model.n_modes)
        assert default_model.nonlinear_energy(q, "full") >= default_model.nonlinear_energy(q, "zero") * (1 - 1e-12)


def test_force_kernels_agree_with_einsum():
    rng = np.random.default_rng(2)
    g = rng.normal(size=(5, 5, 5, 5))
    g = sum(g.transpose(p) for p in itertools.permutations(range(4))) / 24
    q = rng.normal(size=5)
    np.testing.assert_allclose(cubic_force(g, q), np.einsum("rstu,s,t,u->r", g, q, q, q), rtol=1e-12)
    np.testing.assert_allclose(cubic_tangent(g, q), 3 * np.einsum("rstu,t,u->rs", g, q, q), rtol=1e-12)
