"""Limit cycles by nonlinear time marching (Section 4.2, Figs. 12-13, 16, 19).

At a fixed speed and root angle, the full nonlinear discrete system is marched from a small disturbance
(from rest: the angle-of-attack transient included, as in the tunnel; or from the static equilibrium)
until the motion settles; the tip deflection over the last part of the run gives the LCO amplitude (half
peak-to-peak, in plate thicknesses), its mean, its frequency and harmonic content. The same metrics can be
taken at a second point of the plate (an instrument's position: the experiment measures there, not at the
tip), from the same run.
"""

from __future__ import annotations

import numpy as np

from tunnel_sim.aeroelastic.marchers.lco_response import (LcoResult, TipMetrics, disturb_first_mode, lco_result_of_march,
                                                  tip_response_metrics)
from tunnel_sim.aeroelastic.marchers.marching import MarchState, march
from tunnel_sim.aeroelastic.model.static import StaticDivergence, static_equilibrium
from tunnel_sim.aeroelastic.model.system import AeroelasticModel
from tunnel_sim.arrays import Array

__all__ = ["LcoResult", "simulate_lco", "tip_response_metrics", "TipMetrics"]


def simulate_lco(
    model: AeroelasticModel,
    tip_mode_values: Array,
    thickness_m: float,
    speed_mps: float,
    alpha0_rad: float,
    duration_s: float = 6.0,
    window_s: float = 2.0,
    start: str = "rest",
    disturbance_over_h: float = 0.1,
    nonlinear: bool = True,
    point_mode_values: Array | None = None,
    point_m: Array | None = None,
) -> LcoResult:
    """March the nonlinear system at fixed speed and angle and measure the settled response.

    Parameters
    ----------
    model : AeroelasticModel
    tip_mode_values : ndarray, shape (n,)
        Mode shapes at the tip point (per unit modal coordinate).
    thickness_m : float
        Plate thickness h, m (the unit of the results).
    speed_mps : float
        Free-stream speed, m/s.
    alpha0_rad : float
        Root angle of attack, rad.
    duration_s : float
        Simulated time, s.
    window_s : float
        Length of the final window analysed, s.
    start : {"rest", "static"}
        ``"rest"``: flat plate, no circulation, the angle applied at t = 0 (the transient included);
        ``"static"``: the static aeroelastic equilibrium with its settled wake.
    disturbance_over_h : float
        Initial tip disturbance along the first mode, in thicknesses.
    nonlinear : bool
        Include the cubic von Karman force.
    point_mode_values : ndarray, shape (n,), optional
        Mode shapes at a second point (e.g. the accelerometer's), per unit modal coordinate: the response is
        also taken there (``LcoResult.point_*``).
    point_m : ndarray, shape (2,), optional
        That point's (x, y), m, recorded in the result.
    """
    options = model.aero_options
    if options is not None and (options.deformed_static_lattice or options.geometric_nonlinear_march):
        # the geometric options: marched in numpy (tunnel_sim.aeroelastic.marchers.option_march); the flat vortex lift
        # alone is marched below by the compiled marcher, the one the tunnel node uses
        from tunnel_sim.aeroelastic.marchers.option_march import simulate_lco_with_options

        return simulate_lco_with_options(model, tip_mode_values, thickness_m, speed_mps, alpha0_rad, duration_s,
                                         window_s, start, disturbance_over_h, nonlinear, point_mode_values, point_m)
    if duration_s <= window_s:
        raise ValueError(f"duration ({duration_s} s) must exceed the analysis window ({window_s} s)")
    if start not in ("rest", "static"):
        raise ValueError(f"start must be 'rest' or 'static', got {start!r}")
    system = model.at_speed(speed_mps)
    n = model.n_modes
    state = MarchState.at_rest(model.aero.n_states, n)
    static_tip = float("nan")
    try:
        static = static_equilibrium(system, alpha0_rad, nonlinear=nonlinear)
        static_tip = float(tip_mode_values @ static.q) / thickness_m
    except StaticDivergence:
        static = None
    if start == "static":
        if static is None:
            raise StaticDivergence(f"no static equilibrium to start from at U = {speed_mps} m/s")
        state = MarchState(static.aero_state.copy(), static.q.copy(), np.zeros(n))
    disturb_first_mode(state.q, tip_mode_values, disturbance_over_h, thickness_m)
    n_steps = int(np.ceil(duration_s / system.dt_s))
    res = march(system, state, n_steps, system.w_ext(alpha0_rad), nonlinear=nonlinear)
    return lco_result_of_march(speed_mps, alpha0_rad, res.t_s, res.q, res.state, system.dt_s, res.newton_iterations,
                               tip_mode_values, thickness_m, None if static is None else static.q, static_tip,
                               window_s, point_mode_values, point_m)
