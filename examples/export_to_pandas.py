"""Every calibrated sample of the sample recording as a pandas DataFrame; one dwell plotted.

Needs pandas (``pip install ".[data]"``). Writes ``dwell.png`` and ``sample.csv`` (the same table as
``analysis export --format csv``) into the current directory. A few seconds::

    python export_to_pandas.py
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from analysis import export_table, load_calibration, open_recording  # noqa: E402

SAMPLE = Path(__file__).resolve().parent.parent / "recordings" / "samples" / "alpha0-onset"

rec = open_recording(SAMPLE / "recording.mcap")
cal = load_calibration(SAMPLE / "calibration.json")
df = rec.to_pandas(cal)  # one row per sample; units in df.attrs["units"], run ids in df.attrs["run_ids"]
units = df.attrs["units"]
print(f"{len(df)} samples of run(s) {df.attrs['run_ids']}; columns and units:")
print(", ".join(f"{c} [{units[c] or '-'}]" for c in df.columns))

# the last dwell (the highest speed): the calibrated accelerometer velocity and the strain's tip deflection
last = df["dwell"].max()
dwell = df[df["dwell"] == last]
print(f"dwell {last}: {dwell['speed_set_mps'].iloc[0]:g} m/s at {dwell['alpha_deg'].iloc[0]:g} deg, "
      f"{len(dwell)} samples, accelerometer velocity RMS {dwell['accelerometer_velocity_mps'].std():.3g} m/s")
first_s = dwell[dwell["time_s"] < dwell["time_s"].iloc[0] + 0.5]
fig, (a, b) = plt.subplots(2, 1, sharex=True)
a.plot(first_s["time_s"], first_s["accelerometer_velocity_mps"], lw=0.8)
a.set_ylabel(f"velocity at the accelerometer ({units['accelerometer_velocity_mps']})")
b.plot(first_s["time_s"], 1e3 * first_s["strain_tip_deflection_m"], lw=0.8)
b.set_ylabel("strain: tip deflection (mm)")
b.set_xlabel(f"time ({units['time_s']})")
fig.savefig("dwell.png", dpi=100, bbox_inches="tight")
export_table(rec.table(cal), "csv", "sample.csv")
print("wrote dwell.png and sample.csv")
