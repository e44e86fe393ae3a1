"""The in-plane study (slow, about 6 min): which in-plane representation gives which cubic stiffness and
flutter at angle of attack. Flutter with the ROM (about 1 m/s above the full lattice); the table and its
measured values are in docs/INPLANE_STUDY.md.

Decisive findings asserted here:

- the condensed quartic is a near-total cancellation of the unrelaxed membrane energy;
- exact condensation on ~900 bilinear quadrilaterals is within a small factor of the converged tensor and
  its flutter speeds close to the converged ones; linear triangles on ~900 elements are much stiffer;
- the paper's split u / v expansion converges with N, far faster than the vector expansion;
- in no variant is the full root constraint stiffer than the free one by more than a small margin
  (the paper: +12.5 m/s at 2 deg, +66 m/s at 4 deg); a soft root spring equals the free root;
- in no variant does the flutter speed turn down between 2 and 4 deg (the paper: 46 -> 44.1 m/s).
"""

from __future__ import annotations

import numpy as np
import pytest

from tunnel_sim.studies.inplane_study import StudyConfig, inplane_study

pytestmark = pytest.mark.slow

CFG = StudyConfig()
HI = CFG.speed_range_mps[1]


@pytest.fixture(scope="module")
def table():
    rows = inplane_study(None, CFG)
    return {(r.variant, r.bc): r for r in rows}


def _speed(row, angle_index: int) -> float:
    """Flutter speed, +inf when stable over the searched range (any other status fails the test)."""
    s, status = row.flutter_mps[angle_index], row.flutter_status[angle_index]
    if s is not None:
        return s
    assert status == "stable", (row.variant, row.bc, status)
    return np.inf


def test_the_condensed_quartic_is_a_near_total_cancellation(table):
    """u = v = 0 leaves 100-10000 times the converged energy (measured 7.9e3 / 421 / 1.8e3)."""
    ratio = np.array(table["unrelaxed (u = v = 0)", "any"].g_ratio)
    assert np.all(ratio > 100.0)


def test_coarse_exact_condensation_q1_is_close_and_p1_is_stiff(table):
    """Q1 on 867 elements: G within a factor 3.5 of converged (measured <= 3.21), flutter within 1.5 m/s at
    2 deg and 4 m/s at 4 deg (measured +1.0 / +3.1). P1 on 900 elements: G_1111 > 2x Q1's (measured 7.8 vs
    3.2) and 4 deg flutter > 7 m/s above converged (measured +9.7)."""
    for bc in ("zero", "full"):
        conv, q1, p1 = table["converged", bc], table["Q1 exact", bc], table["P1 exact", bc]
        assert all(1.0 <= r <= 3.5 for r in q1.g_ratio)
        assert abs(_speed(q1, 1) - _speed(conv, 1)) < 1.5
        assert abs(_speed(q1, 2) - _speed(conv, 2)) < 4.0
        assert p1.g_ratio[0] > 2.0 * q1.g_ratio[0] and p1.g_ratio[0] > 4.0
        assert _speed(p1, 2) > _speed(conv, 2) + 7.0


def test_split_expansion_converges_with_n_and_beats_the_vector_expansion(table):
    for bc in ("zero", "full"):
        g = [np.array(table[f"split N={n}", bc].g_ratio) for n in (100, 300, 600)]
        v2 = [_speed(table[f"split N={n}", bc], 1) for n in (100, 300, 600)]
        assert np.all(g[0] > g[1]) and np.all(g[1] > g[2])
        assert v2[0] > v2[1] > v2[2]
        # same N: split (up to 2N functions) is far below vector; even against vector N = 1200
        vec600, vec1200 = table["vector N=600", bc].g_ratio, table["vector N=1200", bc].g_ratio
        assert table["split N=600", bc].g_ratio[0] < 0.1 * vec1200[0] < vec600[0]
        # the project's earlier variant (600 vector modes on its own P3 field) is 100+ times too stiff
        assert table["vector N=600 (project mesh)", bc].g_ratio[0] > 100.0


def _rows_with_both_conditions(table):
    variants = sorted({v for v, bc in table if bc == "zero" and (v, "full") in table})
    assert len(variants) >= 10
    return [(table[v, "zero"], table[v, "full"]) for v in variants]


def test_no_variant_gives_the_papers_soft_full_contrast(table):
    """The full constraint is never more than 1 m/s stiffer than the free root (measured at most +0.5 m/s;
    with stiff variants the free root is the higher one); the paper has +12.5 m/s at 2 deg."""
    for zero, full in _rows_with_both_conditions(table):
        for k in (1, 2):
            vz, vf = _speed(zero, k), _speed(full, k)
            if np.isfinite(vz) and np.isfinite(vf):
                assert vf - vz < 1.0, (zero.variant, k)
            elif np.isfinite(vz):  # full stable over the range where zero flutters: would be a contrast
                pytest.fail(f"{zero.variant}: full stable to {HI} m/s at index {k}, zero {vz:.1f}")


def test_a_soft_root_spring_is_the_free_root_and_the_whole_root_chord_is_the_clamp(table):
    """Spring k <= 1e4 N/m^2: G equal to the pinned free root within 0.1 %; 1e7 within 5 % (measured +3.8 %
    on G_2222); flutter within 0.3 m/s. Whole root chord held: within 2 m/s of the clamp segment held.
    All edges held: no flutter in the range."""
    zero, full = table["Q1 exact", "zero"], table["Q1 exact", "full"]
    for k in CFG.springs_n_m2:
        spring = table["Q1 exact", f"spring k={k:.0e}"]
        np.testing.assert_allclose(spring.g_ratio, zero.g_ratio, rtol=1e-3 if k <= 1e4 else 0.05)
        for i in (1, 2):
            assert abs(_speed(spring, i) - _speed(zero, i)) < 0.3
    root = table["Q1 exact", "root_chord"]
    for i in (1, 2):
        assert abs(_speed(root, i) - _speed(full, i)) < 2.0
    edges = table["Q1 exact", "all_edges"]
    assert edges.g_ratio[0] > 100.0 and _speed(edges, 1) == np.inf


def test_no_variant_turns_down_between_2_and_4_deg(table):
    """Every variant and root condition: flutter speed increases 0 -> 2 -> 4 deg (or the plate no longer
    flutters in the range); the paper's free-root theory falls from 46 to 44.1 m/s."""
    for (variant, bc), row in table.items():
        v0, v2, v4 = (_speed(row, i) for i in range(3))
        if not np.isfinite(v2):
            assert not np.isfinite(v4), (variant, bc)
            continue
        assert v0 < v2 < v4, (variant, bc, v0, v2, v4)
