"""LCO amplitude, mean, frequency and harmonics at 46-52.2 m/s, 0 and 3 deg, for every aerodynamic option.

Usage: ``python -m tunnel_sim.studies.aero_options_lco OUT.json [VARIANT ...]`` (full lattice, 6 s marches from rest, 2 s window; about
10 min on one core for the first four variants, 30-60 min for the geometric march). Writes strict JSON.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time

import numpy as np

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.aeroelastic.solvers.lco import simulate_lco
from tunnel_sim.config import SimConfig

__all__ = ["main"]

_VARIANTS = {
    "linear": {},
    "leading_edge_vortex": {"leading_edge_vortex": True},
    "deformed_static_lattice": {"deformed_static_lattice": True},
    "both": {"leading_edge_vortex": True, "deformed_static_lattice": True},
    "vortex_lift_strip_loading": {"leading_edge_vortex": True, "vortex_lift_application": "strip_loading"},
    "geometric_nonlinear_march": {"geometric_nonlinear_march": True},
}


def _finite(x):
    return float(x) if np.isfinite(x) else None


def main(out: str, names=None, alphas=(0.0, 3.0), speeds=(46.0, 48.0, 50.0, 52.2)) -> None:
    base = SimConfig()
    h = base.material.thickness_m
    result = {}
    for name, keys in _VARIANTS.items():
        if names and name not in names:
            continue
        setup = build_setup(base.replace(aero=dataclasses.replace(base.aero, **keys)))
        model = setup.model("full")
        rows = []
        for a in alphas:
            for u in speeds:
                t0 = time.perf_counter()
                r = simulate_lco(model, setup.tip_mode_values, h, u, np.radians(a))
                m = r.metrics
                row = {"alpha_deg": a, "speed_mps": u, "amplitude_over_h": float(m.amplitude_over_h),
                       "mean_over_h": float(m.mean_over_h), "frequency_hz": _finite(m.frequency_hz),
                       "harmonics": {str(k): _finite(v) for k, v in m.harmonics.items()}, "settled": bool(m.settled),
                       "static_tip_over_h": _finite(r.static_tip_over_h), "seconds": time.perf_counter() - t0}
                rows.append(row)
                print(name, a, u, round(row["amplitude_over_h"], 3), row["frequency_hz"], row["harmonics"],
                      row["settled"], f"{row['seconds']:.0f}s", flush=True)
        result[name] = rows
        with open(out, "w") as f:
            json.dump(result, f, indent=1, allow_nan=False)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:] or None)
