"""The in-plane study: how the in-plane representation sets the cubic stiffness and flutter at angle of attack.

For each variant of :mod:`tunnel_sim.structure.inplane_variants` (exact condensation on a coarse Q1 or P1
mesh, split or vector modal expansions of size N, the project's fine-mesh vector expansion, the converged
tensor scaled uniformly) and each in-plane root condition, the study gives the quartic coefficients
relative to the project's converged ones and the flutter speed at 0 / 2 / 4 deg about the static state.
Flutter uses the aerodynamic model named in ``aero_model`` (the ROM by default: about 1 m/s above the
full lattice at these speeds); the bending modes and frequencies are the project's own.

Run ``python -m tunnel_sim.studies.inplane_study`` (Markdown table on stdout; ``--json`` for strict
JSON). Takes a few minutes, most of it in the dense membrane eigenproblems.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass, field

import numpy as np

from tunnel_sim.aeroelastic.options.build import AeroelasticSetup, build_setup
from tunnel_sim.aeroelastic.solvers.flutter import find_flutter, find_flutter_refined
from tunnel_sim.aeroelastic.model.system import ModalStructure
from tunnel_sim.structure.inplane_mesh import coarse_mesh
from tunnel_sim.structure.inplane_variants import (
    build_coarse_membrane,
    condensed_quartic_tensor_on,
    modal_quartic_tensors,
    unrelaxed_quartic_tensor,
)
from tunnel_sim.structure.vonkarman import membrane_stiffness_voigt

__all__ = [
    "G_COMPONENTS",
    "StudyConfig",
    "StudyRow",
    "VariantTensor",
    "flutter_by_angle",
    "inplane_study",
    "markdown_table",
    "mesh_convergence",
    "plate_slopes",
    "variant_tensors",
    "main",
]

G_COMPONENTS = ((0, 0, 0, 0), (1, 1, 1, 1), (0, 0, 1, 1))
"""The compared coefficients G_1111, G_2222, G_1122 (mode 1: first bending, mode 2: first torsion)."""

_ANGLES_DEG = (0.0, 2.0, 4.0)


@dataclass(frozen=True)
class StudyConfig:
    """What the study computes.

    Attributes
    ----------
    q1_divisions : int
        Divisions per patch side of the Q1 mesh (3 d^2 quadrilaterals; 17 -> 867).
    p1_divisions : int
        Root-chord divisions of the P1 mesh (d^2 triangles; 30 -> 900).
    split_sizes, vector_sizes : tuple of int
        Modal expansion sizes N on the Q1 mesh.
    fine_vector_size : int or None
        Vector expansion size on the project's own (P3, Argyris-mesh) in-plane problem; None skips it.
    springs_n_m2 : tuple of float
        Root spring stiffnesses k for the ``"spring"`` condition on the Q1 mesh, N/m^2.
    scales : tuple of float
        Uniform factors applied to the converged tensor.
    aero_model : {"rom", "full"}
    speed_range_mps : (float, float)
    grid_step_mps, tol_mps : float
    """

    q1_divisions: int = 17
    p1_divisions: int = 30
    split_sizes: tuple[int, ...] = (100, 300, 600)
    vector_sizes: tuple[int, ...] = (600, 1200)
    fine_vector_size: int | None = 600
    springs_n_m2: tuple[float, ...] = (1e1, 1e4, 1e7)
    scales: tuple[float, ...] = (100.0, 300.0)
    aero_model: str = "rom"
    speed_range_mps: tuple[float, float] = (20.0, 250.0)
    grid_step_mps: float = 2.0
    tol_mps: float = 1e-2


@dataclass
class VariantTensor:
    """One variant's quartic tensor for one root condition.

    Attributes
    ----------
    variant : str
        Short name, e.g. ``"Q1 exact"``, ``"split N=300"``.
    bc : str
        Root condition (``"zero"``, ``"full"``, ``"spring k=1e+04"``, ``"root_chord"``, ...).
    reference_bc : {"zero", "full"}
        Converged tensor it is compared with.
    tensor : ndarray, shape (n, n, n, n)
    mesh : str
        Where the in-plane field lives, e.g. ``"Q1, 867 el, 1838 dof"``.
    """

    variant: str
    bc: str
    reference_bc: str
    tensor: np.ndarray = field(repr=False)
    mesh: str = ""


@dataclass(frozen=True)
class StudyRow:
    """One line of the study table.

    Attributes
    ----------
    variant, bc, mesh : str
    g_ratio : tuple of float
        G_1111, G_2222, G_1122 over the converged values of ``reference_bc``.
    flutter_mps : tuple of (float or None)
        Flutter speed at 0, 2, 4 deg (None when not found; see ``flutter_status``).
    flutter_status : tuple of str
        :class:`~tunnel_sim.aeroelastic.solvers.flutter.FlutterPoint` status per angle.
    aero_model : str
    """

    variant: str
    bc: str
    mesh: str
    reference_bc: str
    g_ratio: tuple[float, float, float]
    flutter_mps: tuple[float | None, ...]
    flutter_status: tuple[str, ...]
    aero_model: str


def plate_slopes(setup: AeroelasticSetup):
    """The project's bending-mode slopes as a :data:`~tunnel_sim.structure.inplane_variants.SlopeFunction`."""

    def slopes(points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        shapes = setup.structure.evaluate(points_m)
        return shapes.dw_dx, shapes.dw_dy

    return slopes


def variant_tensors(setup: AeroelasticSetup, cfg: StudyConfig = StudyConfig()) -> list[VariantTensor]:
    """Quartic tensors of every variant and root condition of the study.

    Returns
    -------
    list of VariantTensor
        Converged, converged x scale, unrelaxed, Q1 exact (zero, full, springs, root chord, all edges),
        P1 exact, split and vector expansions on the Q1 mesh, vector expansion on the project's mesh.
    """
    sm = setup.structure
    mat = setup.cfg.material
    a_mat = membrane_stiffness_voigt(mat.youngs_modulus_pa, mat.poisson_ratio, mat.thickness_m)
    slopes = plate_slopes(setup)
    out: list[VariantTensor] = []
    conv_mesh = f"P{sm.mesh_info.get('inplane_element', 'P3')[1:]} on the plate mesh, {sm.mesh_info.get('n_triangles')} el"
    for bc in ("zero", "full"):
        out.append(VariantTensor("converged", bc, bc, sm.quartic_tensors[bc], conv_mesh))
    for scale in cfg.scales:
        for bc in ("zero", "full"):
            out.append(VariantTensor(f"converged x {scale:g}", bc, bc, scale * sm.quartic_tensors[bc], conv_mesh))

    q1 = build_coarse_membrane(coarse_mesh(sm.planform, "Q1", cfg.q1_divisions), sm.planform, slopes, a_mat)
    q1_mesh = f"Q1, {q1.n_elements} el, {q1.n_dofs} dof"
    out.append(VariantTensor("unrelaxed (u = v = 0)", "any", "zero", unrelaxed_quartic_tensor(q1), q1_mesh))
    for bc in ("zero", "full"):
        out.append(VariantTensor("Q1 exact", bc, bc, condensed_quartic_tensor_on(q1, bc), q1_mesh))
    for k in cfg.springs_n_m2:
        out.append(VariantTensor("Q1 exact", f"spring k={k:.0e}", "zero", condensed_quartic_tensor_on(q1, "spring", k), q1_mesh))
    for bc in ("root_chord", "all_edges"):
        out.append(VariantTensor("Q1 exact", bc, "full", condensed_quartic_tensor_on(q1, bc), q1_mesh))

    p1 = build_coarse_membrane(coarse_mesh(sm.planform, "P1", cfg.p1_divisions), sm.planform, slopes, a_mat)
    p1_mesh = f"P1, {p1.n_elements} el, {p1.n_dofs} dof"
    for bc in ("zero", "full"):
        out.append(VariantTensor("P1 exact", bc, bc, condensed_quartic_tensor_on(p1, bc), p1_mesh))

    for bc in ("zero", "full"):
        for n_modes, g in zip(cfg.split_sizes, modal_quartic_tensors(q1, bc, list(cfg.split_sizes), split=True)):
            out.append(VariantTensor(f"split N={n_modes}", bc, bc, g, q1_mesh))
        for n_modes, g in zip(cfg.vector_sizes, modal_quartic_tensors(q1, bc, list(cfg.vector_sizes), split=False)):
            out.append(VariantTensor(f"vector N={n_modes}", bc, bc, g, q1_mesh))

    if cfg.fine_vector_size is not None:
        out.extend(_fine_vector_tensors(setup, a_mat, cfg.fine_vector_size, conv_mesh))
    return out


def _fine_vector_tensors(setup: AeroelasticSetup, a_mat: np.ndarray, n_modes: int, mesh_label: str) -> list[VariantTensor]:
    """The README's earlier variant: vector membrane modes of the project's own in-plane problem."""
    from tunnel_sim.structure.mesh import clamp_facets
    from tunnel_sim.structure.model import INPLANE_ELEMENT_ORDER, clamp_end_vertices
    from tunnel_sim.structure.vonkarman import (
        build_membrane_problem,
        expanded_quartic_tensor,
        inplane_fixed_dofs,
    )

    sm = setup.structure
    basis = sm.fe_basis()
    mesh = basis.mesh
    problem = build_membrane_problem(mesh, basis, sm.phi_dofs, a_mat, inplane_order=INPLANE_ELEMENT_ORDER)
    out = []
    for bc in ("zero", "full"):
        fixed = inplane_fixed_dofs(problem, clamp_facets(mesh, sm.planform), clamp_end_vertices(mesh, sm.planform), bc)
        g = expanded_quartic_tensor(problem, fixed, [n_modes])[0]
        out.append(VariantTensor(f"vector N={n_modes} (project mesh)", bc, bc, g, mesh_label))
    return out


def flutter_by_angle(
    setup: AeroelasticSetup, tensor: np.ndarray, cfg: StudyConfig = StudyConfig(), angles_deg=_ANGLES_DEG
) -> tuple[tuple[float | None, ...], tuple[str, ...]]:
    """Flutter speed (m/s, None if not found) and status at each angle, about the static state.

    The structure is the project's modes, frequencies and damping with the cubic tensor ``tensor``. With
    ``cfg.aero_model == "full"`` the full lattice is searched within 4 m/s of the ROM's crossing.
    """
    sm = setup.structure
    zeta = np.full(sm.n_modes, setup.cfg.structure.modal_damping)
    structure = ModalStructure(sm.omega_rad_s, zeta, tensor)
    model = setup.model(cfg.aero_model).with_structure(structure)
    guide = setup.model("rom").with_structure(structure) if cfg.aero_model == "full" else None
    speeds, statuses = [], []
    for a in angles_deg:
        alpha = math.radians(a)
        if guide is None:
            f = find_flutter(model, alpha, cfg.speed_range_mps, cfg.grid_step_mps, cfg.tol_mps)
        else:  # the full lattice near the ROM's crossing (whole range if the ROM finds none)
            f, _ = find_flutter_refined(model, guide, alpha, cfg.speed_range_mps, cfg.grid_step_mps, 4.0, cfg.tol_mps)
        speeds.append(float(f.speed_mps) if f.status == "found" else None)
        statuses.append(f.status)
    return tuple(speeds), tuple(statuses)


def inplane_study(setup: AeroelasticSetup | None = None, cfg: StudyConfig = StudyConfig()) -> list[StudyRow]:
    """Tabulate every variant: G ratios to the converged tensor and flutter at 0 / 2 / 4 deg.

    Parameters
    ----------
    setup : AeroelasticSetup, optional
        The paper's configuration when None.
    cfg : StudyConfig

    Returns
    -------
    list of StudyRow
    """
    setup = build_setup() if setup is None else setup
    rows = []
    for vt in variant_tensors(setup, cfg):
        ref = setup.structure.quartic_tensors[vt.reference_bc]
        ratio = tuple(float(vt.tensor[c] / ref[c]) for c in G_COMPONENTS)
        speeds, statuses = flutter_by_angle(setup, vt.tensor, cfg)
        rows.append(StudyRow(vt.variant, vt.bc, vt.mesh, vt.reference_bc, ratio, speeds, statuses, cfg.aero_model))
    return rows


def mesh_convergence(
    setup: AeroelasticSetup | None = None,
    q1_divisions: tuple[int, ...] = (10, 17, 20, 34),
    p1_divisions: tuple[int, ...] = (30, 60),
    cfg: StudyConfig = StudyConfig(),
) -> list[StudyRow]:
    """Exact condensation on refined Q1 and P1 meshes (zero and full root conditions), with flutter."""
    setup = build_setup() if setup is None else setup
    sm = setup.structure
    mat = setup.cfg.material
    a_mat = membrane_stiffness_voigt(mat.youngs_modulus_pa, mat.poisson_ratio, mat.thickness_m)
    slopes = plate_slopes(setup)
    rows = []
    for element, sizes in (("Q1", q1_divisions), ("P1", p1_divisions)):
        for d in sizes:
            problem = build_coarse_membrane(coarse_mesh(sm.planform, element, d), sm.planform, slopes, a_mat)
            label = f"{element}, {problem.n_elements} el, {problem.n_dofs} dof"
            for bc in ("zero", "full"):
                g = condensed_quartic_tensor_on(problem, bc)
                ref = sm.quartic_tensors[bc]
                ratio = tuple(float(g[c] / ref[c]) for c in G_COMPONENTS)
                speeds, statuses = flutter_by_angle(setup, g, cfg)
                rows.append(StudyRow(f"{element} exact", bc, label, bc, ratio, speeds, statuses, cfg.aero_model))
    return rows


def _speed_cell(speed: float | None, status: str, hi: float) -> str:
    if speed is not None:
        return f"{speed:.1f}"
    return {"stable": f"> {hi:g}"}.get(status, status)


def markdown_table(rows: list[StudyRow], cfg: StudyConfig = StudyConfig()) -> str:
    """The study as a Markdown table (G ratios to 2-3 significant figures, speeds to 0.1 m/s)."""
    hi = cfg.speed_range_mps[1]
    head = (
        "| variant | root condition | in-plane field | G1111 / conv | G2222 / conv | G1122 / conv "
        "| flutter 0 deg | 2 deg | 4 deg |\n|---|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for r in rows:
        ratios = " | ".join(f"{x:.3g}" for x in r.g_ratio)
        speeds = " | ".join(_speed_cell(s, st, hi) for s, st in zip(r.flutter_mps, r.flutter_status))
        lines.append(f"| {r.variant} | {r.bc} | {r.mesh} | {ratios} | {speeds} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: print the study table (Markdown) or strict JSON."""
    parser = argparse.ArgumentParser(prog="python -m tunnel_sim.studies.inplane_study", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="strict JSON instead of Markdown")
    parser.add_argument("--model", choices=("rom", "full"), default="rom", help="aerodynamic model for flutter")
    parser.add_argument(
        "--mesh-convergence", action="store_true", help="exact condensation on refined Q1 / P1 meshes instead of the variants"
    )
    args = parser.parse_args(argv)
    cfg = StudyConfig(aero_model=args.model)
    rows = mesh_convergence(None, cfg=cfg) if args.mesh_convergence else inplane_study(None, cfg)
    if args.json:
        json.dump({"status": "ok", "aero_model": cfg.aero_model, "rows": [asdict(r) for r in rows]}, sys.stdout, indent=1, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(markdown_table(rows, cfg))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
