"""``tunnel-sim aero``: steady lift slope of the configured planform's vortex lattice, eigenvalue plots, report figures."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from tunnel_sim.commands._common import add_config_argument, config_from_args, print_json

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("aero", help="vortex-lattice lift slope (steady), aerodynamic eigenvalues, report figures")
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--mirror", action="store_true", help="reflection plane at the root (overrides aero.mirror)")
    p.add_argument("--eigen-plot", metavar="DIR", default=None, help="write Figs. 2-3 (aerodynamic eigenvalues) as PNG")
    p.add_argument("--figures", metavar="DIR", default=None,
                   help="write all report figures (lift slope, Wagner, Theodorsen, ROM error, eigenvalues); slow (~2 min)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tunnel_sim.aero import build_lattice, build_vortex_system, lift_coefficient

    cfg = config_from_args(args)
    aero_cfg = dataclasses.replace(cfg.aero, mirror=True) if args.mirror else cfg.aero
    lat = build_lattice(cfg.planform, aero_cfg)
    s = build_vortex_system(lat, aero_cfg.wake_relaxation)
    cla = float(lift_coefficient(s, s.steady_load_matrix @ -np.ones(lat.n_plate)))
    result: dict[str, Any] = {
        "cl_alpha_per_rad": cla,
        "reference_area_m2": lat.planform_area_m2,
        "panels_plate": lat.n_plate,
        "panels_wake": lat.n_wake,
        "mirror": lat.mirror,
    }
    if args.eigen_plot:
        from tunnel_sim.aero.eigen import aero_eigen, plot_eigenvalues

        result["eigen_plots"] = [str(p) for p in plot_eigenvalues(aero_eigen(s), args.eigen_plot, lat.root_chord_m)]
    if args.figures:
        from tunnel_sim.aero.figures import write_report_figures

        result["figures"] = write_report_figures(args.figures, cfg.planform, aero_cfg)
    if args.json:
        print_json(result)
        return 0
    print(f"lift-curve slope     {cla:.4f} /rad  ({'with' if lat.mirror else 'without'} reflection plane)")
    print(f"reference area       {lat.planform_area_m2:.6f} m^2 (half-span plate)")
    print(f"panels               {lat.n_plate} plate, {lat.n_wake} wake ({lat.n_wake_rows} rows x {lat.n_strips} strips)")
    for key in ("eigen_plots",):
        for f in result.get(key, []):
            print(f"wrote {f}")
    if "figures" in result:
        for f in result["figures"]["files"]:
            print(f"wrote {f}")
    return 0
