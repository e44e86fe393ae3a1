"""The structural model of the plate: linear modes plus the condensed von Karman cubic coefficients.

:class:`StructuralModel` is the contract of ``docs/ARCHITECTURE.md`` used by the aerodynamics, the instruments,
the aeroelastic solver and the replay. Build it with :func:`build_structural_model` (seconds) or load it from
the on-disk cache with :func:`tunnel_sim.structure.cache.load_structural_model`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from skfem import MeshTri

from tunnel_sim.config import ConfigError, SimConfig
from tunnel_sim.structure.geometry import Planform, planform_from_config
from tunnel_sim.structure.mesh import build_plate_mesh, clamp_facets
from tunnel_sim.structure.modes import (
    ModeShapes,
    assemble_plate_matrices,
    edge_dofs,
    evaluate_mode_shapes,
    fix_mode_signs,
    plate_basis,
    solve_plate_modes,
    uniform_load_vector,
    vertex_values,
)
from tunnel_sim.structure.vonkarman import (
    build_membrane_problem,
    condensed_quartic_tensor,
    inplane_fixed_dofs,
    membrane_stiffness_voigt,
)

__all__ = [
    "StructuralModel",
    "build_structural_model",
    "check_model_arrays",
    "INPLANE_BCS",
    "INPLANE_ELEMENT_ORDER",
    "ProgressCallback",
    "clamp_end_vertices",
]

INPLANE_BCS = ("zero", "full")

# Order of the in-plane Lagrange element of the membrane condensation. The membrane strain of quintic
# Argyris modes is of degree 8 per element; P2 in-plane fields overestimate the quartic coefficients by
# ~8 % on the default mesh, P3 is within ~0.1 % of P4 (measured), so P3.
INPLANE_ELEMENT_ORDER = 3

ProgressCallback = Callable[[str, float], None]


@dataclass
class StructuralModel:
    """Modal model of the plate (mass-normalised modes, ``int m_p phi_r phi_s dA = delta_rs``).

    Attributes
    ----------
    planform : Planform
    element : str
        Plate element the modes were computed with (``"argyris"`` or ``"morley"``).
    omega_rad_s : ndarray, shape (n,)
        Linear natural circular frequencies, rad/s.
    phi_dofs : ndarray, shape (ndof, n)
        Finite-element DOF vectors of the modes.
    quartic_tensors : dict str -> ndarray (n, n, n, n)
        Fully symmetric G of ``V = 1/4 G:qqqq`` for each in-plane root condition, J / (m sqrt(kg))^4.
    uniform_pressure_load : ndarray, shape (n,)
        ``int phi_o dA``: generalised force of a unit uniform pressure (positive up); Q_o = p * this,
        units m^2 / sqrt(kg) (Q in N / sqrt(kg) per Pa).
    mesh_points_m : ndarray, shape (v, 2)
    mesh_triangles : ndarray of int, shape (t, 3)
    vertex_w : ndarray, shape (v, n)
        Mode deflections at the mesh vertices, 1/sqrt(kg).
    thickness_m : float
        Plate thickness h, m.
    mass_per_area_kg_m2 : float
        m_p = rho h, kg/m^2.
    mesh_info : dict
        Mesh description (divisions, refinement levels, element, counts).
    """

    planform: Planform
    element: str
    omega_rad_s: np.ndarray
    phi_dofs: np.ndarray
    quartic_tensors: dict[str, np.ndarray]
    uniform_pressure_load: np.ndarray
    mesh_points_m: np.ndarray
    mesh_triangles: np.ndarray
    vertex_w: np.ndarray
    thickness_m: float
    mass_per_area_kg_m2: float
    mesh_info: dict = field(default_factory=dict)
    _bases: dict = field(default_factory=dict, repr=False, compare=False)
    _flat_tensors: dict = field(default_factory=dict, repr=False, compare=False)

    # ------------------------------------------------------------------ linear part
    @property
    def n_modes(self) -> int:
        """Number of out-of-plane modes n."""
        return int(self.omega_rad_s.shape[0])

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Linear natural frequencies, Hz, shape (n,)."""
        return self.omega_rad_s / (2.0 * np.pi)

    def fe_basis(self, intorder: int | None = None):
        """The scikit-fem plate basis of the modes on the model's mesh (cached per quadrature order).

        Parameters
        ----------
        intorder : int, optional
            Quadrature order; the default integrates the mass matrix exactly. Point evaluation needs no
            quadrature and uses order 1 (cheap to build after a cached load).
        """
        if intorder not in self._bases:
            mesh = MeshTri(self.mesh_points_m.T.copy(), self.mesh_triangles.T.copy())
            self._bases[intorder] = plate_basis(mesh, self.element, intorder=intorder)
        return self._bases[intorder]

    def snap_points(self, points_m: np.ndarray, tolerance_m: float | None = None) -> np.ndarray:
        """Points moved onto the plate if outside by at most ``tolerance_m``, shape (p, 2), m.

        Raises
        ------
        ValueError
            If a point lies farther than the tolerance (default 1e-5 of the larger plate dimension) outside.
        """
        pts = np.asarray(points_m, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ValueError(f"points_m must have shape (p, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points_m contains non-finite values")
        tol = 1e-5 * self.planform.length_scale_m if tolerance_m is None else tolerance_m
        dist = self.planform.signed_distance_m(pts) if pts.shape[0] else np.zeros(0)
        if np.any(dist > tol):
            i = int(np.argmax(dist))
            raise ValueError(
                f"point {tuple(pts[i])} m lies {dist[i]:.3g} m outside the plate (tolerance {tol:.3g} m)"
            )
        return self.planform.project_inside(pts) if pts.shape[0] else pts

    def evaluate(self, points_m: np.ndarray) -> ModeShapes:
        """Mode shapes, slopes and curvatures at points of the plate (boundary included).

        Parameters
        ----------
        points_m : ndarray, shape (p, 2)
            (x, y) in m; points outside by less than a small tolerance are snapped onto the edge.

        Returns
        -------
        ModeShapes
            ``w, dw_dx, dw_dy, d2w_dx2, d2w_dy2, d2w_dxdy``, each (p, n), per unit modal coordinate.
        """
        pts = self.snap_points(points_m)
        basis = self._bases.get(None) or self.fe_basis(1)
        return evaluate_mode_shapes(basis, self.phi_dofs, pts)

    def point_load(self, x_m: float, y_m: float) -> np.ndarray:
        """Mode values at one point, shape (n,): the generalised force of a unit upward point force, N/N."""
        return self.evaluate(np.array([[x_m, y_m]], dtype=float)).w[0]

    # ------------------------------------------------------------------ nonlinear part
    def _tensor(self, inplane_bc: str) -> np.ndarray:
        try:
            return self.quartic_tensors[inplane_bc]
        except KeyError:
            raise ValueError(f"inplane_bc {inplane_bc!r} is not one of {', '.join(INPLANE_BCS)}") from None

    def _flat(self, inplane_bc: str) -> np.ndarray:
        flat = self._flat_tensors.get(inplane_bc)
        if flat is None:
            g = self._tensor(inplane_bc)
            n = g.shape[0]
            flat = np.ascontiguousarray(g.reshape(n * n, n * n))
            self._flat_tensors[inplane_bc] = flat
        return flat

    def nonlinear_force(self, q: np.ndarray, inplane_bc: str) -> np.ndarray:
        """Cubic von Karman restoring force ``f_nl(q) = G:qqq``, shape (n,).

        Parameters
        ----------
        q : ndarray, shape (n,)
            Modal coordinates, m sqrt(kg).
        inplane_bc : {"zero", "full"}
        """
        q = np.asarray(q, dtype=float)
        n = q.shape[0]
        return (self._flat(inplane_bc) @ (q[:, None] * q).ravel()).reshape(n, n) @ q

    def nonlinear_tangent(self, q: np.ndarray, inplane_bc: str) -> np.ndarray:
        """Jacobian ``d f_nl / dq = 3 G:qq``, shape (n, n), symmetric."""
        q = np.asarray(q, dtype=float)
        n = q.shape[0]
        return 3.0 * (self._flat(inplane_bc) @ (q[:, None] * q).ravel()).reshape(n, n)

    def nonlinear_energy(self, q: np.ndarray, inplane_bc: str) -> float:
        """Membrane (quartic) energy ``V(q) = 1/4 G:qqqq``, J."""
        from tunnel_sim.structure.vonkarman import quartic_energy

        return quartic_energy(self._tensor(inplane_bc), np.asarray(q, dtype=float))

    # ------------------------------------------------------------------ serialisation
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays that fully determine the model (for the cache), name -> ndarray."""
        pf = self.planform
        return {
            "planform": np.array(
                [pf.root_chord_m, pf.tip_chord_m, pf.semi_span_m, pf.x_le_tip_m, pf.clamp_x_m[0], pf.clamp_x_m[1]]
            ),
            "element": np.array(self.element),
            "omega_rad_s": self.omega_rad_s,
            "phi_dofs": self.phi_dofs,
            "quartic_zero": self.quartic_tensors["zero"],
            "quartic_full": self.quartic_tensors["full"],
            "uniform_pressure_load": self.uniform_pressure_load,
            "mesh_points_m": self.mesh_points_m,
            "mesh_triangles": self.mesh_triangles,
            "vertex_w": self.vertex_w,
            "plate": np.array([self.thickness_m, self.mass_per_area_kg_m2]),
            "mesh_info_keys": np.array(list(self.mesh_info.keys())),
            "mesh_info_values": np.array([str(v) for v in self.mesh_info.values()]),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> "StructuralModel":
        """Inverse of :meth:`to_arrays`, with the arrays checked first (:func:`check_model_arrays`).

        Raises
        ------
        ValueError
            If an array is missing, of the wrong kind or shape, not finite or inconsistent (the message names it).
        """
        check_model_arrays(arrays)
        p = arrays["planform"]
        planform = Planform(float(p[0]), float(p[1]), float(p[2]), float(p[3]), (float(p[4]), float(p[5])))
        info = {}
        for k, v in zip(arrays["mesh_info_keys"].tolist(), arrays["mesh_info_values"].tolist()):
            info[k] = int(v) if v.lstrip("-").isdigit() else v
        return cls(
            planform=planform,
            element=str(arrays["element"]),
            omega_rad_s=np.array(arrays["omega_rad_s"], dtype=float),
            phi_dofs=np.array(arrays["phi_dofs"], dtype=float),
            quartic_tensors={"zero": np.array(arrays["quartic_zero"]), "full": np.array(arrays["quartic_full"])},
            uniform_pressure_load=np.array(arrays["uniform_pressure_load"], dtype=float),
            mesh_points_m=np.array(arrays["mesh_points_m"], dtype=float),
            mesh_triangles=np.array(arrays["mesh_triangles"], dtype=np.int64),
            vertex_w=np.array(arrays["vertex_w"], dtype=float),
            thickness_m=float(arrays["plate"][0]),
            mass_per_area_kg_m2=float(arrays["plate"][1]),
            mesh_info=info,
        )


def check_model_arrays(arrays: dict[str, np.ndarray]) -> None:
    """Check the arrays of :meth:`StructuralModel.to_arrays` before a model is made of them.

    A cache file with a valid checksum may still hold arrays of another shape or kind (another version, a
    crafted file): each array must be numeric of the expected kind, finite, and its shape consistent with
    the number of modes ``n`` (``omega_rad_s``), the DOF count (``phi_dofs``) and the mesh's vertex count;
    the triangles must index existing vertices; frequencies, thickness and mass must be positive.

    Raises
    ------
    ValueError
        Naming the first array that fails.
    """
    names = ("planform", "element", "omega_rad_s", "phi_dofs", "quartic_zero", "quartic_full", "uniform_pressure_load",
             "mesh_points_m", "mesh_triangles", "vertex_w", "plate", "mesh_info_keys", "mesh_info_values")
    missing = [n for n in names if n not in arrays]
    if missing:
        raise ValueError(f"missing arrays {', '.join(missing)}")
    a = {n: np.asarray(arrays[n]) for n in names}

    def fail(name: str, expected: str) -> ValueError:
        return ValueError(f"array {name} is {a[name].dtype} {a[name].shape}, expected {expected}")

    omega = a["omega_rad_s"]
    if omega.ndim != 1 or omega.shape[0] < 1 or omega.dtype.kind != "f":
        raise fail("omega_rad_s", "float (n,) with n >= 1")
    n = omega.shape[0]
    pts = a["mesh_points_m"]
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 3 or pts.dtype.kind != "f":
        raise fail("mesh_points_m", "float (v, 2) with v >= 3")
    v = pts.shape[0]
    phi = a["phi_dofs"]
    expected = {"planform": (6,), "quartic_zero": (n, n, n, n), "quartic_full": (n, n, n, n),
                "uniform_pressure_load": (n,), "vertex_w": (v, n), "plate": (2,)}
    if phi.ndim != 2 or phi.shape[1] != n or phi.shape[0] < n:
        raise fail("phi_dofs", f"float (ndof, {n}) with ndof >= {n}")
    for name, shape in expected.items():
        if a[name].shape != shape or a[name].dtype.kind != "f":
            raise fail(name, f"float {shape}")
    for name in ("omega_rad_s", "phi_dofs", "mesh_points_m", *expected):
        if a[name].dtype.kind != "f" or not np.all(np.isfinite(a[name])):
            raise ValueError(f"array {name} has non-finite or non-float values")
    if not np.all(omega > 0.0) or not np.all(a["plate"] > 0.0):
        raise ValueError("array omega_rad_s or plate has non-positive values (frequencies, thickness, mass)")
    tri = a["mesh_triangles"]
    if tri.ndim != 2 or tri.shape[1] != 3 or tri.shape[0] < 1 or tri.dtype.kind not in "iu":
        raise fail("mesh_triangles", "integer (t, 3) with t >= 1")
    if tri.min() < 0 or tri.max() >= v:
        raise ValueError(f"array mesh_triangles indexes vertices outside [0, {v})")
    if a["element"].shape != () or str(a["element"]) not in ("argyris", "morley"):
        raise ValueError(f"array element is {str(a['element'])[:40]!r}, expected 'argyris' or 'morley'")
    keys, values = a["mesh_info_keys"], a["mesh_info_values"]
    if keys.ndim != 1 or keys.shape != values.shape or keys.dtype.kind != "U" or values.dtype.kind != "U":
        raise ValueError("arrays mesh_info_keys and mesh_info_values must be two string lists of one length")


def clamp_end_vertices(mesh: MeshTri, planform: Planform) -> tuple[int, int]:
    """The indices of the two mesh vertices at the ends of the clamped root, in ``planform.clamp_x_m`` order."""
    ends = []
    for xe in planform.clamp_x_m:
        d = np.hypot(mesh.p[0] - xe, mesh.p[1])
        i = int(np.argmin(d))
        if d[i] > 1e-9 * planform.length_scale_m:
            raise RuntimeError(f"no mesh vertex at the clamp end x = {xe} m")
        ends.append(i)
    return ends[0], ends[1]


def build_structural_model(cfg: SimConfig, progress: ProgressCallback | None = None) -> StructuralModel:
    """Build the modal model from the configuration (planform, material, mesh, n_modes).

    Parameters
    ----------
    cfg : SimConfig
    progress : callable(stage: str, fraction: float), optional
        Called as the build advances (fraction in [0, 1]).

    Returns
    -------
    StructuralModel
    """
    report = progress or (lambda stage, fraction: None)
    planform = planform_from_config(cfg.planform)
    mat = cfg.material
    element = cfg.mesh.element
    levels = int(getattr(cfg.mesh, "clamp_refinement_levels", 4))
    report("mesh", 0.0)
    try:
        mesh = build_plate_mesh(planform, cfg.mesh.divisions, levels)
    except ValueError as exc:  # too few divisions to put nodes at both clamp ends
        raise ConfigError("mesh.divisions", str(exc)) from None
    basis = plate_basis(mesh, element)
    report("bending matrices", 0.1)
    k_w, m_w = assemble_plate_matrices(basis, mat.flexural_rigidity_nm, mat.poisson_ratio, mat.mass_per_area_kg_m2)
    facets = clamp_facets(mesh, planform)
    fixed = edge_dofs(basis, element, facets, "clamped", "x")
    report("eigenmodes", 0.3)
    omega, phi = solve_plate_modes(k_w, m_w, fixed, cfg.structure.n_modes)
    phi = fix_mode_signs(phi, basis.nodal_dofs[0])
    report("membrane condensation", 0.5)
    problem = build_membrane_problem(
        mesh,
        basis,
        phi,
        membrane_stiffness_voigt(mat.youngs_modulus_pa, mat.poisson_ratio, mat.thickness_m),
        inplane_order=INPLANE_ELEMENT_ORDER,
    )
    ends = clamp_end_vertices(mesh, planform)
    tensors = {}
    for i, bc in enumerate(INPLANE_BCS):
        tensors[bc] = condensed_quartic_tensor(problem, inplane_fixed_dofs(problem, facets, ends, bc))
        report(f"membrane condensation ({bc})", 0.7 + 0.15 * i)
    load = uniform_load_vector(basis) @ phi
    model = StructuralModel(
        planform=planform,
        element=element,
        omega_rad_s=omega,
        phi_dofs=phi,
        quartic_tensors=tensors,
        uniform_pressure_load=load,
        mesh_points_m=mesh.p.T.copy(),
        mesh_triangles=mesh.t.T.astype(np.int64).copy(),
        vertex_w=vertex_values(basis, phi),
        thickness_m=mat.thickness_m,
        mass_per_area_kg_m2=mat.mass_per_area_kg_m2,
        mesh_info={
            "element": element,
            "divisions": cfg.mesh.divisions,
            "clamp_refinement_levels": levels,
            "n_vertices": int(mesh.p.shape[1]),
            "n_triangles": int(mesh.t.shape[1]),
            "n_dofs": int(basis.N),
            "n_inplane_dofs": int(problem.basis.N),
            "inplane_element": f"P{INPLANE_ELEMENT_ORDER}",
        },
    )
    model._bases[None] = basis
    report("done", 1.0)
    return model
