"""The accelerometer's mass on the plate: the aeroelastic model on the loaded modes.

With ``instruments.accelerometer.added_mass_kg = m > 0`` the sensor's mass is added to the plate at its
position: the modal mass becomes ``M = I + m phi phi^T`` (rotary inertia neglected). The marcher assumes an
identity mass, so the model is re-orthonormalised: ``X`` solves ``diag(omega^2) X = M X diag(omega'^2)`` with
``X^T M X = I``; the marcher runs on ``p`` with ``q = X p``, frequencies ``omega'``, cubic tensor and lattice
transfer (and the aerodynamic options' mode samples) transformed by ``X``, and the configured modal damping
ratio applied to the loaded modes. Every output (truth ``q_modal``, sensors, tip deflection) is in the
ORIGINAL mode basis of the structural model, so replay and tests use the structure's mode shapes unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tunnel_sim.aeroelastic.model.system import AeroelasticModel
from tunnel_sim.arrays import Array

__all__ = ["loaded_model"]


def loaded_model(model: AeroelasticModel, added_mass_kg: float, phi_at_mass: Array) -> tuple[AeroelasticModel, Array]:
    """Aeroelastic model with a point mass on the plate, re-orthonormalised (see the module docstring).

    Parameters
    ----------
    model : AeroelasticModel
        The model on the structural model's mass-normalised modes.
    added_mass_kg : float
        Point mass m, kg (>= 0).
    phi_at_mass : ndarray, shape (n,)
        Mode values at the mass's position, 1/sqrt(kg).

    Returns
    -------
    model : AeroelasticModel
        Same model on the loaded modes ``p`` (identity mass, ``diag(omega'^2)`` stiffness).
    basis : ndarray, shape (n, n)
        ``X``: original modal coordinates ``q = X p`` (identity for m = 0).
    """
    n = model.n_modes
    if added_mass_kg == 0.0:
        return model, np.eye(n)
    from scipy.linalg import eigh

    phi = np.asarray(phi_at_mass, dtype=float)
    mass = np.eye(n) + added_mass_kg * np.outer(phi, phi)
    stiff = np.diag(model.structure.omega_rad_s**2)
    lam, x = eigh(stiff, mass)  # x^T M x = I, x^T K x = diag(lam)
    x = x * np.where(np.diag(x) < 0.0, -1.0, 1.0)[None, :]  # keep each loaded mode's sign close to its unloaded parent
    st = model.structure
    cubic = None if st.cubic is None else np.einsum("orst,oa,rb,sc,td->abcd", st.cubic, x, x, x, x, optimize=True)
    structure = dataclasses.replace(st, omega_rad_s=np.sqrt(lam), cubic=cubic)
    tr = model.transfer
    transfer = dataclasses.replace(tr, w_colloc=tr.w_colloc @ x, dw_dx_colloc=tr.dw_dx_colloc @ x, w_load=tr.w_load @ x)
    options = None if model.aero_options is None else model.aero_options.in_basis(x)
    return dataclasses.replace(model, structure=structure, transfer=transfer, aero_options=options), x
