"""Theory beside experiment, like with like: the sample recording's LCO at the accelerometer against the model's
LCO at the same point, with the configuration and the aerodynamic model the recording was made with.

Both sides are the displacement amplitude / h at the accelerometer's position (from the recording's RunInfo),
not at the tip; the model is rebuilt from the configuration recorded in the file. About 30 s::

    python theory_vs_experiment.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis import analyse_dwells, load_calibration, open_recording
from tunnel_sim import build_setup, config_from_dict, flutter_record, simulate_lco

SAMPLE = Path(__file__).resolve().parent.parent / "recordings" / "samples" / "alpha0-onset"

run = open_recording(SAMPLE / "recording.mcap").run()
cal = load_calibration(SAMPLE / "calibration.json")
dwells = [d for d in analyse_dwells(run, cal) if d.metrics.is_lco]

cfg = config_from_dict(run.config)  # the configuration the node ran, as recorded
model_name = run.run_info["aero_model"]  # "rom" or "full": the aerodynamics the node ran
setup = build_setup(cfg)
model = setup.model(model_name)
x_m, y_m = run.accelerometer_position_m
point = np.array([x_m, y_m])
h = cfg.material.thickness_m

flutter = flutter_record(setup, alpha_deg=0.0, aero_model=model_name)
print(f"model flutter speed at 0 deg ({model_name}): {flutter.flutter_speed_mps:.2f} m/s")
print(f"accelerometer at ({x_m:g}, {y_m:g}) m; amplitude / h there (half peak-to-peak), measured and model")
print(" U (m/s)  measured  model  rel. diff  f meas. (Hz)  f model (Hz)")
for d in dwells:
    u = d.dwell.speed_set_mps
    r = simulate_lco(model, setup.tip_mode_values, h, u, np.radians(d.dwell.alpha_deg), duration_s=6.0,
                     window_s=2.0, point_mode_values=setup.mode_values_at(point), point_m=point)
    pm = r.point_metrics
    meas = d.metrics.amplitude_over_h
    print(f"{u:7.1f}  {meas:8.3f}  {pm.amplitude_over_h:5.3f}  {100 * (meas - pm.amplitude_over_h) / pm.amplitude_over_h:+8.1f} %"
          f"  {d.metrics.frequency_hz:12.2f}  {pm.frequency_hz:12.2f}")
