"""``tunnel-sim lco``: limit cycle by nonlinear time marching at a speed and angle (Section 4.2)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from tunnel_sim.commands._aeroelastic import (add_model_arguments, add_point_argument, check_alpha, check_speed,
                                             resolve_point, setup_from_args)
from tunnel_sim.commands._common import duration_type, print_json

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("lco", help="limit-cycle amplitude, mean, frequency and harmonics by time marching")
    add_model_arguments(p)
    p.add_argument("--speed", type=float, required=True, help="flow speed U, m/s")
    p.add_argument("--alpha", type=float, default=0.0, help="root angle of attack, deg (default 0)")
    p.add_argument("--duration", type=duration_type(), default=6.0, help="simulated time, s (default 6)")
    p.add_argument("--window", type=float, default=2.0, help="final window analysed, s (default 2)")
    p.add_argument("--start", choices=("rest", "static"), default="rest", help="start from rest (default) or from the static state")
    add_point_argument(p)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--plot", metavar="DIR", default=None, help="save the time history and spectrum as PNG")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco

    check_speed(args.speed)
    check_alpha(args.alpha)
    if not args.duration > args.window > 0:
        raise SystemExit("tunnel-sim: need --duration > --window > 0")
    setup = setup_from_args(args)
    point, label = resolve_point(args.point, setup.cfg)
    point_xy = setup.tip_point_m if point is None else np.asarray(point, dtype=float)
    try:
        point_values = setup.mode_values_at(point_xy)
    except ValueError as exc:
        raise SystemExit(f"tunnel-sim: --point: {exc}") from None
    model = setup.model(args.model, args.inplane, args.zeta)
    print(f"tunnel-sim: marching {args.duration:g} s at {args.speed:g} m/s ...", file=sys.stderr, flush=True)
    r = simulate_lco(model, setup.tip_mode_values, setup.cfg.material.thickness_m, args.speed, np.radians(args.alpha),
                     args.duration, args.window, args.start, point_mode_values=point_values, point_m=point_xy)
    m, pm = r.metrics, r.point_metrics
    assert pm is not None
    suffix = "at_point" if label == "point" else ("tip" if label == "tip" else f"at_{label}")
    out = {
        "amplitude_over_h": m.amplitude_over_h,
        "amplitude_tip_over_h": m.amplitude_over_h,
        "mean_tip_over_h": m.mean_over_h,
        "frequency_tip_hz": m.frequency_hz,
        "tip_point_m": [float(v) for v in setup.tip_point_m],
        f"amplitude_{suffix}_over_h": pm.amplitude_over_h,
        f"mean_{suffix}_over_h": pm.mean_over_h,
        f"frequency_{suffix}_hz": pm.frequency_hz,
        f"static_deflection_{suffix}_over_h": r.static_point_over_h,
        "point_m": [float(v) for v in point_xy],
        "point_label": label,
        "tip_over_point_ratio": r.tip_over_point_amplitude_ratio,
        "mean_over_h": m.mean_over_h,
        "frequency_hz": m.frequency_hz,
        "harmonics": {str(k): v for k, v in m.harmonics.items()},
        "settled": m.settled,
        "amplitude_drift": m.amplitude_drift,
        "static_tip_deflection_over_h": r.static_tip_over_h,
        "speed_mps": args.speed,
        "alpha_deg": args.alpha,
        "model": args.model,
        "dt_s": r.dt_s,
    }
    if args.plot:
        from tunnel_sim.outputs.plots import plot_lco_history

        d = Path(args.plot)
        d.mkdir(parents=True, exist_ok=True)
        path = plot_lco_history(r, d / f"lco_U{args.speed:g}_alpha{args.alpha:g}_{args.model}.png")
        print(f"tunnel-sim: wrote {path}", file=sys.stderr)
    if args.json:
        print_json(out)
    else:
        print(f"U = {args.speed:g} m/s, alpha0 = {args.alpha:g} deg, {args.model} aerodynamics, last {args.window:g} s of {args.duration:g} s")
        print(f"  tip amplitude (half p-t-p) / h     {m.amplitude_over_h:8.3f}   {'settled' if m.settled else f'NOT settled (drift {m.amplitude_drift:.1%})'}")
        print(f"  mean tip deflection / h            {m.mean_over_h:8.3f}   (static equilibrium {r.static_tip_over_h:.3f})")
        print(f"  frequency                          {m.frequency_hz:8.3f} Hz")
        print(f"  harmonics 2f/f, 3f/f               {m.harmonics[2]:8.4f} {m.harmonics[3]:8.4f}")
        print(f"  at the {label} ({point_xy[0]:.4g}, {point_xy[1]:.4g}) m: amplitude / h {pm.amplitude_over_h:8.3f}, "
              f"mean / h {pm.mean_over_h:8.3f}, frequency {pm.frequency_hz:.3f} Hz, tip/point "
              f"{r.tip_over_point_amplitude_ratio:.3f}")
    return 0
