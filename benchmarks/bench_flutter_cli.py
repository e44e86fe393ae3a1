"""``tunnel-sim flutter`` as a user runs it: whole processes, the ROM's disk cache cold against warm.

Prints, measured in this run (issue 15's targets: the full lattice under 3 s warm, the ROM search under 0.1 s):

- the whole ``tunnel-sim flutter --json`` process (full lattice, and ``--model rom``), CPU and wall seconds
  (medians of alternated runs), with the ROM computed (``VWT_ROM_CACHE=off``: what every process paid before the
  cache) and read from the cache, and their ratio warm / cold;
- the start-up alone (a process that imports what ``flutter`` imports and exits);
- in one process: the ROM built against the ROM read from its file, and the ROM flutter search itself.

CPU time is the children's user + system time (other load on the machine does not count); wall time is printed
beside it. The cache lives in a temporary directory (the structural model is copied there from the user's cache,
or built there once).

Run: ``python -m benchmarks.bench_flutter_cli [--runs N]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IMPORTS = ("import tunnel_sim.cli; tunnel_sim.cli.build_parser(); import tunnel_sim.aeroelastic.options.build, "
           "tunnel_sim.aeroelastic.solvers.theory, tunnel_sim.aeroelastic.solvers.flutter, tunnel_sim.aero.rom_cache")


def _timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(cpu s, wall s) of one child process, which must succeed."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=ROOT, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime, wall


def _median(rows: list[tuple[float, float]]) -> tuple[float, float]:
    return statistics.median(r[0] for r in rows), statistics.median(r[1] for r in rows)


def _seed_structure(cache_dir: str) -> None:
    """Copy the default configuration's structural model from the user's cache, if it is there (saves a build)."""
    import shutil

    from tunnel_sim.config import SimConfig
    from tunnel_sim.structure.cache import cache_path

    mine = cache_path(SimConfig())
    if mine.is_file():
        shutil.copy(mine, cache_path(SimConfig(), cache_dir))


def whole_processes(runs: int, cache_dir: str) -> None:
    base = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), VWT_CACHE_DIR=cache_dir)
    cold_env, warm_env = dict(base, VWT_ROM_CACHE="off"), dict(base, VWT_ROM_CACHE="on")
    flutter = [sys.executable, "-m", "tunnel_sim.cli", "flutter", "--json"]
    _timed(flutter, warm_env)  # primes the cache (and builds the structural model there if it is not yet)
    print(f"whole process, medians of {runs} alternated runs (cpu = user + system of the child)")
    print(f"{'command':<34} {'ROM computed':>18} {'ROM from cache':>18} {'warm/cold cpu':>14} {'target':>8}")
    for label, extra, target in (("tunnel-sim flutter (full lattice)", [], "< 3 s"),
                                 ("tunnel-sim flutter --model rom", ["--model", "rom"], "-")):
        cold, warm = [], []
        for _ in range(runs):
            cold.append(_timed(flutter + extra, cold_env))
            warm.append(_timed(flutter + extra, warm_env))
        (cc, cw), (wc, ww) = _median(cold), _median(warm)
        print(f"{label:<34} {cc:6.2f} cpu {cw:5.2f} wall {wc:6.2f} cpu {ww:5.2f} wall {wc / cc:14.2f} {target:>8}")
    starts = [_timed([sys.executable, "-c", IMPORTS], warm_env) for _ in range(runs)]
    sc, sw = _median(starts)
    print(f"{'start-up alone (imports, parser)':<34} {'':>18} {sc:6.2f} cpu {sw:5.2f} wall")


def in_process(cache_dir: str) -> None:
    import numpy as np

    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.flutter import find_flutter
    from tunnel_sim.aero.rom_cache import RomDiskCache

    def rom_seconds(source) -> tuple[float, float, object]:
        setup = build_setup(rom_source=source)
        c0, t0 = time.process_time(), time.perf_counter()
        setup.rom()
        return time.process_time() - c0, time.perf_counter() - t0, setup

    cc, cw, _ = rom_seconds(None)
    hc, hw, setup = rom_seconds(RomDiskCache(cache_dir))
    print(f"ROM in one process: computed {cc:.3f} s cpu ({cw:.3f} wall), from the cache {hc:.4f} s cpu "
          f"({hw:.4f} wall): cache / computed = {hc / cc:.3f}")
    rom = setup.model("rom")
    c0, t0 = time.process_time(), time.perf_counter()
    fp = find_flutter(rom, 0.0, (5.0, 150.0), 2.0, 1e-3, max_frequency_hz=60.0)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    print(f"ROM flutter search (5-150 m/s): {cpu:.3f} s cpu, {wall:.3f} s wall (target < 0.1 s) -> "
          f"{fp.speed_mps:.4f} m/s, {fp.frequency_hz:.4f} Hz; alpha = 3 deg: ", end="")
    c0 = time.process_time()
    fp3 = find_flutter(rom, np.radians(3.0), (5.0, 150.0), 2.0, 1e-3, max_frequency_hz=60.0)
    print(f"{time.process_time() - c0:.3f} s cpu -> {fp3.speed_mps:.4f} m/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="alternated runs of each command (default 3)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="vwt-bench-cache-") as cache_dir:
        _seed_structure(cache_dir)
        whole_processes(max(1, args.runs), cache_dir)
        in_process(cache_dir)


if __name__ == "__main__":
    main()
