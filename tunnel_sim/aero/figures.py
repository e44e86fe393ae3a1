"""Report figures of the aerodynamic model: lift slope beside its references, Wagner, Theodorsen, ROM error.

Each ``*_study`` function is pure (numbers in a dict); each ``plot_*`` writes one PNG from such a dict.
:func:`write_report_figures` runs them all into a directory (``tunnel-sim aero --figures DIR``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from tunnel_sim.aero.classic import theodorsen, wagner
from tunnel_sim.aero.eigen import aero_eigen, plot_eigenvalues
from tunnel_sim.aero.lattice import build_lattice
from tunnel_sim.aero.peer import peer_lift_slope
from tunnel_sim.aero.rom import build_rom, project_state_space
from tunnel_sim.aero.transfer import modal_transfer
from tunnel_sim.aero.uvlm import build_vortex_system, lift_coefficient
from tunnel_sim.config import AeroConfig, PlanformConfig

__all__ = [
    "lift_slope_study",
    "rectangle_system",
    "wagner_study",
    "theodorsen_study",
    "rom_error_study",
    "write_report_figures",
]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def lift_slope_study(planform: PlanformConfig, densities=(8, 15, 30), peer_grid=(40, 20)) -> dict[str, Any]:
    """CL_alpha (per rad, mirror on: the full wing) versus lattice density, and the references.

    Returns
    -------
    dict with ``n``, ``cl_alpha``, ``peer`` (independent horseshoe lattice), ``helmbold`` (DATCOM correlation),
    ``slender`` (pi AR / 2), ``aspect_ratio``.
    """
    vals = []
    for n in densities:
        lat = build_lattice(planform, AeroConfig(panels_per_root_chord=n, mirror=True))
        s = build_vortex_system(lat)
        vals.append(float(lift_coefficient(s, s.steady_load_matrix @ -np.ones(lat.n_plate))))
    a, b = planform.root_chord_m, planform.semi_span_m
    tan_le = math.tan(math.radians(planform.leading_edge_sweep_deg))
    ct = planform.tip_chord_m
    x_te_tip = b * tan_le + ct
    x_le = lambda y: y * tan_le  # noqa: E731
    x_te = lambda y: a + y * (x_te_tip - a) / b  # noqa: E731
    area_full = (a + ct) * b
    ar = (2 * b) ** 2 / area_full
    tan_half = ((b * tan_le + 0.5 * ct) - 0.5 * a) / b
    helmbold = 2 * math.pi * ar / (2 + math.sqrt(ar**2 * (1 + tan_half**2) + 4))
    peer = peer_lift_slope(x_le, x_te, b, *peer_grid)
    return {"n": list(densities), "cl_alpha": vals, "peer": peer, "helmbold": helmbold,
            "slender": math.pi * ar / 2, "aspect_ratio": ar}


def rectangle_system(aspect_ratio: float, n_chord: int = 8, wake_chords: float = 12.0, relaxation: float = 1.0):
    """Rectangle of full-span aspect ratio ``aspect_ratio`` with the reflection plane (the classic-theory cases)."""
    c = 0.1
    pl = PlanformConfig(root_chord_m=c, tip_chord_m=c, semi_span_m=aspect_ratio * c / 2, leading_edge_sweep_deg=0.0)
    lat = build_lattice(pl, AeroConfig(panels_per_root_chord=n_chord, wake_length_root_chords=wake_chords, mirror=True))
    return build_vortex_system(lat, relaxation)


def wagner_study(aspect_ratios=(12.0, 40.0), n_chord: int = 8) -> dict[str, Any]:
    """Indicial lift CL(s)/CL_steady after a step in alpha, s = 2 U t / c, for rectangles with the mirror."""
    out: dict[str, Any] = {"cases": []}
    for ar in aspect_ratios:
        s = rectangle_system(ar, n_chord)
        steps = s.lattice.n_wake_rows
        w = -np.ones(s.n_plate)
        _, f = s.simulate(np.tile(w, (steps, 1)))
        phi = lift_coefficient(s, f) / lift_coefficient(s, s.steady_load_matrix @ w)
        sv = 2.0 * (np.arange(steps) + 0.5) / n_chord
        late = sv >= 2.0
        out["cases"].append({"aspect_ratio": ar, "s": sv, "phi": phi,
                             "max_gap_s_ge_2": float(np.abs(phi[late] - wagner(sv[late])).max())})
    return out


def theodorsen_study(aspect_ratios=(12.0, 40.0), n_chord: int = 8, ks=None) -> dict[str, Any]:
    """Effective C(k) = (CL - pi k^2) / (-i k CL_alpha,3D) from harmonic plunge, versus Theodorsen.

    ``ks`` are the reduced frequencies (default 12 from 0.05 to 1).
    """
    ks = np.linspace(0.05, 1.0, 12) if ks is None else ks
    out: dict[str, Any] = {"k": np.asarray(ks), "theodorsen": theodorsen(ks), "cases": []}
    for ar in aspect_ratios:
        s = rectangle_system(ar, n_chord)
        cla = lift_coefficient(s, s.steady_load_matrix @ -np.ones(s.n_plate))
        ce = []
        for k in ks:
            _, f = s.harmonic_response(2.0 * k / n_chord, 1j * k * np.ones(s.n_plate))
            ce.append((lift_coefficient(s, f) - np.pi * k**2) / (-1j * k * cla))
        ce = np.array(ce)
        out["cases"].append({"aspect_ratio": ar, "c_eff": ce, "max_gap": float(np.abs(ce - out["theodorsen"]).max())})
    return out


def rom_error_study(system, ras=(1, 2, 3, 5, 7, 11, 15, 23, 31), thetas=(0.02, 0.05, 0.1), eig=None) -> dict[str, Any]:
    """Largest relative error of the ROM's generalised forces (plunge, mid-chord pitch, (y/b)^2 bending) over
    ``thetas`` (= omega d / U), with and without the static correction, versus Ra."""
    lat = system.lattice
    a = lat.root_chord_m
    b = float(lat.strip_y_m[-1, 1])

    def modes(p):
        x, y = p[:, 0], p[:, 1]
        return (np.column_stack([np.ones_like(x), -(x - a / 2) / a, (y / b) ** 2]),
                np.column_stack([0 * x, -np.ones_like(x) / a, 0 * x]))

    tr = modal_transfer(lat, modes)
    in_map = np.hstack([tr.dw_dx_colloc, tr.w_colloc / lat.grid_step_m])
    out_map = tr.w_load.T
    full = project_state_space(system.as_state_space(), in_map, out_map)
    eig = aero_eigen(system) if eig is None else eig
    u = lambda th: np.vstack([np.eye(3), 1j * th * np.eye(3)])  # noqa: E731
    ref = {th: full.harmonic(th, u(th)) for th in thetas}
    res: dict[str, Any] = {"ra": [], "n_states": [], "with_correction": [], "without_correction": [],
                           "thetas": list(thetas), "mirror": bool(lat.mirror), "n_plate": lat.n_plate}
    for ra in ras:
        errs = []
        for corr in (True, False):
            r = build_rom(system, ra, corr, eig=eig)
            ss = project_state_space(r.state_space, in_map, out_map)
            errs.append(max(float(np.abs(ss.harmonic(th, u(th)) - ref[th]).max() / np.abs(ref[th]).max()) for th in thetas))
        res["ra"].append(ra)
        res["n_states"].append(r.n_states)
        res["with_correction"].append(errs[0])
        res["without_correction"].append(errs[1])
    return res


def _plot_lift_slope(study: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    n = np.array(study["n"], float)
    ax.plot(1 / n, study["cl_alpha"], "o-", label="UVLM, steady (this model)")
    ax.axhline(study["peer"], color="g", ls="--", label=f"independent horseshoe VLM: {study['peer']:.3f}")
    ax.axhline(study["helmbold"], color="r", ls=":", label=f"Helmbold/DATCOM: {study['helmbold']:.3f}")
    for ni, v in zip(study["n"], study["cl_alpha"]):
        ax.annotate(f"n={ni}: {v:.3f}", (1 / ni, v), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_xlim(left=0)
    ax.set_xlabel("1 / n (n = panels per root chord; paper n = 15)")
    ax.set_ylabel("CL_alpha per rad (full wing, mirror)")
    ax.set_title(f"Lift-curve slope, AR {study['aspect_ratio']:.2f} (slender theory {study['slender']:.2f})")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def _plot_wagner(study: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    smax = max(c["s"][-1] for c in study["cases"])
    s = np.linspace(0, smax, 300)
    ax.plot(s, wagner(s), "k-", lw=2, label="Wagner (2D)")
    for c in study["cases"]:
        ax.plot(c["s"][1:], c["phi"][1:], ".-", ms=3,
                label=f"UVLM AR {c['aspect_ratio']:.0f} (max gap s>=2: {c['max_gap_s_ge_2']:.3f})")
    ax.set_ylim(0, 1.1)
    ax.set_xlabel("s = 2 U t / c")
    ax.set_ylabel("CL(s) / CL steady")
    ax.set_title("Indicial lift after a step in alpha (rectangle, reflection plane)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def _plot_theodorsen(study: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 5))
    c = study["theodorsen"]
    ax.plot(c.real, c.imag, "k-o", ms=3, lw=2, label="Theodorsen C(k)")
    for case in study["cases"]:
        ce = case["c_eff"]
        ax.plot(ce.real, ce.imag, ".-", label=f"UVLM AR {case['aspect_ratio']:.0f} (max |gap| {case['max_gap']:.3f})")
    ax.set_xlabel("Re C")
    ax.set_ylabel("Im C")
    ax.set_title(f"Harmonic plunge, k = {study['k'][0]:.2f}..{study['k'][-1]:.2f}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def _plot_rom_error(study: dict[str, Any], path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogy(study["ra"], study["with_correction"], "o-", label="with static correction")
    ax.semilogy(study["ra"], study["without_correction"], "s--", label="without")
    ax.set_xlabel("Ra (aerodynamic eigenmodes kept)")
    ax.set_ylabel("max relative error of Q")
    ax.set_title(f"ROM vs full model ({study['n_plate']} plate panels, mirror {'on' if study['mirror'] else 'off'}),\n"
                 f"generalised forces of plunge, pitch, bending; omega d/U in {study['thetas']}", fontsize=10)
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=130, bbox_inches="tight")
    plt.close(fig)
    return path


def write_report_figures(out_dir: str | Path, planform: PlanformConfig, aero: AeroConfig,
                         aspect_ratios=(12.0, 40.0)) -> dict[str, Any]:
    """Write every report figure into ``out_dir`` and return the numbers shown (JSON-able)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lat = build_lattice(planform, aero)
    s = build_vortex_system(lat, aero.wake_relaxation)
    eig = aero_eigen(s)
    files = [str(p) for p in plot_eigenvalues(eig, out, root_chord_m=lat.root_chord_m)]
    ls = lift_slope_study(planform)
    files.append(str(_plot_lift_slope(ls, out / "aero_lift_slope.png")))
    wg = wagner_study(aspect_ratios)
    files.append(str(_plot_wagner(wg, out / "aero_wagner.png")))
    th = theodorsen_study(aspect_ratios)
    files.append(str(_plot_theodorsen(th, out / "aero_theodorsen.png")))
    re = rom_error_study(s, eig=eig)
    files.append(str(_plot_rom_error(re, out / "aero_rom_error.png")))
    return {
        "files": files,
        "lift_slope": ls,
        "wagner_max_gap_s_ge_2": {c["aspect_ratio"]: c["max_gap_s_ge_2"] for c in wg["cases"]},
        "theodorsen_max_gap": {c["aspect_ratio"]: c["max_gap"] for c in th["cases"]},
        "rom_error": re,
        "slowest_eigenvalues_z": {"re": eig.z[:40].real, "im": eig.z[:40].imag},
    }
