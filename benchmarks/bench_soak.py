"""Soak benchmark (issue 32): node, recorder and monitor in real time; RSS slope of each process and the gaps.

The tunnel node (``tunnel-sim run``, real-time clock), the recorder (``daq record``) and the monitor
(``daq monitor --save``) run as separate processes over Zenoh on loopback for ``--minutes`` of wall time.
Every ``--sample-s`` the resident set size of each is read from ``/proc/<pid>/status`` (VmRSS, Linux);
after a warm-up (``--warmup-s``: imports, the structural model, the first Rerun buffers) a least-squares
line through the samples gives each process's RSS slope in MiB per minute. At the end the recording's gaps
(``daq info``: sequence numbers missing per topic) and the monitor's own (its ``--json`` summary) are
printed, and the file sizes: the live ``.rrd`` against the replay of the recording (``daq replay``) and the MCAP.

Targets of the issue: a 30-minute soak with every slope <= 0.5 MiB/min and 0 gaps; the live ``.rrd`` <= 1.2x
the replay's.

Usage (from the repository root)::

    python -m benchmarks.bench_soak [--minutes 30] [--sample-s 10] [--warmup-s 60] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def rss_mib(pid: int) -> float | None:
    """Resident set size of ``pid``, MiB (None once it has exited)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def slope_mib_per_min(t_s: np.ndarray, rss: np.ndarray) -> float:
    """Least-squares slope of RSS against time, MiB per minute (nan under 3 samples)."""
    if t_s.size < 3:
        return float("nan")
    return float(np.polyfit(t_s / 60.0, rss, 1)[0])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="wall-clock length of the soak, min (default 30)")
    parser.add_argument("--sample-s", type=float, default=10.0, help="RSS sampling interval, s (default 10)")
    parser.add_argument("--warmup-s", type=float, default=60.0, help="left out of the slope fit, s (default 60)")
    parser.add_argument("--keep", default=None, help="directory to keep the recording and the live .rrd in")
    args = parser.parse_args()
    if not (args.minutes > 0 and args.sample_s > 0 and args.warmup_s >= 0):
        parser.error("--minutes and --sample-s must be positive, --warmup-s >= 0")
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_soak_"))
    work.mkdir(parents=True, exist_ok=True)
    mcap, live = work / "soak.mcap", work / "soak-live.rrd"
    ep_rec, ep_mon = _endpoint(), _endpoint()
    duration_s = args.minutes * 60.0
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    procs: dict[str, subprocess.Popen] = {}
    logs = {name: open(work / f"{name}.log", "w") for name in ("recorder", "monitor", "node")}
    try:
        procs["recorder"] = subprocess.Popen([str(BIN / "daq"), "record", "--out", str(mcap), "--listen", ep_rec,
                                              "--force"], stdout=logs["recorder"], stderr=subprocess.STDOUT, env=env)
        procs["monitor"] = subprocess.Popen([str(BIN / "daq"), "monitor", "--save", str(live), "--force",
                                             "--zenoh-listen", ep_mon, "--json", "--exit-on-run-end",
                                             "--duration", str(duration_s + 300)],
                                            stdout=subprocess.PIPE, stderr=logs["monitor"], text=True, env=env)
        time.sleep(8.0)  # both subscribed before the node publishes (it also waits for a subscriber)
        procs["node"] = subprocess.Popen([str(BIN / "tunnel-sim"), "run", "--duration", str(duration_s), "--speed",
                                          "48", "--alpha", "1", "--seed", "5", "--listen", _endpoint(),
                                          "--connect", ep_rec, "--connect", ep_mon, "--wait-subscriber", "60"],
                                         stdout=logs["node"], stderr=subprocess.STDOUT, env=env)
        samples: dict[str, list[tuple[float, float]]] = {name: [] for name in procs}
        load: list[float] = []  # the machine's 1-minute load average at each sample (it may be shared)
        t0 = time.monotonic()
        while procs["node"].poll() is None and time.monotonic() - t0 < duration_s + 120:
            now = time.monotonic() - t0
            load.append(os.getloadavg()[0])
            for name, p in procs.items():
                r = rss_mib(p.pid)
                if r is not None:
                    samples[name].append((now, r))
            time.sleep(args.sample_s)
        node_code = procs["node"].wait(timeout=120)
        mon_out, _ = procs["monitor"].communicate(timeout=180)
        procs["recorder"].send_signal(signal.SIGINT)
        rec_code = procs["recorder"].wait(timeout=120)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    print(f"soak: {args.minutes:g} min of wall time, node exit {node_code}, recorder exit {rec_code}; load average "
          f"(1 min) over the soak: mean {np.mean(load):.2f}, max {np.max(load):.2f} on {os.cpu_count()} cores")
    print(f"{'process':<10} {'RSS start MiB':>14} {'RSS end MiB':>12} {'slope MiB/min':>14} {'samples':>8}")
    for name, rows in samples.items():
        a = np.array(rows) if rows else np.zeros((0, 2))
        fit = a[a[:, 0] >= args.warmup_s] if a.size else a
        slope = slope_mib_per_min(fit[:, 0], fit[:, 1]) if fit.size else float("nan")
        first = fit[0, 1] if fit.size else float("nan")
        last = fit[-1, 1] if fit.size else float("nan")
        print(f"{name:<10} {first:14.1f} {last:12.1f} {slope:14.3f} {len(fit):8d}")
    info = json.loads(subprocess.run([str(BIN / "daq"), "info", str(mcap), "--json"], capture_output=True,
                                     text=True, env=env).stdout or "{}")
    gaps = sum(g.get("missing", 0) for g in info.get("gaps", []))
    malformed = sum(b.get("count", 0) for b in info.get("malformed_blocks", []))
    try:
        runs = json.loads(mon_out)["runs"]
    except (ValueError, KeyError):
        runs = []
    mon_gaps = sum(len(r.get("gaps", [])) for r in runs)
    print(f"recording: {info.get('messages')} messages, {gaps} missing (gaps), {malformed} malformed blocks; "
          f"monitor: {mon_gaps} gap notes")
    if mcap.exists() and live.exists():
        from viewer.replay.convert import ReplayOptions, replay_to_rrd

        replayed = work / "soak-replay.rrd"  # the same run replayed from its recording (daq replay)
        replay_to_rrd(mcap, replayed, ReplayOptions(progress=False))
        a, b, m = live.stat().st_size, replayed.stat().st_size, mcap.stat().st_size
        print(f"sizes: MCAP {m / 1e6:.1f} MB, live .rrd {a / 1e6:.1f} MB, its replay {b / 1e6:.1f} MB: "
              f"live / replay = {a / b:.2f}x, live / MCAP = {a / m:.2f}x")
    print(f"files in {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
