"""Live-monitor benchmark: latency from the node's publication to the monitor's log call, and how far behind
the monitor falls when the rig publishes faster than real time (prints the numbers and the ratios).

Cases, each a publisher process on loopback connecting to an in-process :class:`viewer.monitor.live.Monitor` (its own
Zenoh session, writing an .rrd as ``daq monitor --save`` does):

1. the tunnel node in real time (``tunnel-sim run``, 0.1 s blocks, paced by the wall clock): the issue's
   target is a latency under 200 ms;
2. the test-fixture publisher (the default rig's shape: 2 x 2 kHz sensors, truth 200 Hz x 10 modes,
   tests/support/fixtures_publisher.py) pacing 0.1 s blocks every 0.01 s, i.e. about 10x real time;
3. the tunnel node in fast mode (as fast as it runs on this machine; its real-time factor is printed).

Latency is measured per sensor block: the wall time of the monitor's ``send_columns`` of its samples minus
the Zenoh timestamp the node gave the sample (same clock on loopback). "Behind" is the largest latency, in
wall seconds and in simulated seconds (latency x the publisher's real-time factor); gaps are samples the
monitor's ring buffers dropped (they never slow the node) and skipped frames are plate frames not drawn
because they arrived too late.

Usage (from the repository root): python -m benchmarks.bench_monitor [--seconds 10] [--fast-seconds 60]
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def run_case(label: str, argv_for, sim_seconds: float, tmp: Path) -> dict:
    """Monitor one publisher run; ``argv_for(endpoint)`` is the publisher's command line."""
    import rerun as rr

    from viewer.monitor.live import Monitor, MonitorOptions, warm_up
    from daq.wire.session import open_session, zenoh_config

    warm_up()
    ep = _endpoint()
    session = open_session(zenoh_config(listen=[ep]))
    rrd = tmp / f"{label.split()[0]}.rrd"
    monitor = Monitor(session, MonitorOptions(), lambda i: [rr.FileSink(str(rrd))], log=lambda line: None)
    monitor.start()
    pub = subprocess.Popen(argv_for(ep), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = None
    try:
        t_end = time.monotonic() + 600
        while time.monotonic() < t_end:
            monitor.poll()
            if t0 is None and monitor.runs:
                t0 = time.monotonic()
            if monitor.runs and all(r.ended for r in monitor.runs):
                break
            time.sleep(0.002)
        wall = time.monotonic() - (t0 or time.monotonic())
        runs = monitor.stop()
        out, err = pub.communicate(timeout=120)
    finally:
        if pub.poll() is None:
            pub.kill()
        session.close()
    if not runs:
        raise RuntimeError(f"{label}: the monitor saw no run; publisher said: {err[-1000:]}")
    run = runs[0]
    rtf = None
    for line in out.splitlines():
        try:
            doc = json.loads(line)
        except ValueError:
            continue
        if isinstance(doc, dict) and doc.get("real_time_factor"):
            rtf = float(doc["real_time_factor"])
    if rtf is None:
        rtf = sim_seconds / wall if wall > 0 else float("nan")
    lat = run.latency_stats()
    return {"label": label, "rtf": rtf, "samples": sum(run.summary.sensor_samples.values()),
            "median_ms": 1e3 * lat["median_s"], "p95_ms": 1e3 * lat["p95_s"], "max_ms": 1e3 * lat["max_s"],
            "behind_sim_s": lat["max_s"] * rtf, "gaps": len(run.summary.gaps), "skipped": run.frames_skipped,
            "frames": run.summary.mesh_frames}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="simulated = wall seconds of the real-time run")
    p.add_argument("--fast-seconds", type=float, default=60.0, help="simulated seconds of the 10x and fast runs")
    a = p.parse_args(argv)
    def node() -> list[str]:
        return [str(BIN / "tunnel-sim"), "run", "--speed", "48", "--alpha", "1", "--seed", "3", "--wait-subscriber",
                "60", "--listen", _endpoint()]

    blocks = int(round(a.fast_seconds / 0.1))
    cases = [
        ("real-time node", lambda ep: node() + ["--duration", str(a.seconds), "--connect", ep], a.seconds),
        ("fixture 10x", lambda ep: [sys.executable, "-m", "tests.support.fixtures_publisher", "--connect", ep,
                                    "--blocks", str(blocks), "--period", "0.01", "--wait-subscriber", "60",
                                    "--wait-gone", "0"], a.fast_seconds),
        ("fast node", lambda ep: node() + ["--fast", "--duration", str(a.fast_seconds), "--connect", ep], a.fast_seconds),
    ]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, argv_for, seconds in cases:
            rows.append(run_case(label, argv_for, seconds, Path(tmp)))
    print(f"{'publisher':<16} {'x real time':>11} {'samples':>8} {'lat median ms':>14} {'p95 ms':>8} {'max ms':>8} "
          f"{'behind sim s':>13} {'gaps':>5} {'frames':>7} {'skipped':>8}")
    for r in rows:
        print(f"{r['label']:<16} {r['rtf']:11.2f} {r['samples']:8d} {r['median_ms']:14.1f} {r['p95_ms']:8.1f} "
              f"{r['max_ms']:8.1f} {r['behind_sim_s']:13.3f} {r['gaps']:5d} {r['frames']:7d} {r['skipped']:8d}")
    rt, ten = rows[0], rows[1]
    print(f"real time: p95 latency / 200 ms target = {rt['p95_ms'] / 200:.2f} "
          f"({'met' if rt['max_ms'] < 200 else 'max over target'}: max {rt['max_ms']:.0f} ms)")
    print(f"at {ten['rtf']:.1f}x real time the monitor is at most {ten['max_ms'] / 1e3:.3f} s (wall) behind, "
          f"{ten['behind_sim_s']:.2f} s of simulation; median latency ratio 10x / real time = "
          f"{ten['median_ms'] / rt['median_ms']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
