"""``tunnel-sim static``: static deflection under gravity and the tangent frequencies (bench test, Figs. 4-5)."""

from __future__ import annotations

import argparse
import math

from tunnel_sim.commands._common import add_config_argument, config_from_args, print_json
from tunnel_sim.config import ConfigError

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("static", help="static equilibrium under a gravity load and the tangent frequencies")
    add_config_argument(p)
    p.add_argument("--gravity", type=float, required=True, metavar="G", help="uniform weight load in units of g")
    p.add_argument(
        "--inplane", choices=("zero", "full"), default=None,
        help="in-plane root condition (default: structure.inplane_bc of the configuration)",
    )
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--no-cache", action="store_true", help="build the model even if a cached one exists")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tunnel_sim.commands.modes import load_model
    from tunnel_sim.structure import gravity_equilibrium

    if not math.isfinite(args.gravity) or abs(args.gravity) > 100.0:
        raise ConfigError("--gravity", f"{args.gravity!r} is outside the allowed range [-100, 100] g")
    cfg = config_from_args(args)
    bc = args.inplane or cfg.structure.inplane_bc
    model = load_model(cfg, args.no_cache)
    res = gravity_equilibrium(model, args.gravity, bc)
    if args.json:
        print_json(
            {
                "gravity_g": res.gravity_g,
                "inplane_bc": bc,
                "max_deflection_over_h": res.max_deflection_over_h,
                "tip_deflection_over_h": res.tip_deflection_over_h,
                "frequencies_hz": res.frequencies_hz,
                "linear_frequencies_hz": model.frequencies_hz,
            }
        )
        return 0
    print(f"static equilibrium at {res.gravity_g:g} g, in-plane root condition '{bc}'")
    print(f"  max deflection / h: {res.max_deflection_over_h:.3f}")
    print(f"  tip deflection / h: {res.tip_deflection_over_h:.3f}")
    print(f"{'mode':>4}  {'f0 (Hz)':>9}  {'f (Hz)':>9}  {'rise %':>7}")
    for o, (f0, f) in enumerate(zip(model.frequencies_hz, res.frequencies_hz)):
        print(f"{o + 1:>4}  {f0:9.3f}  {f:9.3f}  {100 * (f / f0 - 1):+7.3f}")
    return 0
