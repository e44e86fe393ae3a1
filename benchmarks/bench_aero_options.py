"""Cost of the aerodynamic options, as ratios measured in one run (no timed assertions).

Prints, per time step at 52.2 m/s and 3 deg: the compiled linear full-lattice march (the reference), the
numpy option marcher (quasi-static vortex lift; deformed static lattice), the compiled march with the
vortex lift (the one the tunnel node flies, full lattice and ROM) and the geometrically nonlinear march; and, per flutter-speed evaluation, the perturbation system with the deformed lattice against the
default. Real time at this speed is one step per d / U = 0.49 ms.

Usage: ``python -m benchmarks.bench_aero_options``.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.aeroelastic.marchers.geometric_march import GeometricState, march_geometric
from tunnel_sim.aeroelastic.marchers.marching import MarchState, march
from tunnel_sim.aeroelastic.marchers.option_march import frozen_vortex_lift, march_with_force
from tunnel_sim.aeroelastic.model.static import static_equilibrium
from tunnel_sim.config import SimConfig


def _per_step(fn, n_steps: int) -> float:
    fn(20)  # compile / warm up
    t0 = time.perf_counter()
    fn(n_steps)
    return (time.perf_counter() - t0) / n_steps


def main(n_steps: int = 400) -> None:
    base = SimConfig()
    u, a = 52.2, np.radians(3.0)
    cfg = base.replace(aero=dataclasses.replace(base.aero, leading_edge_vortex=True, geometric_nonlinear_march=True))
    setup = build_setup(cfg)
    model = setup.model("full")
    linear = dataclasses.replace(model, aero_options=None)
    sys_lin = linear.at_speed(u)
    rest = MarchState.at_rest(linear.aero.n_states, linear.n_modes)
    t_ref = _per_step(lambda k: march(sys_lin, rest.copy(), k, sys_lin.w_ext(a)), n_steps)
    t_np = _per_step(lambda k: march_with_force(sys_lin, rest.copy(), k, sys_lin.w_ext(a)), n_steps)
    static = static_equilibrium(linear.at_speed(u), a)
    lev = frozen_vortex_lift(model.aero_options, sys_lin.dynamic_factor, static.q, a)
    tan = lev.tangent(static.q)
    t_lev = _per_step(lambda k: march_with_force(sys_lin, rest.copy(), k, sys_lin.w_ext(a), lev, tan), n_steps)
    lev_model = dataclasses.replace(model, aero_options=dataclasses.replace(model.aero_options,
                                                                          geometric_nonlinear_march=False))
    sys_lev = lev_model.at_speed(u)
    t_lev_c = _per_step(lambda k: march(sys_lev, rest.copy(), k, sys_lev.w_ext(a)), n_steps)
    rom = setup.model("rom")
    rom_lin = dataclasses.replace(rom, aero_options=None).at_speed(u)
    rom_lev = dataclasses.replace(rom, aero_options=lev_model.aero_options).at_speed(u)
    rest_rom = MarchState.at_rest(rom.aero.n_states, rom.n_modes)
    t_rom = _per_step(lambda k: march(rom_lin, rest_rom.copy(), k, rom_lin.w_ext(a)), 10 * n_steps)
    t_rom_lev = _per_step(lambda k: march(rom_lev, rest_rom.copy(), k, rom_lev.w_ext(a)), 10 * n_steps)
    t_geo = _per_step(lambda k: march_geometric(model.at_speed(u), model.aero_options,
                                                GeometricState.at_rest(model.n_modes, setup.lattice), k, a), n_steps // 4)
    real_time = setup.lattice.grid_step_m / u
    print(f"per step at {u} m/s (real time {real_time * 1e3:.3f} ms):")
    print(f"  compiled linear march (reference)     {t_ref * 1e3:8.3f} ms   1.0")
    print(f"  numpy option marcher, no option       {t_np * 1e3:8.3f} ms   {t_np / t_ref:6.1f} x")
    print(f"  numpy option marcher, vortex lift     {t_lev * 1e3:8.3f} ms   {t_lev / t_ref:6.1f} x")
    print(f"  compiled march, vortex lift (node)    {t_lev_c * 1e3:8.3f} ms   {t_lev_c / t_ref:6.1f} x   "
          f"({real_time / t_lev_c:.0f} x faster than real time)")
    print(f"  ROM: compiled linear {t_rom * 1e3:.4f} ms, with the vortex lift {t_rom_lev * 1e3:.4f} ms "
          f"({t_rom_lev / t_rom:.1f} x; {real_time / t_rom_lev:.0f} x faster than real time)")
    print(f"  geometric march (moving lattice)      {t_geo * 1e3:8.3f} ms   {t_geo / t_ref:6.1f} x   ({t_geo / real_time:.0f} x real time)")
    opt = model.aero_options
    t0 = time.perf_counter()
    for _ in range(3):
        linear.at_speed(u).eigenvalues(static.tangent_stiffness)
    t_eig = (time.perf_counter() - t0) / 3
    opt_d = dataclasses.replace(opt, deformed_static_lattice=True)
    t0 = time.perf_counter()
    for _ in range(3):
        opt_d.perturbation_system(linear.at_speed(u), static).eigenvalues(static.tangent_stiffness)
    t_def = (time.perf_counter() - t0) / 3
    print(f"per flutter evaluation: default {t_eig:.2f} s, deformed lattice rebuilt {t_def:.2f} s ({t_def / t_eig:.1f} x)")


if __name__ == "__main__":
    main()
