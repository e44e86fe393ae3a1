"""Benchmark (issue 32): time and peak memory of ``analysis lco`` on recordings of different lengths.

For each length asked (default 20 and 60 minutes) a synthetic campaign of the default rig (2 kHz
accelerometer and strain, 20 Hz tunnel state; up to five angles x 22 speeds from 10 to 52 m/s, dwells of
at least 25 s) is written as a wire-schema MCAP through the DAQ's offline recorder, then ``analysis lco
--json`` runs on it in a child process whose peak resident set size is the kernel's high-water mark of that
child (``/usr/bin/time -f %M``). Printed in one run: wall time,
peak RSS, dwells analysed, and the ratios between the lengths (peak of the longest over the shortest: 1.0
means the peak does not depend on the recording's length).

Run from the repository root::

    python -m benchmarks.bench_analysis_memory [--minutes 20 60] [--keep DIR]

Targets of the issue: an hour in <= 10 s and <= 600 MB; 20 minutes in <= 400 MB.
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

import numpy as np

H = 0.00239
SPEEDS = np.arange(10.0, 53.0, 2.0)


def campaign_specs(total_s: float):
    """Dwells of a campaign lasting about ``total_s``: as many angles (<= 5) as dwells of >= 25 s allow."""
    from tests.support.synthetic import DwellSpec

    n_alpha = int(max(1, min(5, total_s // (len(SPEEDS) * 25.0))))
    dwell_s = total_s / (n_alpha * len(SPEEDS))
    specs = []
    for alpha in np.arange(n_alpha, dtype=float):
        u_f = 42.8 + 1.5 * alpha - 0.4 * alpha**2
        for u in SPEEDS:
            a = 1.5 * H * (1 + alpha / 3) * np.sqrt((u - u_f) / 5.0) if u > u_f else 0.0
            lco = (a, 0.2 * a, 0.05 * a) if a else ()
            specs.append(DwellSpec(float(u), float(alpha), lco, 23.0, 27.0, max(0.002, 0.04 * (1 - u / u_f)),
                                   0.05 * H, 2.5 * alpha * H, dwell_s))
    return specs


def write_campaign(minutes: float, out: Path) -> tuple[Path, Path]:
    """The recording and its calibration file (the synthetic rig's factors)."""
    from analysis.calibration.factors import Calibration
    from analysis.calibration.io import save_calibration
    from tests.support.synthetic import synthetic_sweep
    from tests.support.synthetic_mcap import write_recording_mcap

    rec = synthetic_sweep(np.random.default_rng(0), campaign_specs(minutes * 60.0), sensitivity_v_per_mps=0.9)
    path = write_recording_mcap(rec, out)
    cal = out.with_suffix(".cal.json")
    save_calibration(Calibration(0.9, 1e-4, 0.3, 1.0 / 40.0, 1e-4, 0.05, None), cal)
    return path, cal


def run_child(argv: list[str]) -> tuple[float, float, float, int, str]:
    """Wall time (s), CPU time (user + system, s), peak RSS (MB) of a child process, its exit status and its
    stdout.

    The peak is the child's own ``ru_maxrss`` as GNU time reports it (``/usr/bin/time -f %M``, KiB). The CPU
    time is the child's own too: on a machine shared with other work the wall time is longer, not the CPU time.
    """
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
        t = time.perf_counter()
        proc = subprocess.run(["/usr/bin/time", "-f", "%M %U %S", "-o", rss.name, *argv], capture_output=True,
                              text=True, env={**os.environ, "PYTHONPATH": os.getcwd()})
        wall = time.perf_counter() - t
        peak_kb, user_s, sys_s = (float(x) for x in Path(rss.name).read_text().strip().splitlines()[-1].split())
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
    return wall, user_s + sys_s, peak_kb / 1024.0, proc.returncode, proc.stdout


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[20.0, 60.0], help="recording lengths, min")
    parser.add_argument("--keep", default=None, help="directory to keep (and reuse) the recordings in")
    args = parser.parse_args()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_analysis_memory_"))
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for minutes in sorted(args.minutes):
        path = work / f"campaign-{minutes:g}min.mcap"
        cal = path.with_suffix(".cal.json")
        if not (path.is_file() and cal.is_file()):
            t = time.perf_counter()
            path, cal = write_campaign(minutes, path)
            print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB) in {time.perf_counter() - t:.1f} s", flush=True)
        wall, cpu, peak, code, out = run_child([sys.executable, "-m", "analysis.cli", "lco", str(path), "--calibration",
                                           str(cal), "--json"])
        doc = json.loads(out) if code == 0 else {"dwells": [], "skipped_dwells": []}
        specs = campaign_specs(minutes * 60.0)
        dwell_s = minutes * 60.0 / len(specs)
        rows.append((minutes, wall, cpu, peak, code, len(doc["dwells"]), len(doc["skipped_dwells"]), dwell_s))
    # the per-dwell peak follows a dwell's length, which differs a little between the campaigns
    print(f"{'recording':>10} {'wall s':>8} {'CPU s':>7} {'peak RSS MB':>12} {'status':>7} {'dwells':>7} {'skipped':>8} "
          f"{'dwell s':>8}")
    for minutes, wall, cpu, peak, code, n, k, dwell_s in rows:
        print(f"{minutes:8.0f} m {wall:8.2f} {cpu:7.2f} {peak:12.0f} {code:7d} {n:7d} {k:8d} {dwell_s:8.1f}")
    if len(rows) >= 2:
        (m0, w0, c0, p0, *_, d0), (m1, w1, c1, p1, *_, d1) = rows[0], rows[-1]
        print(f"ratios {m1:g} min / {m0:g} min: length {m1 / m0:.2f}x, wall {w1 / w0:.2f}x, CPU {c1 / c0:.2f}x, "
              f"peak RSS {p1 / p0:.2f}x (a dwell's length {d1 / d0:.2f}x)")
    print(f"load average (1, 5, 15 min) at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"recordings in {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
