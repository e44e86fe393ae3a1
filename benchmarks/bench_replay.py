"""Replay benchmark: MCAP -> .rrd conversion time against the recording's size (prints ratios).

Recordings of the default rig's shape (2 kHz x 2 sensors in 0.1 s blocks, truth at 200 Hz x 10 modes, state
at 10 Hz; the test-fixture publisher's messages, tests/support/fixtures_publisher.py) of T and k*T simulated
seconds are written with the DAQ's offline recorder, then converted with ``viewer.replay.convert.replay_to_rrd``
(default options: mesh at 100 Hz on the default drawn mesh, deflection x5). Printed per size: file MB,
conversion wall time, simulated seconds converted per wall second, MB/s, .rrd MB per simulated second; and
the scaling ratio ``(t(kT) / t(T)) / (size(kT) / size(T))`` (1.0 = time proportional to size; the fixed
costs, the structural model load and the Rerun start, make it a little below 1 for short T).

Then, on the long recording, the default against the replay as it drew the plate before issue 15 (the
structural mesh, 196 vertices, ``mesh_divisions=0``) and against every truth sample drawn
(``--mesh-rate 200``): .rrd MB per simulated second and conversion speed (x real time), as ratios. Targets
(issue 15): at most 0.08 MB per simulated second and at least 100x real time with the default options.

``--mcap FILE`` instead measures a real recording (e.g. a campaign's recording.mcap, whose sensor noise and
turbulence compress worse than the fixture's sines), with and without ``--calibration CAL.json``, and prints
the .rrd's size per entity group: the sensor series are the floor (sample for sample; the channels share one
Rerun row per sample time, its row id, time and offset about 14 B compressed, plus each channel's value:
about 11 B per sample on a campaign's recording).

Usage (from the repository root): python -m benchmarks.bench_replay [--seconds 120] [--factor 5] [--keep DIR]
                                  python -m benchmarks.bench_replay --mcap FILE [--calibration CAL.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import tests.support.fixtures_publisher as fx
from daq import wire
from daq.recorder.recorder import Recorder, RecorderOptions
from viewer.replay.convert import ReplayOptions, replay_to_rrd

BLOCK_S = fx.BLOCK_SAMPLES / fx.SAMPLE_RATE_HZ


def write_recording(out: Path, sim_seconds: float) -> Path:
    rig, run_id = "default", "bench"
    rec = Recorder(None, RecorderOptions(out=out, rig=rig, force=True), log=lambda line: None)
    rec.start()
    info = wire.RunInfo(rig=rig, run_id=run_id, node="bench", config_toml="[instruments.daq]\nsample_rate_hz = 2000.0\n",
                        n_modes=fx.N_MODES, schema_version=wire.SCHEMA_VERSION)
    rec.write_sample(wire.run_key(rig), info.SerializeToString())
    for k in range(int(round(sim_seconds / BLOCK_S))):
        for key, msg in fx.block_messages(rig, run_id, k):
            rec.write_sample(key, msg.SerializeToString())
    rec.write_sample(wire.event_key(rig), wire.Event(rig=rig, run_id=run_id, sequence=0, t_s=sim_seconds,
                                                     kind=wire.EventKind.RUN_END, text="run end").SerializeToString())
    rec.stop()
    return out


_GROUPS = ("/sensors/**", "/truth/**", "/plate/mesh", "/plate/sensors", "/tunnel/**", "/events")


def measure_recording(mcap: Path, calibration: Path | None) -> int:
    """Convert a real recording (default options; and with the calibration, and the structural mesh)."""
    import os

    import rerun as rr

    variants = [("default", ReplayOptions(progress=False)),
                ("structural mesh (before issue 15)", ReplayOptions(progress=False, mesh_divisions=0))]
    if calibration is not None:
        from analysis.calibration.io import load_calibration

        variants.append(("--calibration", ReplayOptions(progress=False, calibration=load_calibration(calibration))))
    with tempfile.TemporaryDirectory() as tmp:
        rrd = Path(tmp) / "real.rrd"
        replay_to_rrd(mcap, rrd, ReplayOptions(progress=False))  # warm-up (model cache, imports)
        print(f"{mcap} ({mcap.stat().st_size / 1e6:.1f} MB)")
        print(f"{'variant':<36} {'sim s':>8} {'rrd MB/sim s':>13} {'x real time':>12}")
        for label, opts in variants:
            t0 = time.perf_counter()
            summary = replay_to_rrd(mcap, rrd, opts)
            wall = time.perf_counter() - t0
            # simulated time converted: the truth channel's samples times its period (nan without a truth channel)
            sim_s = (summary.truth_samples * summary.truth_sample_period_s if summary.truth_sample_period_s
                     else float("nan"))
            print(f"{label:<36} {sim_s:8.0f} {rrd.stat().st_size / 1e6 / sim_s:13.4f} {sim_s / wall:12.1f}")
            if label == "default":
                part = Path(tmp) / "part.rrd"
                for group in _GROUPS:
                    rr.chunk.RrdReader(str(rrd)).stream().filter(content=group).write_rrd(
                        str(part), application_id="bench", recording_id="part")
                    print(f"    {group:<32} {os.path.getsize(part) / 1e6 / sim_s:13.4f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=120.0, help="simulated seconds of the small recording")
    p.add_argument("--factor", type=int, default=5, help="the large recording is FACTOR times longer")
    p.add_argument("--keep", type=Path, default=None, help="keep the files in this directory")
    p.add_argument("--mcap", type=Path, default=None, help="measure this recording instead of the generated ones")
    p.add_argument("--calibration", type=Path, default=None, help="with --mcap: also convert with this calibration")
    a = p.parse_args(argv)
    if a.mcap is not None:
        return measure_recording(a.mcap, a.calibration)
    with tempfile.TemporaryDirectory() as tmp:
        d = a.keep or Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        # warm-up: imports, the structural model cache, Rerun's start-up (not counted)
        replay_to_rrd(write_recording(d / "warm.mcap", 1.0), d / "warm.rrd", ReplayOptions(progress=False))
        rows = []
        for seconds in (a.seconds, a.seconds * a.factor):
            mcap = write_recording(d / f"rec-{seconds:g}s.mcap", seconds)
            rrd = d / f"rec-{seconds:g}s.rrd"
            t0 = time.perf_counter()
            summary = replay_to_rrd(mcap, rrd, ReplayOptions(progress=False))
            wall = time.perf_counter() - t0
            mb = mcap.stat().st_size / 1e6
            rows.append((seconds, mb, wall, rrd.stat().st_size / 1e6, summary.mesh_frames))
        print(f"{'sim s':>8} {'MCAP MB':>8} {'wall s':>8} {'sim s/wall s':>13} {'MB/s':>7} {'rrd MB/sim s':>13} "
              f"{'mesh frames':>12}")
        for seconds, mb, wall, rrd_mb, frames in rows:
            print(f"{seconds:8.0f} {mb:8.2f} {wall:8.2f} {seconds / wall:13.1f} {mb / wall:7.2f} "
                  f"{rrd_mb / seconds:13.3f} {frames:12d}")
        (s0, mb0, w0, *_), (s1, mb1, w1, *_) = rows
        print(f"scaling ratio (time ratio / size ratio): {(w1 / w0) / (mb1 / mb0):.2f} (1.0 = proportional)")
        print(f"one hour of this rig would convert in about {3600 / (s1 / w1):.0f} s "
              f"({(s1 / w1):.1f}x faster than real time)")
        mcap = d / f"rec-{s1:g}s.mcap"
        variants = [("default (100 Hz, drawn mesh)", ReplayOptions(progress=False)),
                    ("structural mesh (before issue 15)", ReplayOptions(progress=False, mesh_divisions=0)),
                    ("--mesh-rate 200", ReplayOptions(progress=False, mesh_rate_hz=200.0))]
        results = []
        for label, opts in variants:
            rrd = d / "variant.rrd"
            t0 = time.perf_counter()
            summary = replay_to_rrd(mcap, rrd, opts)
            wall = time.perf_counter() - t0
            results.append((label, rrd.stat().st_size / 1e6 / s1, s1 / wall, summary.mesh_vertices))
        print(f"\n{'on ' + format(s1, 'g') + ' sim s':<36} {'rrd MB/sim s':>13} {'x real time':>12} {'vertices':>9}")
        for label, mbps, speed, nv in results:
            print(f"{label:<36} {mbps:13.4f} {speed:12.1f} {nv:9d}")
        base = results[0]
        for label, mbps, speed, _nv in results[1:]:
            print(f"default vs {label}: size ratio {base[1] / mbps:.2f}, speed ratio {base[2] / speed:.2f}")
        print(f"targets: rrd <= 0.08 MB/sim s: {'met' if base[1] <= 0.08 else 'NOT met'} ({base[1]:.4f}); "
              f">= 100x real time: {'met' if base[2] >= 100 else 'NOT met'} ({base[2]:.0f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
