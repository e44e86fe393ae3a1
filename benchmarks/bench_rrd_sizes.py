"""Benchmark (issue 32): the size of what the viewer writes, as ratios measured in one run.

1. The campaign's ``.rrd``: a campaign recording (default: the committed sample campaign,
   recordings/samples/alpha0-onset) replayed three ways: plain (``daq replay``, volts), with the calibration
   in volts and physical units (what the campaign wrote before), and as the campaign now does
   (``--calibration --physical-only``). Printed: MB per simulated second of each, and their ratios to the
   plain replay. Target: <= 0.08 MB per simulated second, and no larger than the plain replay.
2. The monitor's live ``.rrd`` against the replay of the same run: the tunnel node (``tunnel-sim run --fast``,
   ``--seconds`` simulated) recorded by ``daq record`` and watched by ``daq monitor --save`` at once, then the
   recording replayed (plain) with :func:`viewer.replay.convert.replay_to_rrd`. Printed: both sizes and the
   ratio. Target: live <= 1.2x the replay.

Usage (from the repository root)::

    python -m benchmarks.bench_rrd_sizes [--mcap FILE --calibration CAL.json --simulated-s S] [--seconds 20]
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

BIN = Path(sys.executable).parent
SAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "samples" / "alpha0-onset"


def _endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _simulated_s(mcap: Path) -> float:
    from daq.recording.reader import load_recording

    run = load_recording(mcap, include_truth=False).runs[0]
    t = [ch.t_s for ch in run.sensors.values() if ch.t_s.size]
    return float(max(x[-1] for x in t) - min(x[0] for x in t))


def campaign_sizes(mcap: Path, calibration: Path, work: Path) -> None:
    from analysis.calibration.io import load_calibration
    from viewer.replay.convert import ReplayOptions, replay_to_rrd

    cal = load_calibration(calibration)
    sim_s = _simulated_s(mcap)
    sizes = {}
    for label, opts in (("plain replay", {}), ("volts + physical (before)", {"calibration": cal}),
                        ("campaign now (--physical-only)", {"calibration": cal, "volts": False})):
        out = work / f"{label.split()[0]}.rrd"
        replay_to_rrd(mcap, out, ReplayOptions(progress=False, **opts))
        sizes[label] = out.stat().st_size / 1e6 / sim_s
    plain = sizes["plain replay"]
    print(f"campaign .rrd of {mcap} ({sim_s:.0f} s simulated):")
    for label, mb_s in sizes.items():
        print(f"  {label:<32} {mb_s:.4f} MB per simulated second   {mb_s / plain:.2f}x the plain replay")


def live_against_replay(seconds: float, work: Path) -> None:
    from viewer.replay.convert import ReplayOptions, replay_to_rrd

    ep_mon, ep_rec = _endpoint(), _endpoint()
    live, mcap = work / "live.rrd", work / "live-run.mcap"
    mon = subprocess.Popen([str(BIN / "daq"), "monitor", "--save", str(live), "--force", "--zenoh-listen", ep_mon,
                            "--json", "--exit-on-run-end", "--duration", "600"], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    rec = subprocess.Popen([str(BIN / "daq"), "record", "--out", str(mcap), "--force", "--listen", ep_rec],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node = None
    try:
        import time

        time.sleep(8.0)
        node = subprocess.run([str(BIN / "tunnel-sim"), "run", "--fast", "--duration", str(seconds), "--speed", "48",
                               "--alpha", "1", "--seed", "3", "--listen", _endpoint(), "--connect", ep_mon,
                               "--connect", ep_rec, "--wait-subscriber", "60"], capture_output=True, text=True,
                              timeout=900)
        out, _ = mon.communicate(timeout=300)
        rec.wait(timeout=120)
    finally:
        for p in (mon, rec):
            if p.poll() is None:
                p.kill()
                p.wait()
    if node.returncode != 0 or not live.exists() or not mcap.exists():
        print(f"live run failed (node exit {node.returncode}): {node.stderr[-500:]}")
        return
    replayed = work / "replayed.rrd"
    replay_to_rrd(mcap, replayed, ReplayOptions(progress=False))
    gaps = sum(len(r.get("gaps", [])) for r in json.loads(out).get("runs", [])) if out.strip() else None
    a, b = live.stat().st_size / 1e6, replayed.stat().st_size / 1e6
    print(f"live monitor .rrd {a:.2f} MB, replay of the same run {b:.2f} MB, MCAP {mcap.stat().st_size / 1e6:.2f} MB "
          f"({seconds:g} s simulated; monitor gap notes {gaps}): live / replay = {a / b:.2f}x, "
          f"live / MCAP = {a * 1e6 / mcap.stat().st_size:.2f}x")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mcap", default=str(SAMPLE / "recording.mcap"), help="a campaign recording")
    parser.add_argument("--calibration", default=str(SAMPLE / "calibration.json"), help="its calibration file")
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of the live run (default 20)")
    parser.add_argument("--no-live", action="store_true", help="skip the live monitor case")
    parser.add_argument("--keep", default=None, help="directory to keep the files in")
    args = parser.parse_args()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_rrd_sizes_"))
    work.mkdir(parents=True, exist_ok=True)
    campaign_sizes(Path(args.mcap), Path(args.calibration), work)
    if not args.no_live:
        live_against_replay(args.seconds, work)
    print(f"files in {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
