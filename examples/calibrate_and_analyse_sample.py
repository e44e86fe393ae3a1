"""Calibrate and analyse the sample recording shipped with the clone (recordings/samples/alpha0-onset/).

The accelerometer's sensitivity and the strain gauge's factor from the recording's own calibration fixtures,
then every dwell (LCO amplitude / h at the accelerometer, frequency, trend) and the flutter onset. A few
seconds; writes ``sample-calibration.json`` into the current directory::

    python calibrate_and_analyse_sample.py
"""

from __future__ import annotations

from pathlib import Path

from analysis import analyse_dwells, analyse_flutter, calibrate_recording, open_recording, save_calibration

SAMPLE = Path(__file__).resolve().parent.parent / "recordings" / "samples" / "alpha0-onset" / "recording.mcap"

rec = open_recording(SAMPLE)
run = rec.run()  # the file holds one run: calibrations, then the 42-52 m/s sweep at 0 deg

result = calibrate_recording(run)
cal = result.calibration
save_calibration(cal, "sample-calibration.json")
print(f"accelerometer sensitivity {cal.accelerometer_sensitivity_v_per_mps:.5g} "
      f"+/- {cal.accelerometer_sensitivity_uncertainty_v_per_mps:.2g} V/(m/s); strain factor "
      f"{cal.strain_factor_m_per_v:.5g} m/V")

dwells = analyse_dwells(run, cal)
print(" U (m/s)  LCO  amplitude at acc. / h  f (Hz)  trend")
for d in dwells:
    m = d.metrics
    print(f"{d.dwell.speed_set_mps:7.1f}  {'yes' if m.is_lco else ' no'}  {m.amplitude_over_h:20.3f}  "
          f"{m.frequency_hz:6.2f}  {m.envelope_trend}")

(angle,) = analyse_flutter(dwells, turbulence_intensity=run.turbulence_intensity)
o = angle.onset
print(f"onset at alpha {angle.alpha_deg:g} deg: first LCO dwell {o.onset_speed_mps} m/s, last stable "
      f"{o.last_stable_speed_mps} m/s (the flutter speed lies between), {o.onset_frequency_hz:.2f} Hz")
