"""A fleet's scaling and its own overhead, measured in one run.

Four equal members (ROM, one angle, the same plan, seeds 1-4) are flown

1. one after another as plain ``tunnel-sim campaign`` processes (the baseline: what a shell loop does);
2. two at a time as plain campaigns, by hand (no Dask: what this machine allows any scheduler);
3. as a fleet on a LocalCluster of one worker;
4. as a fleet on a LocalCluster of two workers;

then ``analysis fleet`` reports on the last. Printed: the wall times, scaling from 1 to 2 workers as a fraction
of ideal (``T1 / (2 T2)``; issue target >= 0.85) beside the same ratio for the plain campaigns two at a time
(``T_plain / (2 T_pairs)``), and the fleet's own overhead -- cluster start and close, scheduling, fleet.json,
the model's flutter speed, the report -- as a fraction of the members' time (issue target <= 5 %; the members'
time is that of the same campaigns flown alone, so that work the fleet moves into a member, the model's flutter
speed beside the first, still counts as the fleet's), with the breakdown. The machine has two cores shared with
whatever else runs: the load average is printed beside the numbers.

The default members are the paper's dwells (30 s, six speeds, 40 to 50 m/s: each dwell long enough for the
analysis to identify its modes, as in a real campaign); ``--dwell 12 --speeds 44:50:2`` gives the short members
of the fleet tests, whose dwells are too short to be identified (about 4 s each, half of it process start-up).

Where the CPU goes (:mod:`benchmarks.process_cpu`, every process's user + system time sampled from
``/proc``): per member flown alone, CPU seconds per process (tunnel node, recorder, analysis, campaign) and
the cores it keeps busy, ``u = CPU / wall``; per fleet, the members' CPU and the fleet's own (its client and
scheduler, the Dask workers, the members' guards). Two bounds on the scaling follow, measured in the same run,
printed beside the issue's ratio (which is not redefined): two members at once on ``C`` cores cannot go faster
than ``C / u`` times one (``scaling <= min(1, C / (2 u))``), and the 2-worker fleet cannot take less wall
time than its CPU over ``C`` (``scaling <= T1 C / (2 CPU2)``). Both assume a member's parallelism is even over
its run; it is not (start-up and the flight keep two processes busy, the report one), which the plain pairs
measure. Other users' load lowers what is reached, not these bounds: the cores each process waited for
(run-queue time, ``/proc/PID/task/*/schedstat``) are printed too.

Run: ``python -m benchmarks.bench_fleet [--dwell 30] [--speeds 40:50:2] [--repeat 2] [--paper]`` from the
repository root.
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

from benchmarks.process_cpu import ProcessCpu, TreeCpu, TreeSampler, run_sampled
from tunnel_sim.campaign.plan import CampaignPlan
from tunnel_sim.config_toml import dump_toml, load_config
from tunnel_sim.fleet import FleetOptions, FleetSpec, run_fleet
from tunnel_sim.fleet.model_flutter import model_flutter


def _speeds(text: str) -> tuple[float, ...]:
    lo, hi, step = (float(x) for x in text.split(":"))
    n = int(round((hi - lo) / step)) + 1
    return tuple(lo + i * step for i in range(n))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dwell", type=float, default=30.0)
    ap.add_argument("--speeds", default="40:50:2")
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=2, help="interleaved rounds; the fastest of each kind is kept")
    ap.add_argument("--paper", action="store_true",
                    help="also time `tunnel-sim campaign --paper --no-replay` alone and with --workers 2 and 1 "
                         "(about six minutes)")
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
        # goes, and the minimum is the run it disturbed least. The wall times are those of rounds without the
        # CPU sampler (it reads /proc ten times a second, which takes from the members' cores); one more round,
        # sampled, gives where the CPU goes.
        plain_walls: list[float] = []
        pair_walls: list[float] = []
        runs: dict[int, tuple[float, object]] = {}
        for r in range(args.repeat):
            plain, pairs, fleets, _, _ = _round(spec, base, seeds, tmp_path / f"round{r}", sampled=False)
            plain_walls.append(plain)
            pair_walls.append(pairs)
            for n, (wall, res, _) in fleets.items():
                if n not in runs or wall < runs[n][0]:
                    runs[n] = (wall, res)
            print(f"  round {r + 1}: plain {plain:.1f} s, two at a time {pairs:.1f} s, fleets "
                  f"{fleets[1][0]:.1f} / {fleets[2][0]:.1f} s, load average {os.getloadavg()[0]:.2f}")
        _, _, sampled, alone, sampler_cpu_s = _round(spec, base, seeds, tmp_path / "sampled", sampled=True)
        print(f"  sampled round (for the CPU): plain {sum(t.wall_s for t in alone):.1f} s, fleets "
              f"{sampled[1][0]:.1f} / {sampled[2][0]:.1f} s (the sampler itself {sampler_cpu_s:.1f} s of CPU)")
        t_plain, t_pairs = min(plain_walls), min(pair_walls)
        from analysis.fleet import write_fleet_report

        t0 = time.perf_counter()
        write_fleet_report(runs[2][1].out_dir, runs[2][1].out_dir / "report")
        t_report = time.perf_counter() - t0
        doc1 = json.loads((runs[1][1].out_dir / "fleet.json").read_text())
    (t1, r1), (t2, _) = runs[1], runs[2]
    members_sum_1 = r1.timings_s["members_sum"]  # type: ignore[attr-defined]
    print(f"  plain campaigns one after another   {t_plain:7.1f} s")
    print(f"  plain campaigns two at a time       {t_pairs:7.1f} s")
    for n, (wall, res) in runs.items():
        t = res.timings_s  # type: ignore[attr-defined]
        print(f"  fleet, {n} worker(s)                 {wall:7.1f} s  (cluster start {t['cluster_start']:.1f} s, "
              f"members {t['members']:.1f} s wall / {t['members_sum']:.1f} s summed, close {t['cluster_close']:.1f} s)")
    print(f"  analysis fleet (report)             {t_report:7.1f} s")
    t0 = time.perf_counter()
    model_flutter(spec.base_config_toml, "rom", 0.0)
    print(f"  the model's flutter speed, alone     {time.perf_counter() - t0:7.1f} s (timed here once; the fleet "
          f"computes it beside its first member, at nice 19)")
    print(f"  model flutter speed (per config)    {doc1['model_flutter'][0]['flutter_speed_mps']:.3f} m/s")
    scaling = t1 / (2.0 * t2)
    print(f"scaling 1 -> 2 workers: T1 / (2 T2) = {scaling:.2f} of ideal (target >= 0.85); the same members as "
          f"plain campaigns, two at a time by hand: T_plain / (2 T_pairs) = {t_plain / (2.0 * t_pairs):.2f}")
    overhead_1 = (t1 + t_report - members_sum_1) / members_sum_1
    strict_1 = (t1 + t_report - t_plain) / t_plain
    # the members' time as the same campaigns take alone, by hand: what the fleet costs beyond them, whoever
    # does it (a member that computes the model's flutter speed beside its campaign is slower by what it steals)
    print(f"fleet overhead, 1 worker: (fleet + report - the same members as plain campaigns) / their time = "
          f"{strict_1 * 100:.1f} % (target <= 5 %); against the members' own wall times in the fleet "
          f"(which include the model's flutter speed and the guards): {overhead_1 * 100:.1f} %")
    print(f"fleet, 1 worker / plain campaigns one after another = {t1 / t_plain:.2f}")
    print(f"fleet, 2 workers / plain campaigns one after another = {t2 / t_plain:.2f}; / two at a time = "
          f"{t2 / t_pairs:.2f}")
    _breakdown(alone, {n: tree for n, (_, _, tree) in sampled.items()}, t1, len(seeds))
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    if args.paper:
        _paper()


def _round(spec: FleetSpec, base, seeds: tuple[int, ...], where: Path, sampled: bool):
    """One round: the plain campaigns one after another and two at a time, then the fleets of one and two
    workers. Returns ``(plain wall, pairs wall, {workers: (wall, FleetResult, TreeCpu or None)}, the plain
    campaigns' trees, the sampler's own CPU s)``; with ``sampled`` every process's CPU is read (``/proc``)."""
    campaign = [sys.executable, "-m", "tunnel_sim.cli", "campaign"]
    t0 = time.perf_counter()
    trees: list[TreeCpu] = []
    for s in seeds:
        cmd = campaign + ["--out", str(where / f"plain-{s}"), "--seed", str(s)] + spec.campaign_arguments()
        if sampled:
            trees.append(run_sampled(cmd, interval_s=0.1))
            assert trees[-1].exit_code == 0, trees[-1].exit_code
        else:
            subprocess.run(cmd, capture_output=True, check=True)
    plain = time.perf_counter() - t0
    t0 = time.perf_counter()
    for first in range(0, len(seeds), 2):  # two at a time, as a shell script with `&` and `wait` would
        pair = [subprocess.Popen(campaign + ["--out", str(where / f"pair-{s}"), "--seed", str(s)]
                                 + spec.campaign_arguments(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                for s in seeds[first:first + 2]]
        assert [p.wait() for p in pair] == [0] * len(pair)
    pairs = time.perf_counter() - t0
    fleets = {}
    sampler_cpu_s = 0.0
    for n in (1, 2):
        cpu0 = time.process_time()
        sampler = TreeSampler(os.getpid(), interval_s=0.1, include_root=False) if sampled else None
        t0 = time.perf_counter()
        res = run_fleet(spec, base, FleetOptions(out_dir=where / f"fleet{n}", workers=n), log=lambda m: None)
        wall = time.perf_counter() - t0
        tree = None
        if sampler is not None:
            tree = sampler.stop()
            sampler_cpu_s += sampler.own_cpu_s
            # this process: the fleet's client and its LocalCluster's scheduler, less the sampler itself
            tree.processes.append(ProcessCpu(os.getpid(), "fleet client", ["bench_fleet"],
                                             cpu_s=time.process_time() - cpu0 - sampler.own_cpu_s, last_s=wall))
        assert res.count("complete") == len(seeds), [m["reason"] for m in res.members]
        fleets[n] = (wall, res, tree)
    return plain, pairs, fleets, trees, sampler_cpu_s


MEMBER_ROLES = ("node", "recorder", "analysis", "campaign", "replay", "other")
FLEET_ROLES = ("fleet client", "dask worker", "guard", "model flutter")


def _roles(tree: TreeCpu, roles: tuple[str, ...]) -> dict[str, float]:
    by = tree.by_role()
    return {r: by.get(r, 0.0) for r in roles if by.get(r, 0.0) > 0.0}


def _breakdown(alone: list[TreeCpu], fleets: dict[int, TreeCpu], t1: float, n_members: int) -> None:
    """Where the CPU goes, and the bounds it puts on the 2-worker speedup on this machine (module docstring)."""
    cores = os.cpu_count() or 1
    print(f"where the CPU goes ({cores} cores; CPU = user + system s, from /proc):")
    for i, tree in enumerate(alone, 1):
        roles = ", ".join(f"{r} {s:.2f}" for r, s in _roles(tree, MEMBER_ROLES).items())
        print(f"  member {i} alone: wall {tree.wall_s:5.2f} s, CPU {tree.cpu_s:5.2f} s [{roles}] = "
              f"{tree.cores:.2f} core(s); waited {tree.runqueue_wait_s:.2f} s for a core (the kernel's count of its "
              f"reaped processes: {tree.reaped_children_cpu_s:.2f} s CPU)")
    wall_alone = sum(t.wall_s for t in alone)
    cpu_alone = sum(t.cpu_s for t in alone)
    u = cpu_alone / wall_alone
    print(f"  one member alone keeps {u:.2f} core(s) busy (CPU {cpu_alone / len(alone):.2f} s per member over "
          f"{wall_alone / len(alone):.2f} s wall)")
    for n, tree in fleets.items():
        member_cpu = sum(_roles(tree, MEMBER_ROLES).values())
        own = _roles(tree, FLEET_ROLES)
        roles = ", ".join(f"{r} {s:.2f}" for r, s in _roles(tree, MEMBER_ROLES).items())
        print(f"  fleet, {n} worker(s): members' CPU {member_cpu:.2f} s = {member_cpu / n_members:.2f} s per member "
              f"[{roles}]; the fleet's own CPU {sum(own.values()):.2f} s "
              f"[{', '.join(f'{r} {s:.2f}' for r, s in own.items())}]; waited {tree.runqueue_wait_s:.1f} s for a core "
              f"(the kernel's count of the reaped workers' trees: {tree.reaped_children_cpu_s:.2f} s CPU)")
    print(f"bound from one member's parallelism: 2 members at once on {cores} cores run at most "
          f"{min(2.0, cores / u):.2f} x one: scaling <= min(1, C / (2 u)) = {min(1.0, cores / (2.0 * u)):.2f} of ideal")
    cpu2 = fleets[2].cpu_s
    print(f"bound from the 2-worker fleet's CPU ({cpu2:.1f} s on {cores} cores: wall >= {cpu2 / cores:.1f} s): "
          f"scaling <= min(1, T1 C / (2 CPU2)) = {min(1.0, t1 * cores / (2.0 * cpu2)):.2f} of ideal "
          f"(unclipped {t1 * cores / (2.0 * cpu2):.2f})")
    waited = sum(t.runqueue_wait_s for t in alone)
    print(f"the machine's other load: the members flown alone waited {waited / len(alone):.2f} s for a core per "
          f"member ({waited / cpu_alone:.2f} s per CPU second); on an idle machine that is near 0 and u is higher")


def _paper(order: tuple[str, ...] = ("one campaign", "--workers 2", "--workers 1")) -> None:
    """``tunnel-sim campaign --paper`` end to end: one campaign, and its angles on clusters of two and of one
    worker, with the CPU each took (every process's, from /proc) and the bound it puts on two cores."""
    walls: dict[str, float] = {}
    cpus: dict[str, float] = {}
    steps: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-fleet-paper-") as tmp:
        extras = {"one campaign": [], "--workers 2": ["--workers", "2"], "--workers 1": ["--workers", "1"]}
        for label in order:
            out = Path(tmp) / label.replace(" ", "_")
            tree = run_sampled([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--paper", "--no-replay",
                                "--out", str(out)] + extras[label], interval_s=0.2)
            walls[label], cpus[label] = tree.wall_s, tree.cpu_s
            try:
                steps[label] = json.loads((out / "summary.json").read_text())["timings_s"]
            except (OSError, ValueError):
                steps[label] = {}
            shown = ", ".join(f"{k} {v:.0f} s" for k, v in steps[label].items() if k in ("run", "analysis"))
            print(f"  campaign --paper, {label:<14} {walls[label]:7.1f} s (exit {tree.exit_code}), CPU "
                  f"{cpus[label]:.0f} s = {cpus[label] / walls[label]:.2f} cores [{shown}]")
    cores = os.cpu_count() or 1
    two = walls["--workers 2"]
    print(f"campaign --paper --workers 2 / --workers 1 = {two / walls['--workers 1']:.2f} (target <= 0.6); "
          f"/ one campaign = {two / walls['one campaign']:.2f}; load average {os.getloadavg()[0]:.2f}")
    print(f"  bound on {cores} cores: --workers 2 cannot take less than its CPU over the cores, "
          f"{cpus['--workers 2'] / cores:.0f} s: >= {cpus['--workers 2'] / cores / walls['--workers 1']:.2f} of "
          f"--workers 1 and >= {cpus['--workers 2'] / cores / walls['one campaign']:.2f} of one campaign (which "
          f"keeps {cpus['one campaign'] / walls['one campaign']:.2f} cores busy by itself)")


if __name__ == "__main__":
    main()
