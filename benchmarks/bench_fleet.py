"""A fleet's scaling and its own overhead, measured in one run.

Four equal members (ROM, one angle, the same plan, seeds 1-4) are flown

1. one after another as plain ``tunnel-sim campaign`` processes (the baseline: what a shell loop does);
2. as a fleet on a LocalCluster of one worker;
3. as a fleet on a LocalCluster of two workers;

then ``analysis fleet`` reports on the last. Printed: the wall times, scaling from 1 to 2 workers as a fraction
of ideal (``T1 / (2 T2)``; issue target >= 0.85), and the fleet's own overhead -- cluster start and close,
scheduling, fleet.json, the model's flutter speed, the report -- as a fraction of the members' time (issue
target <= 5 %), with the breakdown. The machine has two cores shared with whatever else runs: the load average
is printed beside the numbers.

Run: ``python -m benchmarks.bench_fleet [--dwell 12] [--speeds 44:50:2] [--repeat 2] [--paper]`` from the repository root.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tunnel_sim.campaign.plan import CampaignPlan
from tunnel_sim.config_toml import dump_toml, load_config
from tunnel_sim.fleet import FleetOptions, FleetSpec, run_fleet


def _speeds(text: str) -> tuple[float, ...]:
    lo, hi, step = (float(x) for x in text.split(":"))
    n = int(round((hi - lo) / step)) + 1
    return tuple(lo + i * step for i in range(n))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dwell", type=float, default=12.0)
    ap.add_argument("--speeds", default="44:50:2")
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2, help="interleaved rounds; the fastest of each kind is kept")
    ap.add_argument("--paper", action="store_true",
                    help="also time `tunnel-sim campaign --paper --no-replay` alone and with --workers 2 (minutes)")
    args = ap.parse_args()
    base = load_config(None)
    plan = CampaignPlan(alphas_deg=(0.0,), speeds_mps=_speeds(args.speeds), dwell_s=args.dwell)
    seeds = tuple(range(1, args.members + 1))
    spec = FleetSpec(seeds=seeds, plan=plan, model="rom", base_config_toml=dump_toml(base), theory=False,
                     replay=False)
    print(f"bench_fleet: {len(seeds)} members, ROM, alpha 0, {len(plan.speeds_mps)} speeds x {plan.dwell_s:g} s "
          f"dwell; load average at start {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as tmp:
        tmp_path = Path(tmp)
        # warm the caches (ROM, numba) once, outside every measurement
        subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--out", str(tmp_path / "warm"),
                        "--seed", "99"] + spec.campaign_arguments(), capture_output=True, check=True)
        # interleaved rounds, the fastest of each kind kept: on a shared machine the other users' load comes and
        # goes, and the minimum is the run it disturbed least
        plain_walls: list[float] = []
        runs: dict[int, tuple[float, object]] = {}
        for r in range(args.repeat):
            t0 = time.perf_counter()
            for s in seeds:
                subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--out",
                                str(tmp_path / f"plain{r}-{s}"), "--seed", str(s)] + spec.campaign_arguments(),
                               capture_output=True, check=True)
            plain_walls.append(time.perf_counter() - t0)
            for n in (1, 2):
                out = tmp_path / f"fleet{n}-{r}"
                t0 = time.perf_counter()
                res = run_fleet(spec, base, FleetOptions(out_dir=out, workers=n), log=lambda m: None)
                wall = time.perf_counter() - t0
                assert res.count("complete") == len(seeds), [m["reason"] for m in res.members]
                if n not in runs or wall < runs[n][0]:
                    runs[n] = (wall, res)
            print(f"  round {r + 1}: plain {plain_walls[-1]:.1f} s, load average {os.getloadavg()[0]:.2f}")
        t_plain = min(plain_walls)
        from analysis.fleet import write_fleet_report

        t0 = time.perf_counter()
        write_fleet_report(runs[2][1].out_dir, runs[2][1].out_dir / "report")
        t_report = time.perf_counter() - t0
        doc1 = json.loads((runs[1][1].out_dir / "fleet.json").read_text())
    (t1, r1), (t2, _) = runs[1], runs[2]
    members_sum_1 = r1.timings_s["members_sum"]  # type: ignore[attr-defined]
    print(f"  plain campaigns one after another   {t_plain:7.1f} s")
    for n, (wall, res) in runs.items():
        t = res.timings_s  # type: ignore[attr-defined]
        print(f"  fleet, {n} worker(s)                 {wall:7.1f} s  (cluster start {t['cluster_start']:.1f} s, "
              f"members {t['members']:.1f} s wall / {t['members_sum']:.1f} s summed, close {t['cluster_close']:.1f} s)")
    print(f"  analysis fleet (report)             {t_report:7.1f} s")
    print(f"  model flutter speed (per config)    {doc1['model_flutter'][0]['flutter_speed_mps']:.3f} m/s")
    scaling = t1 / (2.0 * t2)
    print(f"scaling 1 -> 2 workers: T1 / (2 T2) = {scaling:.2f} of ideal (target >= 0.85)")
    overhead_1 = (t1 + t_report - members_sum_1) / members_sum_1
    print(f"fleet overhead, 1 worker: (fleet + report - members' time) / members' time = {overhead_1 * 100:.1f} % "
          f"(target <= 5 %)")
    print(f"fleet, 1 worker / plain campaigns one after another = {t1 / t_plain:.2f}")
    print(f"fleet, 2 workers / plain campaigns one after another = {t2 / t_plain:.2f}")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    if args.paper:
        _paper()


def _paper() -> None:
    """``tunnel-sim campaign --paper`` end to end, one campaign against its angles on two workers."""
    walls = {}
    with tempfile.TemporaryDirectory(prefix="bench-fleet-paper-") as tmp:
        for label, extra in (("one campaign", []), ("--workers 2", ["--workers", "2"])):
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--paper", "--no-replay",
                                   "--out", str(Path(tmp) / label.replace(" ", "_"))] + extra,
                                  capture_output=True, text=True)
            walls[label] = time.perf_counter() - t0
            timings = [ln.strip() for ln in proc.stdout.splitlines() if "timings:" in ln]
            print(f"  campaign --paper, {label:<14} {walls[label]:7.1f} s (exit {proc.returncode}) "
                  f"{timings[0] if timings else ''}")
    ratio = walls["--workers 2"] / walls["one campaign"]
    print(f"campaign --paper --workers 2 / one campaign = {ratio:.2f} (target <= 0.6); "
          f"load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
