"""Step-by-step marching with a varying tunnel speed and a gust input: the engine of the tunnel node.

The aerodynamic step is tied to the speed (``U dt = d``), so a speed change changes the step. The
discrete system is rebuilt for speeds on a grid of ``speed_quantum_mps`` (kept in a small cache), and the
state carries over without a jump: the physical circulation ``Gamma = U d s`` is continuous, so the
nondimensional aerodynamic state is rescaled by ``U_old / U_new`` (exact for the full lattice; for a
statically corrected ROM it keeps the dynamic part continuous and the quasi-static part follows the new
input at once). Below ``min_speed_mps`` the plate is stepped in still air (no aerodynamic coupling) with
the step of ``min_speed_mps``.

The streamwise gust ``u_g`` enters quasi-steadily through the mean incidence: the normal wash of the root
angle of attack becomes ``-(1 + 2 u_g / U) alpha0`` (the lift of a rigid plate at alpha0 scales with the
dynamic pressure, ``(U + u_g)^2 ~ U^2 (1 + 2 u_g / U)``); its effect on the elastic slopes and the
unsteady loads is of second order and is neglected.
"""

from __future__ import annotations

from collections import OrderedDict
import dataclasses

import numpy as np

from tunnel_sim.aeroelastic.marchers.marching import MarchResult, MarchState, march
from tunnel_sim.aeroelastic.model.system import AeroelasticModel, AeroelasticSystem
from tunnel_sim.aeroelastic.marchers.wash_kernel import wash_rows
from tunnel_sim.arrays import Array

__all__ = ["AeroelasticStepper"]


class AeroelasticStepper:
    """Marches the nonlinear aeroelastic model in blocks of aerodynamic steps at a varying speed.

    Parameters
    ----------
    model : AeroelasticModel
        Full lattice or ROM, with the cubic structure for nonlinear marching.
    min_speed_mps : float
        Below this speed the plate is stepped in still air (``TunnelConfig.speed_min_running_mps``).
    speed_quantum_mps : float
        Speeds are rounded to this grid before the discrete system is built (the fan's lag changes the
        speed continuously; rebuilding every step would cost more than the step itself).
    nonlinear : bool
        Include the cubic von Karman force.
    cache_size : int
        Discrete systems kept.

    Attributes
    ----------
    state : MarchState
        Current state (time in s of simulation).
    """

    def __init__(
        self,
        model: AeroelasticModel,
        min_speed_mps: float = 2.0,
        speed_quantum_mps: float = 0.02,
        nonlinear: bool = True,
        cache_size: int = 64,
    ) -> None:
        if min_speed_mps <= 0.0 or speed_quantum_mps <= 0.0:
            raise ValueError("min_speed_mps and speed_quantum_mps must be positive")
        self.model = model
        self.still_air_model = dataclasses.replace(model, air_density_kg_m3=0.0)
        self.min_speed_mps = float(min_speed_mps)
        self.speed_quantum_mps = float(speed_quantum_mps)
        self.nonlinear = nonlinear
        self._cache: OrderedDict[tuple[bool, float], AeroelasticSystem] = OrderedDict()
        self._cache_size = cache_size
        self.state = MarchState.at_rest(model.aero.n_states, model.n_modes)
        self._last_speed: float | None = None
        self._last_w: Array | None = None

    def reset(self) -> None:
        """Flat plate at rest, no circulation, time 0."""
        self.state = MarchState.at_rest(self.model.aero.n_states, self.model.n_modes)
        self._last_speed = None
        self._last_w = None

    def quantised_speed(self, speed_mps: float) -> float:
        """The speed the system is built at: rounded to the quantum, at least ``min_speed_mps``."""
        u = max(float(speed_mps), self.min_speed_mps)
        return max(self.min_speed_mps, round(u / self.speed_quantum_mps) * self.speed_quantum_mps)

    def dt_s(self, speed_mps: float) -> float:
        """Step length at this speed, s (``d / U``; the still-air step below ``min_speed_mps``)."""
        return self.model.grid_step_m / self.quantised_speed(speed_mps)

    def system(self, speed_mps: float) -> AeroelasticSystem:
        """The (cached) discrete system for this speed."""
        still = float(speed_mps) < self.min_speed_mps
        u = self.quantised_speed(speed_mps)
        key = (still, u)
        sys_ = self._cache.get(key)
        if sys_ is None:
            sys_ = (self.still_air_model if still else self.model).at_speed(u)
            self._cache[key] = sys_
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        return sys_

    def external_input(
        self,
        system: AeroelasticSystem,
        alpha0_rad: float,
        n_steps: int,
        gust_w_mps: Array | None,
        gust_u_mps: Array | None,
    ) -> Array:
        """Rows of ``w_ext`` for the next steps, shape (n_steps, np) or (1, np) when constant."""
        n_points = self.model.transfer.w_colloc.shape[0]
        u = system.speed_mps
        if gust_w_mps is None and gust_u_mps is None:
            return np.full((1, n_points), -float(alpha0_rad))
        absent = np.empty((n_steps, 0))
        gw = absent if gust_w_mps is None else np.asarray(gust_w_mps, dtype=float).reshape(n_steps, -1)
        gu = absent if gust_u_mps is None else np.asarray(gust_u_mps, dtype=float).reshape(n_steps, -1)
        for name, given, g in (("gust_w_mps", gust_w_mps, gw), ("gust_u_mps", gust_u_mps, gu)):
            if given is not None and g.shape[1] not in (1, n_points):
                raise ValueError(f"{name} has {g.shape[1]} columns per step; expected 1 or {n_points}")
        w = np.empty((n_steps, n_points))
        # one compiled pass, the same arithmetic as -alpha0 * (1 + 2 gu / U) - gw / U element by element
        wash_rows(float(alpha0_rad), float(u), gw, gu, w)
        return w

    def advance(
        self,
        speed_mps: float,
        alpha0_rad: float,
        n_steps: int = 1,
        gust_w_mps: Array | None = None,
        gust_u_mps: Array | None = None,
    ) -> MarchResult:
        """March ``n_steps`` aerodynamic steps at one speed and angle.

        Parameters
        ----------
        speed_mps : float
            Tunnel speed over these steps, m/s (0 allowed: still air).
        alpha0_rad : float
            Root angle of attack, rad.
        n_steps : int
            Number of steps of ``dt_s(speed_mps)``.
        gust_w_mps : ndarray, shape (n_steps, np), optional
            Upward gust at the collocation points for each step (value at the step's end), m/s.
        gust_u_mps : ndarray, shape (n_steps,) or (n_steps, np), optional
            Streamwise gust, m/s.

        Returns
        -------
        MarchResult
            The steps' history; ``self.state`` is advanced. On failure (``NewtonDivergence``) the state is
            left as it was before the call.
        """
        if not np.isfinite(speed_mps) or speed_mps < 0.0:
            raise ValueError(f"speed must be finite and non-negative, got {speed_mps!r}")
        if not np.isfinite(alpha0_rad):
            raise ValueError(f"alpha0 must be finite, got {alpha0_rad!r}")
        system = self.system(speed_mps)
        still = float(speed_mps) < self.min_speed_mps
        state = self.state
        if still:
            state = MarchState(np.zeros_like(state.s), state.q, state.v, state.t_s)
            w_ext = np.zeros((1, self.model.transfer.w_colloc.shape[0]))
        else:
            w_ext = self.external_input(system, alpha0_rad, n_steps, gust_w_mps, gust_u_mps)
            if self._last_speed is not None and self._last_speed != system.speed_mps:
                state = MarchState(state.s * (self._last_speed / system.speed_mps), state.q, state.v, state.t_s)
        w_prev = w_ext[0] if self._last_w is None or still else self._last_w
        result = march(system, state, n_steps, w_ext, nonlinear=self.nonlinear, w_ext_prev=w_prev)
        self.state = result.state
        self._last_speed = None if still else system.speed_mps
        self._last_w = None if still else w_ext[-1].copy()
        return result
