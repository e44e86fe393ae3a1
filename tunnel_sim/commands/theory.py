"""``tunnel-sim theory``: the whole theoretical data set (flutter boundary, LCO maps) as JSON and plots."""

from __future__ import annotations

import argparse
import sys

from tunnel_sim.commands._aeroelastic import add_model_arguments, add_point_argument, resolve_point, setup_from_args
from tunnel_sim.commands._common import alphas_type, duration_type, speeds_type
from tunnel_sim.outputs.theory_outputs import write_theory_outputs

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("theory", help="flutter boundary and LCO maps over angles and speeds (JSON + PNG)")
    add_model_arguments(p, default_model="rom")
    p.add_argument("--alphas", type=alphas_type(), default="0,1,2,3,4", help="angles of attack, deg (default 0,1,2,3,4)")
    p.add_argument("--speeds", type=speeds_type(), default="10:52:2", help="LCO speeds start:stop:step m/s (default 10:52:2)")
    p.add_argument("--duration", type=duration_type(), default=6.0, help="simulated time per LCO run, s (default 6)")
    p.add_argument("--flutter-model", choices=("full", "rom"), default="full", help="aerodynamics of the flutter boundary (default full)")
    add_point_argument(p)
    p.add_argument("--sweep", choices=("full", "rom"), default=None, dest="sweep_model",
                   help="also the structural roots over --speeds per angle with this aerodynamics (root_sweeps: the "
                        "V-g and V-f curves 'analysis report' sets the identified modes beside)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="compute the angles in parallel on a local Dask cluster of N workers")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                       help="compute the angles on an existing Dask scheduler's workers")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    alphas = list(args.alphas)
    speeds = list(args.speeds)
    setup = setup_from_args(args)
    point, label = resolve_point(args.point, setup.cfg)
    if point is not None:
        try:
            setup.mode_values_at(point)
        except ValueError as exc:
            raise SystemExit(f"tunnel-sim: --point: {exc}") from None
    if args.workers is not None or args.scheduler is not None:
        data = _on_cluster(args, setup.cfg, alphas, speeds, point, label)
    else:
        data = _here(args, setup, alphas, speeds, point, label)
    paths = write_theory_outputs(data, args.out)
    print(f"{'in-plane':>9} {'alpha':>6} {'U_f m/s':>9} {'f_f Hz':>8} {'tip/h':>7}")
    for r in data["flutter"]:
        print(f"{r['inplane_bc']:>9} {r['alpha_deg']:6g} {r['flutter_speed_mps']:9.2f} {r['flutter_frequency_hz']:8.2f} "
              f"{r['static_tip_deflection_over_h']:7.1f}")
    print("tunnel-sim: wrote " + ", ".join(str(p) for p in paths))
    return 0


def _here(args: argparse.Namespace, setup, alphas: list[float], speeds: list[float], point, label: str) -> dict:
    """The data set computed in this process, with a progress bar."""
    from tqdm import tqdm

    from tunnel_sim.aeroelastic.solvers.theory import theory_dataset

    total = 2 * len(alphas) + len(alphas) * len(speeds) + (len(alphas) if args.sweep_model else 0)
    with tqdm(total=total, desc="theory", unit="case", file=sys.stderr) as bar:

        def tick(label: str) -> None:
            bar.set_postfix_str(label)
            bar.update(1)

        return theory_dataset(setup, alphas, speeds, args.flutter_model, args.model, args.inplane, args.duration,
                              tick, point_m=point, point_label=label, sweep_model=args.sweep_model)


def _on_cluster(args: argparse.Namespace, cfg, alphas: list[float], speeds: list[float], point, label: str) -> dict:
    """The data set with one task per angle on a Dask cluster (the same numbers), merged in angle order."""
    from tunnel_sim.fleet.cluster_map import map_on_cluster, merge_theory, theory_at_angle
    from tunnel_sim.fleet.spec import FleetError

    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise SystemExit(f"tunnel-sim theory: --workers must be between 1 and 1024, got {args.workers}")
    calls = [(cfg, a, speeds, args.flutter_model, args.model, args.inplane, args.duration, point, label,
              args.sweep_model) for a in alphas]
    try:
        return merge_theory(map_on_cluster(theory_at_angle, calls, args.workers, args.scheduler))
    except FleetError as exc:
        raise SystemExit(f"tunnel-sim theory: {exc}") from None
