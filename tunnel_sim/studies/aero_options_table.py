"""Flutter speed/frequency at 0-4 deg and the static tip at 4 deg for every aerodynamic option and combination.

Usage: ``python -m tunnel_sim.studies.aero_options_table OUT.json [VARIANT ...]`` (about 10-20 min on one core). Writes strict JSON.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time

import numpy as np

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.aeroelastic.solvers.theory import flutter_record
from tunnel_sim.config import SimConfig

__all__ = ["main"]

_VARIANTS = {
    "linear": {},
    "leading_edge_vortex": {"leading_edge_vortex": True},
    "deformed_static_lattice": {"deformed_static_lattice": True},
    "both": {"leading_edge_vortex": True, "deformed_static_lattice": True},
    "vortex_lift_strip_loading": {"leading_edge_vortex": True, "vortex_lift_application": "strip_loading"},
}


def main(out: str, names=None, alphas=(0.0, 1.0, 2.0, 3.0, 4.0)) -> None:
    base = SimConfig()
    result = {}
    for name, keys in _VARIANTS.items():
        if names and name not in names:
            continue
        cfg = base.replace(aero=dataclasses.replace(base.aero, **keys))
        setup = build_setup(cfg)
        rows = []
        for a in alphas:
            if a == 0.0 and name != "linear":
                continue  # the options act through the static state; at 0 deg it is the flat plate
            t0 = time.perf_counter()
            r = flutter_record(setup, a, aero_model="full", speed_range_mps=(20.0, 80.0), tol_mps=0.01)
            row = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in r.to_dict().items()}
            row["seconds"] = time.perf_counter() - t0
            rows.append(row)
            print(name, a, r.flutter_speed_mps, r.flutter_frequency_hz, r.static_tip_deflection_over_h, r.status,
                  f"{row['seconds']:.0f}s", flush=True)
        result[name] = rows
        with open(out, "w") as f:
            json.dump(result, f, indent=1, allow_nan=False)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:] or None)
