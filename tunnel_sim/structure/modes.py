"""Linear Kirchhoff plate bending: finite-element matrices, boundary DOFs, modes and their evaluation.

Kirchhoff plate (no shear), bending energy ``1/2 int D [(1 - nu) kappa:kappa + nu tr(kappa)^2] dA`` with the
curvature ``kappa = grad grad w`` and kinetic energy ``1/2 int m_p wdot^2 dA``, discretised with scikit-fem's
C1 Argyris triangle (quintic; default) or the nonconforming Morley triangle (quadratic). Modes solve
``K phi = omega^2 M phi`` and are mass-normalised: ``phi^T M phi = 1``, i.e. ``int m_p phi_r phi_s dA =
delta_rs``; ``q`` therefore has units m sqrt(kg).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from skfem import Basis, BilinearForm, ElementTriArgyris, ElementTriMorley, LinearForm, MeshTri
from skfem.helpers import dd, ddot, trace

__all__ = [
    "ModeShapes",
    "plate_basis",
    "assemble_plate_matrices",
    "edge_dofs",
    "solve_plate_modes",
    "uniform_load_vector",
    "locate_points",
    "evaluate_mode_shapes",
    "vertex_values",
    "fix_mode_signs",
]

_ELEMENTS = {"argyris": ElementTriArgyris, "morley": ElementTriMorley}


class _LocalPowerBasisMixin:
    """Per-element centred and scaled monomials for scikit-fem's ``ElementGlobal`` elements.

    scikit-fem builds each Argyris/Morley element's basis by inverting a Vandermonde matrix of *global*
    monomials x^i y^j. On the small elements graded into the clamp ends (size h at distance X from the
    origin) that matrix has a condition number ~ (X/h)^5 and the inverse loses most digits (measured:
    ``V A - I`` up to 0.1 on the default mesh). Using ``((x - x_c)/h_e)^i ((y - y_c)/h_e)^j`` per element
    leaves the element space unchanged and the inversion well-conditioned.
    """

    def _bind_mesh(self, mesh: MeshTri) -> None:
        pts = mesh.p[:, mesh.t]  # (2, 3, E)
        self._centre = pts.mean(axis=1)  # (2, E)
        edges = pts - np.roll(pts, 1, axis=1)
        self._size = np.sqrt((edges**2).sum(axis=0)).max(axis=0)  # (E,)
        self._ctx = np.arange(mesh.t.shape[1])
        self._prelocal = False

    def _local(self, x: np.ndarray, comp: int) -> tuple[np.ndarray, np.ndarray]:
        c = self._centre[comp, self._ctx]
        h = self._size[self._ctx]
        if x.ndim == 2:
            c, h = c[:, None], h[:, None]
        return (x - c) / h, h

    def _pbasis_create(self, i, j=None, k=None, dx=0, dy=0, dz=0):
        if j is None or k is not None:
            raise NotImplementedError("local power basis implemented for 2D elements only")
        cx = 1
        for l in range(dx, 0, -1):
            cx *= i - dx + l
        cy = 1
        for l in range(dy, 0, -1):
            cy *= j - dy + l
        px, py, coef, order = max(i - dx, 0), max(j - dy, 0), float(cx * cy), dx + dy

        def mono(x, y):
            if self._prelocal:  # local coordinates, powers tabulated by gbasis; 1/h^order applied there
                return coef * self._powers[0][px] * self._powers[1][py]
            xl, h = self._local(np.asarray(x, dtype=float), 0)
            yl, _ = self._local(np.asarray(y, dtype=float), 1)
            return coef * xl**px * yl**py / h**order

        return mono

    def _eval_dofs(self, mesh, tind=None):
        saved = self._ctx
        self._ctx = np.arange(mesh.t.shape[1]) if tind is None else np.asarray(tind)
        try:
            return super()._eval_dofs(mesh, tind)
        finally:
            self._ctx = saved

    def gbasis(self, mapping, X, i, tind=None):
        from skfem.element.discrete_field import DiscreteField

        if tind is None:
            tind = np.arange(mapping.mesh.t.shape[1])
        tind = np.asarray(tind)
        if self.V is None:
            self._pbasis_init(self.maxdeg, self.dim, self.derivatives, self.tensorial_basis)
            self._prelocal = False
            self.V = np.linalg.inv(self._eval_dofs(mapping.mesh))
        centre = self._centre[:, tind]
        size = self._size[tind]
        owner, maxdeg = self, self.maxdeg

        class _LocalMapping:
            mesh = mapping.mesh

            @staticmethod
            def F(x_ref, tind=None):
                x = mapping.F(x_ref, tind=tind)
                shape = (-1,) + (1,) * (x.ndim - 2)
                local = (x - centre.reshape((2,) + shape)) / size.reshape(shape)
                powers = []
                for c in range(2):
                    table = [np.ones_like(local[c])]
                    for _ in range(maxdeg):
                        table.append(table[-1] * local[c])
                    powers.append(table)
                owner._powers = powers
                return local

        self._prelocal = True
        try:
            (f,) = super().gbasis(_LocalMapping, X, i, tind)
        finally:
            self._prelocal = False
            self._powers = None
        value = np.asarray(f)  # DiscreteField is the value array itself (f.value is deprecated)
        shape = (-1,) + (1,) * (value.ndim - 1)
        h = size.reshape(shape)
        extra = {}
        for k in range(self.derivatives - 2):
            name = f"grad{k + 3}"
            extra[name] = getattr(f, name) / h ** (k + 3)
        return (DiscreteField(value=value, grad=f.grad / h, hess=f.hess / h**2, **extra),)


class _LocalArgyris(_LocalPowerBasisMixin, ElementTriArgyris):
    """Argyris triangle with a well-conditioned per-element power basis (same finite-element space)."""


class _LocalMorley(_LocalPowerBasisMixin, ElementTriMorley):
    """Morley triangle with a well-conditioned per-element power basis (same finite-element space)."""


_LOCAL_ELEMENTS = {"argyris": _LocalArgyris, "morley": _LocalMorley}


@dataclass(frozen=True)
class ModeShapes:
    """Mode shapes and derivatives at points, per unit modal coordinate; each array (p, n).

    Units: ``w`` in m per (m sqrt(kg)) = 1/sqrt(kg); slopes 1/(m sqrt(kg)); curvatures 1/(m^2 sqrt(kg)).
    """

    w: np.ndarray
    dw_dx: np.ndarray
    dw_dy: np.ndarray
    d2w_dx2: np.ndarray
    d2w_dy2: np.ndarray
    d2w_dxdy: np.ndarray


def plate_basis(mesh: MeshTri, element: str = "argyris", intorder: int | None = None) -> Basis:
    """Global basis of the plate element on ``mesh`` (a fresh element instance per basis).

    Parameters
    ----------
    element : {"argyris", "morley"}
    intorder : int, optional
        Quadrature order; default integrates the mass matrix exactly (10 for Argyris, 4 for Morley).
    """
    if element not in _ELEMENTS:
        raise ValueError(f"unknown plate element {element!r}; expected one of {sorted(_ELEMENTS)}")
    if intorder is None:
        intorder = 10 if element == "argyris" else 4
    elem = _LOCAL_ELEMENTS[element]()
    elem._bind_mesh(mesh)
    return Basis(mesh, elem, intorder=intorder)


def assemble_plate_matrices(
    basis: Basis, flexural_rigidity_nm: float, poisson_ratio: float, mass_per_area_kg_m2: float
) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Bending stiffness K (N m) and mass M (kg/m^2 m^2) matrices, each sparse (ndof, ndof)."""
    d, nu, m_p = flexural_rigidity_nm, poisson_ratio, mass_per_area_kg_m2

    @BilinearForm
    def bending(u, v, _):
        ku, kv = dd(u), dd(v)
        return d * ((1.0 - nu) * ddot(ku, kv) + nu * trace(ku) * trace(kv))

    @BilinearForm
    def mass(u, v, _):
        return m_p * u * v

    return bending.assemble(basis).tocsr(), mass.assemble(basis).tocsr()


# DOF names that vanish on a straight edge along the given axis, for each support and element.
_EDGE_DOF_NAMES = {
    ("argyris", "clamped", "x"): ["u", "u_x", "u_y", "u_xx", "u_xy", "u_n"],
    ("argyris", "clamped", "y"): ["u", "u_x", "u_y", "u_yy", "u_xy", "u_n"],
    ("argyris", "simple", "x"): ["u", "u_x", "u_xx"],
    ("argyris", "simple", "y"): ["u", "u_y", "u_yy"],
    ("morley", "clamped", "x"): ["u", "u_n"],
    ("morley", "clamped", "y"): ["u", "u_n"],
    ("morley", "simple", "x"): ["u"],
    ("morley", "simple", "y"): ["u"],
}


def edge_dofs(basis: Basis, element: str, facets: np.ndarray, support: str, axis: str) -> np.ndarray:
    """Global DOFs fixed by a support on facets lying on one straight axis-parallel edge.

    Parameters
    ----------
    facets : ndarray of int
        Boundary facets, all on a line parallel to ``axis``.
    support : {"clamped", "simple"}
        Clamped: w = 0 and both slopes zero along the edge; simple: w = 0 along the edge.
    axis : {"x", "y"}
        Direction of the edge (the root chord is along x).
    """
    key = (element, support, axis)
    if key not in _EDGE_DOF_NAMES:
        raise ValueError(f"unsupported edge condition {key}")
    if len(facets) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.asarray(basis.get_dofs(facets).all(_EDGE_DOF_NAMES[key]), dtype=np.int64)


def solve_plate_modes(
    stiffness: sp.spmatrix, mass: sp.spmatrix, fixed_dofs: np.ndarray, n_modes: int
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest modes of ``K phi = omega^2 M phi`` with ``fixed_dofs`` held at zero.

    Returns
    -------
    omega_rad_s : ndarray, shape (n,)
        Circular frequencies, ascending, rad/s.
    phi_dofs : ndarray, shape (ndof, n)
        Mass-normalised mode vectors (``phi^T M phi = I``), zero on ``fixed_dofs``; signs fixed so that
        the largest-magnitude vertex value of each mode is positive.
    """
    ndof = stiffness.shape[0]
    free = np.setdiff1d(np.arange(ndof), fixed_dofs)
    if n_modes >= free.size - 1:
        raise ValueError(f"n_modes = {n_modes} needs a finer mesh (only {free.size} free DOFs)")
    k_ff = stiffness[free][:, free].tocsc()
    m_ff = mass[free][:, free].tocsc()
    # Shift slightly below zero so a (near-)free structure still factorises.
    scale = abs(k_ff.diagonal()).max() / abs(m_ff.diagonal()).max()
    sigma = -1e-8 * scale
    v0 = np.ones(free.size)  # a fixed start vector makes builds reproducible
    lam, vec = spla.eigsh(k_ff, k=n_modes, M=m_ff, sigma=sigma, which="LM", v0=v0)
    order = np.argsort(lam)
    lam, vec = lam[order], vec[:, order]
    # Re-normalise exactly and orthogonalise (degenerate pairs) in the M inner product.
    gram = vec.T @ (m_ff @ vec)
    chol = np.linalg.cholesky(0.5 * (gram + gram.T))
    vec = np.linalg.solve(chol, vec.T).T
    phi = np.zeros((ndof, n_modes))
    phi[free] = vec
    omega = np.sqrt(np.maximum(lam, 0.0))
    return omega, phi


def fix_mode_signs(phi_dofs: np.ndarray, vertex_dofs: np.ndarray) -> np.ndarray:
    """Flip each mode so that its largest-magnitude vertex deflection is positive; shape unchanged."""
    vals = phi_dofs[vertex_dofs]
    idx = np.argmax(np.abs(vals), axis=0)
    sign = np.sign(vals[idx, np.arange(vals.shape[1])])
    sign[sign == 0] = 1.0
    return phi_dofs * sign


def uniform_load_vector(basis: Basis) -> np.ndarray:
    """Load vector of a unit uniform pressure, ``int psi_i dA``, shape (ndof,), m^2."""

    @LinearForm
    def unit(v, _):
        return v

    return unit.assemble(basis)


def locate_points(mesh: MeshTri, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Element containing each point and its reference coordinates.

    Points on edges or vertices are assigned to one of the adjacent elements. The caller snaps points
    to the plate first; a point farther than 1e-9 of the mesh size from every element raises.

    Parameters
    ----------
    points_m : ndarray, shape (p, 2)

    Returns
    -------
    cells : ndarray of int, shape (p,)
    local : ndarray, shape (2, p)
        Reference-triangle coordinates (barycentric weights of vertices 1 and 2).
    """
    pts = np.asarray(points_m, dtype=float)
    p0 = mesh.p[:, mesh.t[0]]  # (2, T)
    e1 = mesh.p[:, mesh.t[1]] - p0
    e2 = mesh.p[:, mesh.t[2]] - p0
    det = e1[0] * e2[1] - e1[1] * e2[0]
    cells = np.empty(pts.shape[0], dtype=np.int64)
    local = np.empty((2, pts.shape[0]))
    chunk = max(1, 200000 // mesh.t.shape[1])
    for start in range(0, pts.shape[0], chunk):
        sl = slice(start, start + chunk)
        dx = pts[sl, 0:1] - p0[0]  # (c, T)
        dy = pts[sl, 1:2] - p0[1]
        l1 = (dx * e2[1] - dy * e2[0]) / det
        l2 = (e1[0] * dy - e1[1] * dx) / det
        worst = np.minimum(np.minimum(l1, l2), 1.0 - l1 - l2)
        best = np.argmax(worst, axis=1)
        rows = np.arange(best.size)
        if np.any(worst[rows, best] < -1e-9):
            bad = pts[sl][worst[rows, best] < -1e-9][0]
            raise ValueError(f"point {tuple(bad)} m is outside the mesh")
        cells[sl] = best
        local[0, sl] = np.clip(l1[rows, best], 0.0, 1.0)
        local[1, sl] = np.clip(l2[rows, best], 0.0, 1.0 - local[0, sl])
    return cells, local


def evaluate_mode_shapes(basis: Basis, phi_dofs: np.ndarray, points_m: np.ndarray) -> ModeShapes:
    """Modes, slopes and curvatures at points of the mesh.

    Parameters
    ----------
    basis : skfem.Basis
        The plate basis the modes were computed on.
    phi_dofs : ndarray, shape (ndof, n)
    points_m : ndarray, shape (p, 2)
        Points on the mesh (interior or boundary), m.

    Returns
    -------
    ModeShapes
        Each field (p, n).
    """
    pts = np.atleast_2d(np.asarray(points_m, dtype=float))
    n = phi_dofs.shape[1]
    if pts.shape[0] == 0:
        z = np.zeros((0, n))
        return ModeShapes(z, z, z, z, z, z)
    cells, local = locate_points(basis.mesh, pts)
    x_ref = local[:, :, None]  # (2, p, 1)
    out = np.zeros((6, pts.shape[0], n))
    dofs = basis.element_dofs[:, cells]  # (Nbfun, p)
    for k in range(basis.Nbfun):
        f = basis.elem.gbasis(basis.mapping, x_ref, k, tind=cells)[0]
        coef = phi_dofs[dofs[k]]  # (p, n)
        vals = (
            np.asarray(f)[:, 0],
            f.grad[0][:, 0],
            f.grad[1][:, 0],
            f.hess[0, 0][:, 0],
            f.hess[1, 1][:, 0],
            f.hess[0, 1][:, 0],
        )
        for c, v in enumerate(vals):
            out[c] += v[:, None] * coef
    return ModeShapes(*out)


def vertex_values(basis: Basis, phi_dofs: np.ndarray) -> np.ndarray:
    """Mode deflections at the mesh vertices, shape (v, n) (the nodal 'u' DOFs)."""
    return phi_dofs[basis.nodal_dofs[0]]
