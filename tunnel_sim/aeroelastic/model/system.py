"""The coupled discrete-time aeroelastic system (Eqs. 15 and 17 of the paper).

The aerodynamics is any discrete-time linear system in the common form of :class:`tunnel_sim.aero.StateSpace`

.. math::

    s^{t+1} = A_d s^t + B_1 w^{t+1} + B_0 w^t, \\qquad
    \\bar F^{t+1/2} = C_1 s^{t+1} + C_0 s^t + D_1 w^{t+1} + D_0 w^t,

with ``w`` the induced normal velocity over U at the collocation points and ``F_bar`` the panel normal
forces over ``rho U^2 d^2`` at mid-step (Eq. 13 is a mid-step form). Eliminating ``s^{t+1}`` gives the
output form used here, ``F = c s^t + d_1 w^{t+1} + d_0 w^t`` with ``c = C_1 A_d + C_0``,
``d_1 = C_1 B_1 + D_1``, ``d_0 = C_1 B_0 + D_0``. The full vortex lattice
(``s = Gamma / (U d)``, 645 states) and the eigenmode ROM (Ra states) both take this form, and with the
time step tied to the lattice (``U dt = d``) its matrices do not depend on the speed.

The structure is put in the same discrete time by the trapezoidal rule on ``[q, qdot]`` with the load
taken at mid-step, which closes the system into ``M1 x^{t+1} + M0 x^t = f`` (Eq. 15). The modal
equations (mass-normalised modes) are

.. math::

    \\ddot q + 2 \\zeta \\omega \\dot q + \\omega^2 q + f_{nl}(q) = \\rho U^2 d^2 \\Phi_L^T \\bar F,

with ``f_nl(q) = G : q q q`` the cubic von Karman restoring force, and the flow tangency (Eq. 14)
``w = dPhi/dx q + Phi qdot / U + w_ext``, ``w_ext = -alpha0 - w_gust / U``.

Eliminating ``qdot^{t+1} = (2/dt)(q^{t+1} - q^t) - qdot^t`` leaves one (nonlinear, for marching) system of
``n_modes`` equations per step in ``q^{t+1}``:

.. math::

    J q^{t+1} + \\tfrac12 f_{nl}(q^{t+1}) = M_q q^t + M_v \\dot q^t + \\rho U^2 d^2 (C_Q s^t + D_Q w_{ext})
    - \\tfrac12 f_{nl}(q^t),

with ``C_Q = Phi_L^T c`` and ``Phi_L^T d_1``, ``Phi_L^T d_0`` for the external inputs at t+1 and t. The linear part of this module (matrices, transition
matrix, steady aerodynamic stiffness) is here; time marching is in :mod:`tunnel_sim.aeroelastic.marchers.marching`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from tunnel_sim.aero.state_space import StateSpace
from tunnel_sim.aero.transfer import ModalTransfer
from tunnel_sim.aeroelastic.model.march_arguments import MarchMatrices, PackedCubic, SplitPropagator, pack_cubic
from tunnel_sim.arrays import Array

__all__ = ["ModalStructure", "AeroelasticModel", "AeroelasticSystem"]


@dataclass(frozen=True)
class ModalStructure:
    """Modal structure with mass-normalised modes.

    Attributes
    ----------
    omega_rad_s : ndarray, shape (n,)
        Natural circular frequencies, rad/s.
    damping_ratio : ndarray, shape (n,)
        Modal damping ratios zeta.
    cubic : ndarray, shape (n, n, n, n) or None
        Fully symmetric tensor G of the cubic restoring force ``f_o = G_orst q_r q_s q_t`` for the chosen
        in-plane condition (tangent ``3 G_orst q_s q_t``); None for a linear structure.
    """

    omega_rad_s: Array
    damping_ratio: Array
    cubic: Array | None = None

    @property
    def n_modes(self) -> int:
        return self.omega_rad_s.shape[0]

    def nonlinear_force(self, q: Array) -> Array:
        """Cubic restoring force ``G : q q q``, shape (n,)."""
        if self.cubic is None:
            return np.zeros_like(q)
        return np.einsum("orst,r,s,t->o", self.cubic, q, q, q, optimize=True)

    def nonlinear_tangent(self, q: Array) -> Array:
        """Jacobian of the cubic force, ``3 G : q q``, shape (n, n)."""
        if self.cubic is None:
            return np.zeros((q.shape[0], q.shape[0]))
        return 3.0 * np.einsum("orst,s,t->or", self.cubic, q, q, optimize=True)


@dataclass(frozen=True)
class AeroelasticModel:
    """Structure + aerodynamics + transfer: everything that does not depend on the speed.

    Use :meth:`at_speed` for the discrete system at a given speed.

    Attributes
    ----------
    structure : ModalStructure
    aero : tunnel_sim.aero.StateSpace
        Nondimensional discrete aerodynamics (full lattice or ROM), speed independent.
    transfer : tunnel_sim.aero.ModalTransfer
        Modes at the collocation and load points.
    grid_step_m : float
        Lattice step d, m (the time step is d / U).
    air_density_kg_m3 : float
    steady_panel_gain : ndarray, shape (np, np), optional
        Steady panel forces per unit steady w (wake settled). Computed from the state space when absent;
        pass the lattice's exact ``steady_load_matrix`` when the relaxation factor is 1 (then the state
        space has a neutral Kelvin root and ``I - A_d`` is singular).
    aero_name : str
        ``"full"`` or ``"rom"``, for reports.
    aero_options : tunnel_sim.aeroelastic.options.aero_options.AeroOptions, optional
        Switchable aerodynamic options (vortex lift, deformed static lattice); None for the paper's linear
        model (default).
    """

    structure: ModalStructure
    aero: StateSpace
    transfer: ModalTransfer
    grid_step_m: float
    air_density_kg_m3: float
    steady_panel_gain: Array | None = None
    aero_name: str = "full"
    aero_options: object | None = None

    @property
    def n_modes(self) -> int:
        return self.structure.n_modes

    @property
    def n_aero_states(self) -> int:
        return self.aero.n_states

    @cached_property
    def output_matrices(self) -> tuple[Array, Array, Array]:
        """``(c, d1, d0)`` of the output form ``F = c s^t + d1 w^{t+1} + d0 w^t``."""
        a = self.aero
        return a.C1 @ a.Ad + a.C0, a.C1 @ a.B1 + a.D1, a.C1 @ a.B0 + a.D0

    @cached_property
    def has_previous_input(self) -> bool:
        """True if the aerodynamics depends on w^t as well as w^{t+1} (e.g. a ROM with static correction)."""
        _, _, d0 = self.output_matrices
        return bool(np.any(self.aero.B0) or np.any(d0))

    @cached_property
    def steady_load_per_w(self) -> Array:
        """Steady generalised force over ``rho U^2 d^2`` per unit w, ``Phi_L^T G_steady``, shape (n, np)."""
        gain = self.steady_panel_gain
        if gain is None:
            a = self.aero
            s_per_w = np.linalg.solve(np.eye(a.n_states) - a.Ad, a.B1 + a.B0)
            gain = (a.C1 + a.C0) @ s_per_w + a.D1 + a.D0
        return self.transfer.w_load.T @ gain

    def steady_aero_state(self, w: Array) -> Array:
        """Settled aerodynamic state for a constant input w (np,), shape (ns,)."""
        a = self.aero
        return np.linalg.solve(np.eye(a.n_states) - a.Ad, (a.B1 + a.B0) @ w)

    def with_structure(self, structure: ModalStructure) -> "AeroelasticModel":
        """The same aerodynamics with another structure (e.g. another damping or in-plane condition)."""
        return dataclasses.replace(self, structure=structure)

    def at_speed(self, speed_mps: float) -> "AeroelasticSystem":
        """The discrete-time system at speed U (time step d / U)."""
        return AeroelasticSystem(self, float(speed_mps))

    @cached_property
    def aero_input_rows(self) -> tuple[NDArray[np.int64], Array, Array]:
        """The aerodynamic states the input drives, for the marcher: rows with a non-zero entry in B1 or B0
        (the lattice's wake rows have none: 120 of 645), and those rows of B1 and B0, each (r, np)."""
        b1, b0 = np.asarray(self.aero.B1, dtype=np.float64), np.asarray(self.aero.B0, dtype=np.float64)
        rows = np.flatnonzero(np.any(b1 != 0.0, axis=1) | np.any(b0 != 0.0, axis=1)).astype(np.int64)
        return rows, np.ascontiguousarray(b1[rows]), np.ascontiguousarray(b0[rows])

    @cached_property
    def aero_propagator(self) -> SplitPropagator:
        """``A_d`` split into dense and sparse rows for the marcher (the lattice's wake shift is sparse)."""
        return SplitPropagator.from_matrix(self.aero.Ad)

    @cached_property
    def packed_cubic(self) -> PackedCubic:
        """The cubic tensor packed for the marcher (zeros for a linear structure)."""
        n = self.n_modes
        cubic = self.structure.cubic if self.structure.cubic is not None else np.zeros((n, n, n, n))
        return pack_cubic(np.asarray(cubic, dtype=np.float64))


class AeroelasticSystem:
    """The coupled discrete-time system at one speed (Eq. 15 / 17).

    Parameters
    ----------
    model : AeroelasticModel
    speed_mps : float
        Free-stream speed U, m/s (> 0).

    Attributes
    ----------
    dt_s : float
        Time step d / U, s.
    dynamic_factor : float
        ``rho U^2 d^2``, N: panel force per unit nondimensional F.
    jacobian_linear, mq, mv : ndarray, shape (n, n)
        Linear part of the per-step equation
        ``J q1 + f(q1)/2 = mq q0 + mv v0 + cq s0 + dq1 w1 + dq0 w0 - f(q0)/2`` (w = external input).
    cq : ndarray, shape (n, ns)
    dq1, dq0 : ndarray, shape (n, np)
        Generalised-force input matrices for the external input at t+1 and t.
    b_eq, b_ev, b0_eq, b0_ev : ndarray, shape (ns, n)
        Aerodynamic state update from q1, v1, q0, v0.
    """

    def __init__(self, model: AeroelasticModel, speed_mps: float) -> None:
        if not np.isfinite(speed_mps) or speed_mps <= 0.0:
            raise ValueError(f"speed must be a positive finite number of m/s, got {speed_mps!r}")
        self.model = model
        self.speed_mps = speed_mps
        aero, tr, st = model.aero, model.transfer, model.structure
        d = model.grid_step_m
        self.dt_s = d / speed_mps
        self.dynamic_factor = model.air_density_kg_m3 * speed_mps**2 * d**2  # rho U^2 d^2, N
        n = st.n_modes
        dt, c2 = self.dt_s, 2.0 / self.dt_s
        omega, zeta = st.omega_rad_s, st.damping_ratio
        stiff = np.diag(omega**2)
        damp = np.diag(2.0 * zeta * omega)
        qd = self.dynamic_factor
        c_out, d1, d0 = model.output_matrices
        eq, ev = tr.dw_dx_colloc, tr.w_colloc / speed_mps  # w = eq q + ev v + w_ext
        dq1 = tr.w_load.T @ d1  # (n, np)
        dq0 = tr.w_load.T @ d0
        eye = np.eye(n)
        self.stiffness = stiff
        self.damping = damp
        self.jacobian_linear = (c2 / dt) * eye + 0.5 * stiff + 0.5 * c2 * damp - qd * (dq1 @ eq) - qd * c2 * (dq1 @ ev)
        self.mq = (c2 / dt) * eye - 0.5 * stiff + 0.5 * c2 * damp - qd * c2 * (dq1 @ ev) + qd * (dq0 @ eq)
        self.mv = (2.0 / dt) * eye - qd * (dq1 @ ev) + qd * (dq0 @ ev)
        self.cq = qd * (tr.w_load.T @ c_out)  # (n, ns)
        self.dq1 = qd * dq1
        self.dq0 = qd * dq0
        self.b_eq = aero.B1 @ eq  # (ns, n)
        self.b_ev = aero.B1 @ ev
        self.b0_eq = aero.B0 @ eq
        self.b0_ev = aero.B0 @ ev

    @property
    def n_states(self) -> int:
        """Total states: aerodynamic + 2 n_modes."""
        return self.model.aero.n_states + 2 * self.model.n_modes

    @property
    def packed_cubic(self) -> PackedCubic:
        """The model's cubic tensor packed for the marcher."""
        return self.model.packed_cubic

    @property
    def aero_propagator(self) -> SplitPropagator:
        """The model's aerodynamic propagator, split for the marcher."""
        return self.model.aero_propagator

    @cached_property
    def march_matrices(self) -> MarchMatrices:
        """The constant arrays of this system packed for the compiled marcher (built once)."""
        model = self.model
        rows, b1, b0 = model.aero_input_rows
        c = np.ascontiguousarray
        b_qv = np.hstack([self.b_eq, self.b_ev])
        b0_qv = np.hstack([self.b0_eq, self.b0_ev])
        qv_rows = np.flatnonzero((b_qv != 0.0).any(axis=1) | (b0_qv != 0.0).any(axis=1)).astype(np.int64)
        return MarchMatrices(
            propagator=model.aero_propagator,
            cq=c(self.cq),
            dq1=c(self.dq1),
            dq0=c(self.dq0),
            b_rows=rows,
            b1=b1,
            b0=b0,
            qv_rows=qv_rows,
            b_qv=c(b_qv[qv_rows]),
            b0_qv=c(b0_qv[qv_rows]),
            has_prev=model.has_previous_input,
            jac_lin=c(self.jacobian_linear),
            mqv=c(np.hstack([self.mq, self.mv])),
            cubic=model.packed_cubic,
            dt=self.dt_s,
            input_t=c(np.hstack([b1.T, self.dq1.T] + ([b0.T, self.dq0.T] if model.has_previous_input else []))),
        )

    def w_ext(self, alpha0_rad: float, gust_w_mps: Array | None = None) -> Array:
        """External normal-velocity input over U at the collocation points, shape (np,).

        ``w_ext = -alpha0 - w_gust / U`` (Eq. 14 with the gust; positive alpha0 = nose up).
        """
        n_points = self.model.transfer.w_colloc.shape[0]
        w = np.full(n_points, -float(alpha0_rad))
        if gust_w_mps is not None:
            w = w - np.asarray(gust_w_mps, dtype=float) / self.speed_mps
        return w

    def transition_matrix(self, tangent_stiffness: Array | None = None) -> Array:
        """Transition matrix of the linear(ised) system, ``x^{t+1} = T x^t`` with ``x = [s, q, qdot]``.

        Parameters
        ----------
        tangent_stiffness : ndarray, shape (n, n), optional
            Jacobian of the nonlinear force at the static state (perturbation flutter, Section 2.5);
            None for the linear system about the flat plate.

        Returns
        -------
        ndarray, shape (ns + 2n, ns + 2n)
        """
        aero = self.model.aero
        ns, n = aero.n_states, self.model.n_modes
        kt = np.zeros((n, n)) if tangent_stiffness is None else np.asarray(tangent_stiffness)
        jac = self.jacobian_linear + 0.5 * kt
        rhs = np.hstack([self.cq, self.mq - 0.5 * kt, self.mv])  # (n, ns + 2n)
        xq = np.linalg.solve(jac, rhs)
        c2 = 2.0 / self.dt_s
        xv = c2 * xq
        xv[:, ns : ns + n] -= c2 * np.eye(n)
        xv[:, ns + n :] -= np.eye(n)
        xs = self.b_eq @ xq + self.b_ev @ xv
        xs[:, :ns] += aero.Ad
        xs[:, ns : ns + n] += self.b0_eq
        xs[:, ns + n :] += self.b0_ev
        return np.vstack([xs, xq, xv])

    def eigenvalues(self, tangent_stiffness: Array | None = None, vectors: bool = False):
        """Discrete aeroelastic roots z (and eigenvectors) of the linear(ised) system.

        Returns
        -------
        z : ndarray, shape (ns + 2n,), complex
        vecs : ndarray, shape (ns + 2n, ns + 2n), complex (only with ``vectors=True``)
        """
        tm = self.transition_matrix(tangent_stiffness)
        if vectors:
            return np.linalg.eig(tm)
        return np.linalg.eigvals(tm)

    def continuous_roots(self, z: Array) -> Array:
        """Continuous-time roots ``lambda = ln(z) / dt``, 1/s (real part = damping rate)."""
        return np.log(z.astype(complex)) / self.dt_s

    def steady_aero_matrices(self) -> tuple[Array, Array]:
        """Steady generalised aerodynamic force: ``Q = K_a q + k_w w_ext`` (wake settled).

        Returns
        -------
        k_a : ndarray, shape (n, n)
            Aerodynamic stiffness, N per unit modal coordinate.
        k_w : ndarray, shape (n, np)
            Generalised force per unit external normal velocity over U.
        """
        k_w = self.dynamic_factor * self.model.steady_load_per_w
        return k_w @ self.model.transfer.dw_dx_colloc, k_w
