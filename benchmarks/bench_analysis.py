"""Benchmark: analysing an hour-long campaign recording (issue 8's evidence).

Builds a synthetic campaign of the default rig (2 kHz accelerometer and strain, 20 Hz tunnel state): five
angles, 22 speeds from 10 to 52 m/s, dwells long enough to make the asked duration, LCO above a flutter speed,
a buffeted 27 Hz mode below. It is written as a wire-schema MCAP through the DAQ's offline recorder, then
timed: loading with :func:`daq.recording.reader.load_recording`, the per-dwell analysis, the flutter analysis (with the
subcritical damping fits) and the report with its figures. Printed as ratios of recorded time to wall time
(how many times faster than the recording's own duration each step runs).

Run from the repository root (the data generator is tests/support/)::

    python -m benchmarks.bench_analysis [--minutes 60] [--keep DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from analysis.calibration.factors import Calibration
from analysis.inputs.daq_input import load_recordings
from analysis.report.pipeline import analyse_dwells, analyse_flutter
from analysis.report.document import write_report
from tests.support.synthetic import DwellSpec, synthetic_sweep
from tests.support.synthetic_mcap import write_recording_mcap

H = 0.00239


def campaign_specs(total_s: float) -> list[DwellSpec]:
    alphas = (0.0, 1.0, 2.0, 3.0, 4.0)
    speeds = np.arange(10.0, 53.0, 2.0)
    dwell_s = max(10.0, total_s / (len(alphas) * len(speeds)))
    specs = []
    for alpha in alphas:
        u_f = 42.8 + 1.5 * alpha - 0.4 * alpha**2
        for u in speeds:
            a = 1.5 * H * (1 + alpha / 3) * np.sqrt((u - u_f) / 5.0) if u > u_f else 0.0
            lco = (a, 0.2 * a, 0.05 * a) if a else ()
            specs.append(DwellSpec(float(u), alpha, lco, 23.0, 27.0, max(0.002, 0.04 * (1 - u / u_f)), 0.05 * H,
                                   2.5 * alpha * H, dwell_s))
    return specs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="recording length, min (default 60)")
    parser.add_argument("--keep", default=None, help="directory to keep the recording and report in")
    args = parser.parse_args()
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_analysis_"))
    work.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    rec = synthetic_sweep(np.random.default_rng(0), campaign_specs(args.minutes * 60.0), sensitivity_v_per_mps=0.9)
    span_s = float(rec.accelerometer_v.times_s[-1] - rec.accelerometer_v.times_s[0])
    t1 = time.perf_counter()
    path = write_recording_mcap(rec, work / "campaign.mcap")
    t2 = time.perf_counter()
    print(f"synthetic campaign: {span_s / 60:.1f} min recorded, {path.stat().st_size / 1e6:.1f} MB "
          f"(generated in {t1 - t0:.1f} s, written in {t2 - t1:.1f} s)")

    cal = Calibration(0.9, 1e-4, 0.3, 1.0 / 40.0, 1e-4, 0.05, None)
    t = time.perf_counter()
    (loaded,) = load_recordings(path)
    t_load = time.perf_counter() - t
    t = time.perf_counter()
    dwells = analyse_dwells(loaded, cal)
    t_dwells = time.perf_counter() - t
    t = time.perf_counter()
    angles = analyse_flutter(dwells, 0.005)
    t_flutter = time.perf_counter() - t
    t = time.perf_counter()
    write_report(work / "report", dwells, angles, [loaded], cal)
    t_report = time.perf_counter() - t
    total = t_load + t_dwells + t_flutter + t_report

    print(f"{len(dwells)} dwells, {len(angles)} angles")
    print(f"{'step':<28} {'wall s':>8} {'recorded / wall':>16}")
    for name, dt in (("load (daq.recording.reader)", t_load), ("per-dwell analysis", t_dwells),
                     ("flutter onset + subcritical", t_flutter), ("report + 8 figures", t_report), ("total", total)):
        print(f"{name:<28} {dt:8.2f} {span_s / dt:16.0f}x")
    for a in angles:
        print(f"  alpha {a.alpha_deg:.0f} deg: onset {a.onset.onset_speed_mps} m/s, "
              f"subcritical {a.subcritical.speed_mps if a.subcritical.speed_mps is None else round(a.subcritical.speed_mps, 1)} m/s")
    print(f"files in {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
