"""Print the markdown tables of docs/AERO_OPTIONS.md from the JSON of aero_options_table.py / aero_options_lco.py.

Usage: ``python -m tunnel_sim.studies.aero_options_report FLUTTER.json LCO.json [LCO_GEOMETRIC.json]``.
"""

from __future__ import annotations

import json
import sys

__all__ = ["flutter_table", "lco_table", "main"]

_NAMES = {"linear": "linear (default)", "leading_edge_vortex": "vortex lift", "deformed_static_lattice": "deformed static lattice",
         "both": "vortex lift + deformed", "vortex_lift_strip_loading": "vortex lift at the strip's centre of pressure", "geometric_nonlinear_march": "geometric march"}


def flutter_table(data: dict) -> str:
    alphas = [r["alpha_deg"] for r in data["linear"]]
    lines = ["| alpha (deg) | " + " | ".join(_NAMES[k] for k in data) + " |", "|---" * (len(data) + 1) + "|"]
    for a in alphas:
        cells = []
        for _k, rows in data.items():
            row = next((r for r in rows if r["alpha_deg"] == a), None)
            if row is None:
                row = next(r for r in data["linear"] if r["alpha_deg"] == a)  # options act through the static state
            cells.append(f"{row['flutter_speed_mps']:.2f} m/s, {row['flutter_frequency_hz']:.2f} Hz, tip {row['static_tip_deflection_over_h']:.1f} h")
        lines.append(f"| {a:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def lco_table(data: dict) -> str:
    lines = ["| option | alpha (deg) | U (m/s) | amplitude / h | mean / h | f (Hz) | 2f / f | 3f / f |", "|---|---|---|---|---|---|---|---|"]
    for k, rows in data.items():
        for r in rows:
            f = "-" if r["frequency_hz"] is None else f"{r['frequency_hz']:.2f}"
            h2, h3 = r["harmonics"].get("2"), r["harmonics"].get("3")
            lines.append(f"| {_NAMES[k]} | {r['alpha_deg']:g} | {r['speed_mps']:g} | {r['amplitude_over_h']:.2f} | {r['mean_over_h']:.2f} | {f} | "
                         f"{'-' if h2 is None else f'{h2:.3f}'} | {'-' if h3 is None else f'{h3:.3f}'} |")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    """Print the two tables: ``argv`` = [FLUTTER.json, LCO.json, ...] (the LCO files merged)."""
    print(flutter_table(json.load(open(argv[0]))))
    print()
    lco: dict = {}
    for path in argv[1:]:
        lco.update(json.load(open(path)))
    print(lco_table(lco))


if __name__ == "__main__":
    main(sys.argv[1:])
