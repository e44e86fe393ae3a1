"""Root tracking: the flutter point found by following the critical root equals the dense search's.

``find_flutter_tracked`` replaces ~20 dense eigensolves of the full lattice by two and a few LU
factorisations; it must give the same flutter speed and frequency as the dense Brent search (here run to a
tolerance 1000 times tighter than the command's 1 mm/s) within 1e-3 relative, in practice within 1e-6. The
ROM (same code path, 10x cheaper) runs in the default suite; the full lattice is marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.aeroelastic.solvers.flutter import find_flutter, find_flutter_refined, find_flutter_tracked
from tunnel_sim.aeroelastic.model.roots import linearise as _linearised
from tunnel_sim.aeroelastic.model.roots import roots_about as _eigen
from tunnel_sim.aeroelastic.solvers.root_tracking import refine_root

BAND_HZ = 60.0


@pytest.fixture(scope="module")
def setup():
    return build_setup()


def test_inverse_iteration_finds_the_dense_eigenvalue(setup):
    model = setup.model("rom")
    system, static = _linearised(model, 41.0, 0.0, None)
    z, vecs = _eigen(system, static, vectors=True)
    lam = system.continuous_roots(z)
    k = int(np.argmax(np.where((lam.imag > 0) & (lam.imag < 2 * np.pi * BAND_HZ), lam.real, -np.inf)))
    # start 2 % off in frequency and from a random vector: the nearest root is found to rounding level
    root = refine_root(model, 41.0, 0.0, complex(lam[k].real, 1.02 * lam[k].imag))
    assert abs(root.lam - lam[k]) < 1e-8 * abs(lam[k])
    v = vecs[:, k] / np.linalg.norm(vecs[:, k])
    assert abs(np.vdot(v, root.vector)) == pytest.approx(1.0, abs=1e-8)  # the same eigenvector, up to phase


@pytest.mark.parametrize("alpha_deg", [0.0, 3.0])
def test_tracked_flutter_equals_the_dense_search_rom(setup, alpha_deg):
    model = setup.model("rom")
    alpha = np.radians(alpha_deg)
    dense = find_flutter(model, alpha, (20.0, 80.0), 2.0, 1e-6, max_frequency_hz=BAND_HZ)
    assert dense.status == "found"
    # start 2 m/s above the crossing (the ROM's distance from the full lattice is about 1 m/s)
    tracked = find_flutter_tracked(model, alpha, dense.speed_mps + 2.0, (dense.speed_mps - 4.0, dense.speed_mps + 4.0),
                                   1e-3, BAND_HZ)
    assert tracked is not None and tracked.status == "found"
    assert tracked.speed_mps == pytest.approx(dense.speed_mps, rel=1e-6)
    assert tracked.frequency_hz == pytest.approx(dense.frequency_hz, rel=1e-6)
    np.testing.assert_allclose(tracked.mode_participation, dense.mode_participation, atol=1e-4)
    if alpha_deg:
        np.testing.assert_allclose(tracked.static.q, dense.static.q, rtol=1e-4, atol=1e-12)


@pytest.mark.slow
def test_tracked_flutter_equals_the_dense_search_full_lattice(setup):
    full, rom = setup.model("full"), setup.model("rom")
    tracked, _ = find_flutter_refined(full, rom, 0.0, (20.0, 80.0), 2.0, tol_mps=1e-3, max_frequency_hz=BAND_HZ)
    dense, _ = find_flutter_refined(full, rom, 0.0, (20.0, 80.0), 2.0, tol_mps=1e-5, max_frequency_hz=BAND_HZ,
                                    track=False)
    assert tracked.roots_at_flutter is not None  # the tracked path was taken, not the fallback
    assert tracked.speed_mps == pytest.approx(dense.speed_mps, rel=1e-5)
    assert tracked.frequency_hz == pytest.approx(dense.frequency_hz, rel=1e-5)
