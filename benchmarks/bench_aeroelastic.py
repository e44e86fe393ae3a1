"""Coupled aeroelastic model: real-time factor of nonlinear marching and the cost of a flutter search.

Prints ratios (issue 4's targets: real-time factor >= 5 for the full lattice and >= 100 for the ROM at
52.2 m/s with the nonlinear forces on, one process; issue 15's: the ROM flutter search under 0.1 s, the full
lattice's by root tracking under 3 s warm, its speed and frequency within 1e-3 of the dense search's, both
measured in this run).
The real-time factor is simulated seconds per second of CPU time of this process (so that other load on
the machine does not count); wall time is printed beside it.

Run: ``python benchmarks/bench_aeroelastic.py``.
"""

from __future__ import annotations

import time

import numpy as np
from threadpoolctl import threadpool_limits

from tunnel_sim.aeroelastic import MarchState, find_flutter, march
from tunnel_sim.aeroelastic.solvers.flutter import find_flutter_refined
from tunnel_sim.aeroelastic.options.build import build_setup


def main() -> None:
    setup = build_setup()
    speed = 52.2
    alpha = np.radians(3.0)
    print(f"nonlinear marching at {speed} m/s, alpha0 = 3 deg, from rest (the transient included)")
    print(f"{'model':>6} {'states':>7} {'steps/s':>10} {'RTF cpu':>9} {'RTF wall':>9} {'target':>7} {'Newton it':>10}")
    for kind, target in (("full", 5.0), ("rom", 100.0)):
        model = setup.model(kind)
        system = model.at_speed(speed)
        x0 = MarchState.at_rest(model.aero.n_states, model.n_modes)
        w = system.w_ext(alpha)
        march(system, x0, 10, w)  # compile / warm up
        n = 40000 if kind == "rom" else 10000
        with threadpool_limits(1):
            c0, t0 = time.process_time(), time.perf_counter()
            res = march(system, x0, n, w)
            cpu, wall = time.process_time() - c0, time.perf_counter() - t0
        sim = n * system.dt_s
        print(f"{kind:>6} {model.aero.n_states:7d} {n / cpu:10.0f} {sim / cpu:9.1f} {sim / wall:9.1f} {target:7.0f} "
              f"{res.newton_iterations.mean():10.2f}")
    rom = setup.model("rom")
    full = setup.model("full")
    c0, t0 = time.process_time(), time.perf_counter()
    fp = find_flutter(rom, 0.0, (5.0, 150.0), 2.0, 1e-3, max_frequency_hz=60.0)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    print(f"flutter search (rom, 5-150 m/s, 2 m/s grid + Brent to 1 mm/s): {cpu:.3f} s cpu, {wall:.3f} s wall "
          f"(target < 0.1 s), {len(fp.growth_rates)} eigensolves -> {fp.speed_mps:.4f} m/s, {fp.frequency_hz:.4f} Hz")
    # the full lattice as `tunnel-sim flutter` does it (ROM bracket, then the full model): root tracking
    # against the dense Brent search, same run
    res = {}
    for label, track in (("tracked", True), ("dense", False)):
        c0, t0 = time.process_time(), time.perf_counter()
        fine, _ = find_flutter_refined(full, rom, 0.0, (5.0, 150.0), 2.0, tol_mps=1e-3, max_frequency_hz=60.0,
                                       track=track)
        res[label] = (time.process_time() - c0, time.perf_counter() - t0, fine)
        cpu, wall, f = res[label]
        print(f"flutter search (full, {label}): {cpu:.2f} s cpu, {wall:.2f} s wall, {len(f.growth_rates)} root "
              f"evaluations -> {f.speed_mps:.5f} m/s, {f.frequency_hz:.5f} Hz")
    (ct, wt, ft), (cd, wd, fd) = res["tracked"], res["dense"]
    print(f"tracked / dense: cpu {ct / cd:.3f}, wall {wt / wd:.3f}; flutter speed differs by "
          f"{abs(ft.speed_mps - fd.speed_mps) / fd.speed_mps:.1e} relative, frequency by "
          f"{abs(ft.frequency_hz - fd.frequency_hz) / fd.frequency_hz:.1e} (limit 1e-3; the dense search's own "
          "tolerance is 1 mm/s)")

if __name__ == "__main__":
    main()
