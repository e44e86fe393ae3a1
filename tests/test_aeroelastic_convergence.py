"""Convergence of the aeroelastic results and the in-plane representation behind the paper's numbers (slow).

- Lattice and time step: the aerodynamic step is tied to the lattice (U dt = d), so refining the lattice
  refines both. Measured at 52.2 m/s, alpha0 = 0 (full lattice): LCO half peak-to-peak 11.98 / 11.44 /
  10.99 h and frequency 26.82 / 26.42 / 26.04 Hz at 15 / 20 / 30 panels per root chord (about first
  order in d); flutter 43.19 / 43.66 m/s at 15 / 20.
- In-plane field: the paper expands u, v in mxy = 600 in-plane modes. On this mesh an expansion in 600
  membrane eigenmodes is far from the condensed (exact) membrane energy, and the flutter speed at an angle
  of attack, which depends on the stiffening by the static deflection, moves far up with it.
"""

from __future__ import annotations

import numpy as np
import pytest

from tunnel_sim.aeroelastic import ModalStructure, find_flutter
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.aeroelastic.solvers.lco import simulate_lco
from tunnel_sim.config import AeroConfig, SimConfig
from tunnel_sim.structure.model import INPLANE_ELEMENT_ORDER, clamp_end_vertices
from tunnel_sim.structure.mesh import clamp_facets
from tunnel_sim.structure.vonkarman import (
    build_membrane_problem,
    condensed_quartic_tensor,
    expanded_quartic_tensor,
    inplane_fixed_dofs,
    membrane_stiffness_voigt,
)

pytestmark = pytest.mark.slow


def _lco(panels: int):
    cfg = SimConfig().replace(aero=AeroConfig(panels_per_root_chord=panels))
    setup = build_setup(cfg)
    model = setup.model("full")
    r = simulate_lco(model, setup.tip_mode_values, cfg.material.thickness_m, 52.2, 0.0, duration_s=8.0, window_s=2.0)
    return r.metrics, find_flutter(model, 0.0, (38.0, 48.0), 2.0, 1e-3)


def test_lco_and_flutter_converge_with_lattice_and_time_step():
    """15 -> 20 panels per chord (dt 0.487 -> 0.365 ms at 52.2 m/s): amplitude within 6 %, frequency 2 %,
    flutter speed 2 %; and the change has the sign of a converging sequence (amplitude decreasing)."""
    m15, f15 = _lco(15)
    m20, f20 = _lco(20)
    assert m15.settled and m20.settled
    assert m20.amplitude_over_h == pytest.approx(m15.amplitude_over_h, rel=0.06)
    assert m20.frequency_hz == pytest.approx(m15.frequency_hz, rel=0.02)
    assert f20.speed_mps == pytest.approx(f15.speed_mps, rel=0.02)
    assert m20.amplitude_over_h < m15.amplitude_over_h


def test_a_600_mode_inplane_expansion_stiffens_the_plate_far_beyond_the_condensed_one():
    setup = build_setup()
    sm = setup.structure
    basis = sm.fe_basis()
    mesh = basis.mesh
    mat = setup.cfg.material
    problem = build_membrane_problem(
        mesh, basis, sm.phi_dofs, membrane_stiffness_voigt(mat.youngs_modulus_pa, mat.poisson_ratio, mat.thickness_m),
        inplane_order=INPLANE_ELEMENT_ORDER,
    )
    fixed = inplane_fixed_dofs(problem, clamp_facets(mesh, sm.planform), clamp_end_vertices(mesh, sm.planform), "zero")
    g600 = expanded_quartic_tensor(problem, fixed, [600])[0]
    g_exact = condensed_quartic_tensor(problem, fixed)
    np.testing.assert_allclose(g_exact, sm.quartic_tensors["zero"], rtol=1e-6, atol=1e-9 * np.abs(g_exact).max())
    rom = setup.model("rom")
    zeta = np.full(sm.n_modes, setup.cfg.structure.modal_damping)
    alpha = np.radians(2.0)
    exact = find_flutter(rom.with_structure(ModalStructure(sm.omega_rad_s, zeta, g_exact)), alpha, (20.0, 200.0), 2.0, 1e-2)
    trunc = find_flutter(rom.with_structure(ModalStructure(sm.omega_rad_s, zeta, g600)), alpha, (20.0, 200.0), 2.0, 1e-2)
    assert exact.status == "found" and exact.speed_mps < 50.0
    # measured: 102 m/s with 600 modes against 45 m/s condensed (paper, zero in-plane: 46 m/s; full: 58.5)
    assert trunc.status != "found" or trunc.speed_mps > 80.0
