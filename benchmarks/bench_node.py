"""Benchmark of the tunnel node: real-time margin at 52.2 m/s while a subscriber in another process reads
everything, and the fast-mode real-time factor against the aeroelastic core's own, measured in one run.

Prints ratios (simulated time / wall time), the node's real-time factor over the dwell (fan settled) divided
by the core's (the same model marched alone at the same speed and angle, nonlinear, same process, measured
just before the node), the p99 compute per block as a fraction of the block in the real-time run, and the
lateness distribution; the subscriber checks that every sequence number arrived (the node publishes with DROP
over a 1 MB queue per link: a missing sequence means this subscriber fell that far behind). Targets (issue 15): node/core >= 0.8 (full lattice), node ROM >= 150x, p99 compute < 25 %.

The fast runs also print the core fed the node's own gust wash and the rig simulation alone (no Zenoh, its
turbulence pages computed ahead on a second thread as in the node), and split the rig's time per block into
the march, the turbulence (the field's samples and any wait for a page) and the rest, timed in the same
blocks. This machine's speed drifts by tens of per cent over seconds: run
it a few times and quote medians.

    python -m benchmarks.bench_node                 # 30 s real time (full) + 40 s fast, full and ROM
    python -m benchmarks.bench_node --duration 0 --models rom
    python -m benchmarks.bench_node --duration 0 --repeats 5   # the medians of five interleaved measurements
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

SUBSCRIBER = textwrap.dedent("""
    import json, sys, time, zenoh
    from daq import wire
    from daq.wire.session import open_session, zenoh_config
    ep, rig = sys.argv[1], sys.argv[2]
    s = open_session(zenoh_config(connect=[ep]))
    seqs, nbytes, done = {}, [0], [False]
    def on(sample):
        key = str(sample.key_expr); data = sample.payload.to_bytes(); nbytes[0] += len(data)
        msg = wire.decode(wire.message_class_for_key(key), data)
        seqs.setdefault(key, []).append(getattr(msg, "sequence", 0))
        if key.endswith("/event") and msg.kind == wire.EventKind.RUN_END:
            done[0] = True
    sub = s.declare_subscriber(f"vwt/{rig}/**", on)
    print("ready", flush=True)
    t_end = time.time() + float(sys.argv[3])
    while not done[0] and time.time() < t_end:
        time.sleep(0.05)
    time.sleep(0.3)
    gaps = {k: sum(1 for a, b in zip(v, v[1:]) if b != a + 1) for k, v in seqs.items() if not k.endswith("/run")}
    print(json.dumps({"messages": {k: len(v) for k, v in seqs.items()}, "gaps": gaps, "bytes": nbytes[0],
                      "run_end": done[0]}), flush=True)
    s.close()
""")


def run_once(setup, fast: bool, duration_s: float, speed_mps: float, alpha_deg: float, model: str) -> dict:
    from daq.wire.session import open_session, zenoh_config
    from tests.support.fixtures_publisher import free_tcp_endpoint
    from tunnel_sim.node.commands import parse_script
    from tunnel_sim.node.node import TunnelNode
    from tunnel_sim.rig.simulation import RigSimulation

    ep, rig = free_tcp_endpoint(), "bench"
    session = open_session(zenoh_config(listen=[ep]))
    sim = RigSimulation(setup, seed=1, aero_model=model)
    script = parse_script([{"t_s": 0.0, "action": "set_alpha", "alpha_deg": alpha_deg},
                           {"t_s": 0.0, "action": "set_speed", "speed_mps": speed_mps}, {"t_s": 0.0, "action": "start"}])
    node = TunnelNode(session, sim, rig=rig, fast=fast, duration_s=duration_s, script=script, wait_subscriber_s=20.0)
    sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, ep, rig, str(duration_s * 3 + 60)], cwd=REPO,
                           stdout=subprocess.PIPE, text=True)
    assert sub.stdout.readline().strip() == "ready"
    times, tips, walls, cpus = [], [], [], []

    def on_block(out):
        walls.append(time.perf_counter())
        cpus.append(time.thread_time())  # the node's own thread: robust to other load on a shared machine
        times.append(out.t0_s)
        tips.append(np.abs(out.truth.tip_deflection_m).max())

    summary = node.run(on_block=on_block)
    out, _ = sub.communicate(timeout=duration_s * 3 + 120)
    node.close()
    session.close()
    summary["subscriber"] = json.loads(out.strip().splitlines()[-1])
    summary["lateness_ms"] = np.asarray(node.clock.lateness_s) * 1e3
    summary["block_t0_s"] = np.asarray(times)
    summary["block_wall_s"] = np.asarray(walls)
    summary["block_cpu_s"] = np.asarray(cpus)
    summary["compute_s"] = np.asarray(node.clock.compute_s)
    summary["tip_max_over_h"] = np.asarray(tips) / setup.cfg.material.thickness_m
    return summary


def describe(name: str, s: dict, settle_s: float) -> None:
    sub = s["subscriber"]
    total = sum(v for k, v in sub["messages"].items() if "/sensor/" in k)
    print(f"{name}: {s['sim_time_s']:.1f} s simulated in {s['wall_time_s']:.1f} s wall: "
          f"real-time factor {s['real_time_factor']:.2f}; subscriber got {total} sensor blocks, "
          f"{sub['bytes'] / 1e6:.1f} MB, gaps {sum(sub['gaps'].values())}, run end {sub['run_end']}")
    if s["clock"]["mode"] == "real_time":
        late = s["lateness_ms"]
        t0 = s["block_t0_s"]
        for label, sel in (("whole run", np.ones(late.size, bool)), (f"after the fan settles (t >= {settle_s:g} s)", t0 >= settle_s)):
            x = late[sel]
            if x.size == 0:
                continue
            pct = " ".join(f"p{p}={np.percentile(x, p):.1f}" for p in (50, 90, 99))
            print(f"  lateness ({label}, {x.size} blocks): overruns {int(np.sum(x > 0))} ({100 * np.mean(x > 0):.1f} %), "
                  f"{pct} max={x.max():.1f} ms")
    comp, t0 = s["compute_s"], s["block_t0_s"]
    dwell = t0 >= settle_s
    block_s = t0[1] - t0[0] if t0.size > 1 else 0.1
    print(f"  compute per {block_s:g} s block: mean {1e3 * comp.mean():.1f} ms (ramp and dwell), "
          + (f"dwell {1e3 * comp[dwell].mean():.1f} ms -> compute-bound real-time factor at the dwell "
             f"{block_s / comp[dwell].mean():.1f}" if dwell.any() else "no dwell"))
    tip = s["tip_max_over_h"]
    print(f"  |tip| max over the last second: {tip[-10:].max():.2f} h")


def core_rtf(setup, model: str, speed_mps: float, alpha_deg: float, sim_s: float, gust: bool = False) -> tuple[float, float]:
    """Real-time factors (wall, thread CPU) of the aeroelastic core alone: nonlinear march at one speed.

    ``gust=False``: still air, the issue's yardstick (``tunnel-sim lco``), one march. ``gust=True``: the same
    march fed the wash rows the node flies (the rig's own turbulence at that speed, generated before the
    clock starts), in the node's chunks of one DAQ block's steps with the input carried across them as the
    stepper does, so the ratio to it charges the rig only for what is not the aeroelastic march.
    """
    from tunnel_sim.aeroelastic import MarchState, march
    from tunnel_sim.aeroelastic.marchers.stepper import AeroelasticStepper
    from tunnel_sim.rig.simulation import RigSimulation

    m = setup.model(model)
    system = m.at_speed(speed_mps)
    alpha = np.radians(alpha_deg)
    x0 = MarchState.at_rest(m.aero.n_states, m.n_modes)  # from rest, the transient included (as bench_aeroelastic)
    n = int(sim_s / system.dt_s)
    w = np.atleast_2d(system.w_ext(alpha))
    if gust:
        rig = RigSimulation(setup, seed=1, aero_model=model)
        turb = setup.cfg.tunnel.turbulence
        scale = turb.intensity * speed_mps
        gw = rig.gust_probe.normalised_block("vertical", n, scale) if turb.vertical else None
        gu = rig.gust_probe.normalised_block("streamwise", n, scale) if turb.streamwise else None
        w = AeroelasticStepper(m, setup.cfg.tunnel.speed_min_running_mps, 0.02).external_input(system, alpha, n, gw, gu)
    march(system, x0, 10, w[:10] if w.shape[0] > 1 else w)  # compile / warm up
    daq = setup.cfg.instruments.daq
    chunk = int(math.ceil(daq.block_samples / daq.sample_rate_hz / system.dt_s - 1e-9))
    t0, c0 = time.perf_counter(), time.thread_time()
    if gust:
        state, w_prev = x0, w[0]
        for k0 in range(0, n, chunk):
            rows = w[k0 : k0 + chunk]
            state = march(system, state, rows.shape[0], rows, w_ext_prev=w_prev).state
            w_prev = rows[-1]
    else:
        march(system, x0, n, w)
    sim = n * system.dt_s
    return sim / (time.perf_counter() - t0), sim / (time.thread_time() - c0)


def rig_rtf(setup, model: str, speed_mps: float, alpha_deg: float, sim_s: float, settle_s: float) -> dict:
    """The rig simulation alone (no Zenoh) over the dwell: real-time factor and its time per block split into
    the aeroelastic march (``stepper.advance``), the turbulence (the gust probe's blocks: the field's samples
    and any wait for a page, its pages computed ahead on a second thread as the node does) and the rest of the
    rig, all timed in the same blocks (robust to the machine's drift)."""
    from concurrent.futures import ThreadPoolExecutor

    from tunnel_sim.rig.simulation import RigSimulation

    with ThreadPoolExecutor(max_workers=1) as pages:
        sim = RigSimulation(setup, seed=1, aero_model=model)
        sim.prefetch_turbulence_with(pages)
        return _timed_dwell(sim, speed_mps, alpha_deg, sim_s, settle_s)


def _timed_dwell(sim, speed_mps: float, alpha_deg: float, sim_s: float, settle_s: float) -> dict:
    """:func:`rig_rtf`'s dwell on a built rig."""
    sim.warm_up()
    sim.set_alpha(alpha_deg)
    while sim.mount_moving:  # the mount turns with the tunnel off, then the fan starts
        sim.step_block()
    sim.set_speed(speed_mps)
    sim.start()
    while sim.time_s < settle_s:
        sim.step_block()
    spent = {"march": 0.0, "turbulence": 0.0}

    def timed(name, fn):
        def wrapper(*args, **kwargs):
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[name] += time.perf_counter() - t
        return wrapper

    sim.stepper.advance = timed("march", sim.stepper.advance)
    sim.gust_probe.normalised_block = timed("turbulence", sim.gust_probe.normalised_block)
    t_sim0, t0 = sim.time_s, time.perf_counter()
    blocks = 0
    while sim.time_s < sim_s:
        sim.step_block()
        blocks += 1
    wall = time.perf_counter() - t0
    return {"rtf": (sim.time_s - t_sim0) / wall, "block_ms": 1e3 * wall / blocks,
            "march_ms": 1e3 * spent["march"] / blocks, "turbulence_ms": 1e3 * spent["turbulence"] / blocks}


def dwell_rtf(s: dict, settle_s: float) -> tuple[float, float]:
    """Node real-time factors (wall, thread CPU) over the blocks after the fan settled, between callbacks."""
    t0, wall, cpu = s["block_t0_s"], s["block_wall_s"], s["block_cpu_s"]
    sel = np.flatnonzero(t0 >= settle_s)
    if sel.size < 2:
        return float("nan"), float("nan")
    sim = t0[sel[-1]] - t0[sel[0]]
    return float(sim / (wall[sel[-1]] - wall[sel[0]])), float(sim / (cpu[sel[-1]] - cpu[sel[0]]))


def measure_fast(setup, model: str, a, settle_s: float, quiet: bool = False) -> dict:
    """One fast-mode measurement of ``model``: the cores (still air, and fed the node's gust) just before and
    after the node, the node over Zenoh, and the rig alone; real-time factors over the dwell."""
    core_s = min(a.fast_duration, 20.0)
    core = core_rtf(setup, model, a.speed, a.alpha, core_s)
    core_gust = core_rtf(setup, model, a.speed, a.alpha, core_s, gust=True)
    s = run_once(setup, True, a.fast_duration, a.speed, a.alpha, model)
    if not quiet:
        describe(f"fast ({model})", s, settle_s)
    node_w, node_c = dwell_rtf(s, settle_s)
    rig = rig_rtf(setup, model, a.speed, a.alpha, a.fast_duration, settle_s)
    core_after = core_rtf(setup, model, a.speed, a.alpha, core_s)
    core_gust_after = core_rtf(setup, model, a.speed, a.alpha, core_s, gust=True)
    dwell = s["block_t0_s"] >= settle_s
    wall = np.diff(s["block_wall_s"])[dwell[1:]]
    step = s["compute_s"][1:][dwell[1:]]
    return {"model": model, "node": node_w, "node_cpu": node_c, "core": 0.5 * (core[0] + core_after[0]),
            "core_cpu": 0.5 * (core[1] + core_after[1]), "core_gust": 0.5 * (core_gust[0] + core_gust_after[0]),
            "rig": rig, "whole": s["real_time_factor"],
            "publish_ms": 1e3 * float(wall.mean() - step.mean()) if wall.size else float("nan")}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0, help="real-time run (full lattice), simulated s (default 30)")
    p.add_argument("--fast-duration", type=float, default=40.0, help="fast runs, simulated s (default 40)")
    p.add_argument("--speed", type=float, default=52.2)
    p.add_argument("--alpha", type=float, default=3.0)
    p.add_argument("--models", default="full,rom", help="models of the fast runs (default full,rom)")
    p.add_argument("--realtime-model", choices=("full", "rom"), default="full")
    p.add_argument("--repeats", type=int, default=1, help="fast measurements per model, interleaved (default 1); "
                   "with more, the medians are printed too")
    a = p.parse_args()
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="blas"):  # as ``tunnel-sim`` runs the node (tunnel_sim.cli.main)
        return _run(a)


def _run(a: argparse.Namespace) -> int:
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.config import SimConfig

    cfg = SimConfig()
    t = time.perf_counter()
    setup = build_setup(cfg)
    print(f"setup built in {time.perf_counter() - t:.1f} s; {a.speed:g} m/s, alpha {a.alpha:g} deg, "
          f"fan tau {cfg.tunnel.fan_time_constant_s:g} s, speed quantum {cfg.node.speed_quantum_mps:g} m/s")
    settle = 7.5 * cfg.tunnel.fan_time_constant_s  # within half a speed quantum of the set point
    block_s = cfg.instruments.daq.block_samples / cfg.instruments.daq.sample_rate_hz
    if a.duration > 0:
        s = run_once(setup, False, a.duration, a.speed, a.alpha, a.realtime_model)
        describe(f"real-time ({a.realtime_model})", s, settle)
        comp = s["compute_s"]
        p99 = float(np.percentile(comp, 99))
        cpu = np.diff(s["block_cpu_s"])  # the node thread's CPU per block (step + publish), load-independent
        print(f"  REAL-TIME MARGIN: p99 compute per block {1e3 * p99:.1f} ms wall = {p99 / block_s:.3f} of the "
              f"{block_s * 1e3:g} ms block (target < 0.25); max {comp.max() / block_s:.3f}; the node thread's CPU "
              f"per block (step + publish): p99 {np.percentile(cpu, 99) / block_s:.3f}, max {cpu.max() / block_s:.3f}")
    rows = []
    for repeat in range(a.repeats):
        for model in [m.strip() for m in a.models.split(",") if m.strip()]:
            rows.append(measure_fast(setup, model, a, settle, quiet=repeat > 0))
    if rows:
        print(f"{'model':>6} {'node RTF':>9} {'core RTF':>9} {'node/core':>10} | {'core+gust':>9} {'node/core+gust':>14} "
              f"| {'rig alone':>9} {'node/rig':>9} | {'node CPU/core CPU':>17} | {'publish+loop ms':>15}")
        for r in rows:
            print(f"{r['model']:>6} {r['node']:9.1f} {r['core']:9.1f} {r['node'] / r['core']:10.2f} | {r['core_gust']:9.1f} "
                  f"{r['node'] / r['core_gust']:14.2f} | {r['rig']['rtf']:9.1f} {r['node'] / r['rig']['rtf']:9.2f} | "
                  f"{r['node_cpu'] / r['core_cpu']:17.2f} | {r['publish_ms']:15.2f}")
        print("node: the dwell (fan settled), gust on, through Zenoh to a subscriber in another process; core: the same"
              " model marched alone in still air (the issue's yardstick); core+gust: that march fed the node's own gust"
              " wash in the node's chunks (the aerodynamic cost of the turbulence, not the rig's); rig alone: "
              "RigSimulation.step_block without Zenoh over the same dwell. Cores: mean of a run before and after the "
              "node's. CPU: simulated s per CPU s of the stepping thread. publish+loop: the node's wall per dwell block"
              " beyond its step (building, encoding and putting the messages, the command poll). Targets: node/core >= "
              "0.8 (full); node RTF >= 150 (rom)")
        if a.repeats > 1:
            for model in dict.fromkeys(r["model"] for r in rows):
                mine = [r for r in rows if r["model"] == model]
                med = lambda f: float(np.median([f(r) for r in mine]))  # noqa: E731
                print(f"  {model}, median of {len(mine)} repeats: node RTF {med(lambda r: r['node']):.1f}, node/core "
                      f"{med(lambda r: r['node'] / r['core']):.2f}, node/core+gust {med(lambda r: r['node'] / r['core_gust']):.2f}, "
                      f"node/rig {med(lambda r: r['node'] / r['rig']['rtf']):.2f}; ceiling core+gust/core "
                      f"{med(lambda r: r['core_gust'] / r['core']):.2f} (node/core with a rig and publishing that cost "
                      "nothing)")
        for r in rows[:len(rows) // a.repeats]:
            rig = r["rig"]
            rest = rig["block_ms"] - rig["march_ms"] - rig["turbulence_ms"]
            print(f"  {r['model']}, rig alone, per {1e3 * block_s:g} ms block (timed in the same blocks): march "
                  f"{rig['march_ms']:.2f} ms (of which the gust's wash about {1 - r['core_gust'] / r['core']:.0%}: the two "
                  f"cores' ratio), turbulence (pages ahead on a second thread) {rig['turbulence_ms']:.2f}, the rest of the "
                  f"rig (resampling, instruments, protection, bookkeeping) {rest:.2f} = {rig['block_ms']:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
