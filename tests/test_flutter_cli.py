"""``tunnel-sim flutter``: strict JSON, the frequency band and the zero-damping request of Table 1.

At zeta = 0 the eighth plate mode (151 Hz in vacuo, about 140 Hz in air) grows slowly at every speed on the
paper's lattice. The growth is a lattice-resolution artefact (it shrinks as the lattice is refined, see the
slow test below), so the default search follows the roots below 60 Hz and reports what it left out.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from tunnel_sim.cli import main


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    # the session's structure cache (shared with the other structure tests), never the user's ~/.cache
    monkeypatch.setenv("VWT_CACHE_DIR", str(tmp_path_factory.getbasetemp() / "structure-cache"))


def _reject_constant(name: str):
    raise ValueError(f"non-standard JSON token {name}")


def _strict(text: str) -> dict:
    return json.loads(text, parse_constant=_reject_constant)


def _flutter_json(capsys, *extra: str) -> tuple[int, dict]:
    code = main(["flutter", "--json", *extra])
    return code, _strict(capsys.readouterr().out)


def test_zero_damping_rom_gives_a_finite_flutter_point_and_names_what_it_left_out(capsys):
    code, out = _flutter_json(capsys, "--zeta", "0", "--model", "rom")
    assert code == 0 and out["status"] == "found"
    assert math.isfinite(out["flutter_speed_mps"]) and math.isfinite(out["flutter_frequency_hz"])
    assert out["max_frequency_hz"] == 60.0
    assert 0.0 < out["flutter_frequency_hz"] < out["max_frequency_hz"]
    # bending-torsion: modes 1 and 2 dominate the flutter eigenvector
    assert sorted(np.argsort(out["mode_participation"])[-2:].tolist()) == [0, 1]
    excluded = out["excluded_roots"]
    assert excluded and all(r["frequency_hz"] >= 60.0 and r["growth_rate_per_s"] > 0.0 for r in excluded)
    # less damping, lower flutter speed: the zeta = 0.04 point of the same model lies above
    code, damped = _flutter_json(capsys, "--zeta", "0.04", "--model", "rom")
    assert code == 0 and damped["status"] == "found"
    assert out["flutter_speed_mps"] < damped["flutter_speed_mps"]


def test_all_roots_at_zero_damping_is_unstable_at_lowest_with_null_speed(capsys):
    code, out = _flutter_json(capsys, "--zeta", "0", "--model", "rom", "--max-frequency", "none")
    assert code == 1
    assert out["status"] == "unstable_at_lowest"
    assert out["flutter_speed_mps"] is None and out["flutter_frequency_hz"] is None
    assert out["max_frequency_hz"] is None and out["excluded_roots"] == []


def test_text_output_says_what_the_band_left_out(capsys):
    assert main(["flutter", "--zeta", "0", "--model", "rom"]) == 0
    text = capsys.readouterr().out
    assert "searched roots below 60 Hz; growing roots left out at" in text


@pytest.mark.parametrize("bad", ["0", "-5", "nan", "fast"])
def test_bad_max_frequency_is_a_one_line_error(bad):
    with pytest.raises(SystemExit, match="--max-frequency"):
        main(["flutter", "--model", "rom", "--max-frequency", bad])


@pytest.mark.slow
def test_zero_damping_full_lattice_gives_a_finite_flutter_point(capsys):
    code, out = _flutter_json(capsys, "--zeta", "0")
    assert code == 0 and out["status"] == "found" and out["model"] == "full"
    assert math.isfinite(out["flutter_speed_mps"]) and 0.0 < out["flutter_frequency_hz"] < 60.0


@pytest.mark.slow
def test_high_mode_negative_aero_damping_shrinks_with_lattice_refinement():
    """Mode 8 alone on the lattice (no other mode, no structural damping) grows at 40 m/s; the growth rate
    falls as the grid is refined (measured 2.36, 1.44, 0.84 1/s at 10, 15, 20 panels per root chord), so it
    is a discretisation artefact of the lattice, not flutter. Its time step is not the cause: at 40 m/s the
    mode has omega dt = 0.56, and the structure alone stays on |z| = 1 to 1e-12."""
    from tunnel_sim.aero.transfer import ModalTransfer
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.model.roots import roots_about as _eigen
    from tunnel_sim.aeroelastic.model.system import ModalStructure
    from tunnel_sim.config import SimConfig

    def growth(n_panels: int, rho: float | None = None) -> float:
        cfg = SimConfig()
        cfg = dataclasses.replace(cfg, aero=dataclasses.replace(cfg.aero, panels_per_root_chord=n_panels))
        setup = build_setup(cfg)
        model = setup.model("full", "zero", 0.0, air_density_kg_m3=rho)
        tr, st = model.transfer, model.structure
        one = dataclasses.replace(
            model,
            structure=ModalStructure(st.omega_rad_s[[7]], np.zeros(1), None),
            transfer=ModalTransfer(tr.w_colloc[:, [7]], tr.dw_dx_colloc[:, [7]], tr.w_load[:, [7]]),
        )
        system = one.at_speed(40.0)
        lam = system.continuous_roots(_eigen(system, None))
        upper = lam[lam.imag > 2.0 * np.pi * 100.0]
        return float(np.max(upper.real))

    assert abs(growth(15, rho=1e-12)) < 1e-6  # no air: the trapezoidal structure is exactly neutral
    g = [growth(n) for n in (10, 15, 20)]
    assert g[0] > g[1] > g[2] > 0.0
    assert g[2] < 0.7 * g[1] < 0.7**2 * g[0]


@pytest.mark.parametrize("bad", ["1,1", "0.3", "a,b", "nan,0.2"])
def test_bad_lco_point_is_a_one_line_error(bad):
    with pytest.raises(SystemExit, match="--point"):
        main(["lco", "--speed", "50", "--model", "rom", "--point", bad, "--duration", "0.5", "--window", "0.2"])


def test_lco_at_a_point_is_the_same_run_seen_elsewhere(capsys):
    """``--point`` at the tip gives the tip's numbers (ratio 1); at the accelerometer the amplitude is the tip's
    over the reported ratio, and the frequency is the same (one run)."""
    args = ["lco", "--speed", "50", "--model", "rom", "--duration", "3", "--window", "1", "--json"]
    assert main(args + ["--point", "0.381,0.381"]) == 0
    tip = json.loads(capsys.readouterr().out)
    assert tip["amplitude_at_point_over_h"] == pytest.approx(tip["amplitude_tip_over_h"], rel=1e-9)
    assert tip["tip_over_point_ratio"] == pytest.approx(1.0, rel=1e-9)
    assert main(args + ["--point", "accelerometer"]) == 0
    acc = json.loads(capsys.readouterr().out)
    assert acc["point_m"] == pytest.approx([0.355, 0.33])
    assert acc["amplitude_tip_over_h"] == pytest.approx(tip["amplitude_tip_over_h"], rel=1e-9)
    assert acc["amplitude_at_accelerometer_over_h"] * acc["tip_over_point_ratio"] == pytest.approx(
        acc["amplitude_tip_over_h"], rel=1e-9)
    assert 1.2 < acc["tip_over_point_ratio"] < 2.0  # the sensor reads less than the tip (bending-torsion mix)
    assert acc["frequency_at_accelerometer_hz"] == pytest.approx(acc["frequency_tip_hz"], rel=1e-3)
