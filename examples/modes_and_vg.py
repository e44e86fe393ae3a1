"""Modes and V-g of the default wing: in-vacuo frequencies, the aeroelastic roots versus speed, the flutter point.

Run from this folder (writes ``vg_default_wing.png`` into the current directory; about 10 s on two cores once
the plate's modes are cached, about a minute the first time)::

    python modes_and_vg.py
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tunnel_sim import SimConfig, build_setup, flutter_record, root_sweep  # noqa: E402

cfg = SimConfig()  # the paper's wing, plate and tunnel; load_config("my.toml") for another
setup = build_setup(cfg)  # plate modes (cached on disk) and the vortex lattice
print("in-vacuo frequencies (Hz):", ", ".join(f"{f:.2f}" for f in setup.structure.frequencies_hz[:6]))

# V-g: every structural root of the coupled model (ROM aerodynamics) over a speed grid, at alpha = 0
speeds_mps = np.arange(10.0, 61.0, 1.0)
sweep = root_sweep(setup.model("rom"), speeds_mps, alpha0_rad=0.0, tip_mode_values=setup.tip_mode_values)

# the flutter point by the bracketing search (same model), to mark on the plot
flutter = flutter_record(setup, alpha_deg=0.0, aero_model="rom")
print(f"flutter at alpha 0 deg: {flutter.flutter_speed_mps:.2f} m/s, {flutter.flutter_frequency_hz:.2f} Hz "
      f"({flutter.status})")

# the branch whose damping crosses zero first is the flutter mode
crossing = [np.argmax(sweep.damping_ratio[:, j] < 0) if np.any(sweep.damping_ratio[:, j] < 0) else None
            for j in range(sweep.damping_ratio.shape[1])]
fig, (ax_g, ax_f) = plt.subplots(2, 1, sharex=True, figsize=(6.4, 6.4))
for j in range(min(4, sweep.damping_ratio.shape[1])):
    ax_g.plot(speeds_mps, sweep.damping_ratio[:, j], label=f"mode {j + 1}")
    ax_f.plot(speeds_mps, sweep.frequency_hz[:, j])
ax_g.axhline(0.0, color="k", lw=0.8)
ax_g.axvline(flutter.flutter_speed_mps, color="r", ls=":", label=f"flutter {flutter.flutter_speed_mps:.1f} m/s")
ax_g.set_ylabel("damping ratio")
ax_f.set_ylabel("frequency (Hz)")
ax_f.set_xlabel("flow speed U (m/s)")
ax_g.legend(fontsize=7)
fig.savefig("vg_default_wing.png", dpi=100, bbox_inches="tight")
print("wrote vg_default_wing.png")
