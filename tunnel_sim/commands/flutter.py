"""``tunnel-sim flutter``: flutter speed and frequency at an angle of attack (Sections 2.5, 4.1).

The search follows the roots below ``--max-frequency`` (default :data:`DEFAULT_MAX_FREQUENCY_HZ`). On the
paper's 15-panel lattice the eighth plate mode (151 Hz in vacuo, about 140 Hz in air) has a small negative
aerodynamic damping at every speed, which shrinks as the lattice is refined (a lattice-resolution artefact,
not flutter); with no structural damping it would make every speed "unstable". The output lists the growing
roots the band left out (``excluded_roots``); ``--max-frequency none`` searches all roots.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from daq.wire import arguments
from tunnel_sim.commands._aeroelastic import add_model_arguments, check_alpha, check_zeta, setup_from_args
from tunnel_sim.commands._common import SPEED_LIMIT_MPS, print_json, speeds_type

__all__ = ["add_parser", "run"]

_DEFAULT_MAX_FREQUENCY_HZ = 60.0
"""Upper end of the default search band, Hz: above the bending-torsion flutter of the paper (20-26 Hz, modes
1-3 at 7.8, 31 and 35 Hz in vacuo) and below the fourth mode (74 Hz)."""


def _parse_max_frequency(text: str) -> float | None:
    """``--max-frequency``: a positive finite frequency in Hz, or ``none`` for all roots."""
    if text.strip().lower() in ("none", "all", "inf"):
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not np.isfinite(value) or value <= 0.0:
        raise SystemExit(f"tunnel-sim: --max-frequency must be a positive frequency in Hz or 'none', got {text!r}")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("flutter", help="flutter speed and frequency (perturbation about the static state at alpha)")
    add_model_arguments(p)
    p.add_argument("--alpha", type=float, default=0.0, help="root angle of attack, deg (default 0)")
    p.add_argument("--range", type=arguments.interval_type("--range", 0.0, SPEED_LIMIT_MPS, lo_open=True, unit="m/s"), default="5:150", help="speed search range LO:HI, m/s (default 5:150)")
    p.add_argument("--max-frequency", default=f"{_DEFAULT_MAX_FREQUENCY_HZ:g}", metavar="HZ",
                   help=f"follow only roots below HZ (default {_DEFAULT_MAX_FREQUENCY_HZ:g}; 'none': all roots). "
                   "The growing roots left out are reported")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--sweep", action="store_true", help="also track the structural roots over a speed grid")
    p.add_argument("--speeds", type=speeds_type(), default="10:60:1", help="speed grid of --sweep, start:stop:step m/s (default 10:60:1)")
    p.add_argument("--plot", metavar="DIR", default=None, help="with --sweep: save damping/frequency and root-locus PNGs")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tunnel_sim.aeroelastic.model.roots import root_sweep
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record

    check_alpha(args.alpha)
    check_zeta(args.zeta)
    max_frequency_hz = _parse_max_frequency(args.max_frequency)
    lo_hi = args.range
    setup = setup_from_args(args)
    print(f"tunnel-sim: searching for flutter ({args.model} aerodynamics) ...", file=sys.stderr, flush=True)
    rec = flutter_record(setup, args.alpha, args.inplane, args.zeta, args.model, (lo_hi[0], lo_hi[1]),
                         max_frequency_hz=max_frequency_hz)
    out = rec.to_dict()
    if args.sweep:
        speeds = np.array(args.speeds)
        model = setup.model(args.model, args.inplane, args.zeta)
        sweep = root_sweep(model, speeds, np.radians(args.alpha), setup.tip_mode_values)
        out["sweep"] = {
            "speeds_mps": sweep.speeds_mps,
            "damping_per_s": sweep.lam.real,
            "frequency_hz": sweep.frequency_hz,
            "damping_ratio": sweep.damping_ratio,
        }
        if args.plot:
            from tunnel_sim.outputs.plots import plot_root_locus, plot_root_sweep

            d = Path(args.plot)
            d.mkdir(parents=True, exist_ok=True)
            tag = f"alpha{args.alpha:g}_{rec.inplane_bc}_{args.model}"
            p1 = plot_root_sweep(sweep, d / f"roots_vs_speed_{tag}.png",
                                 f"aeroelastic roots, alpha0 = {args.alpha:g} deg ({rec.inplane_bc}, {args.model})", rec.flutter_speed_mps)
            p2 = plot_root_locus(sweep, d / f"root_locus_{tag}.png")
            print(f"tunnel-sim: wrote {p1} and {p2}", file=sys.stderr)
    if args.json:
        print_json(out)
    else:
        print(f"alpha0 = {rec.alpha_deg:g} deg, in-plane '{rec.inplane_bc}', zeta = {rec.modal_damping:g}, {rec.model} aerodynamics")
        if rec.status == "found":
            print(f"  flutter speed      {rec.flutter_speed_mps:8.3f} m/s  (+/- {rec.speed_tolerance_mps:g})")
            print(f"  flutter frequency  {rec.flutter_frequency_hz:8.3f} Hz")
            print(f"  static tip / h     {rec.static_tip_deflection_over_h:8.2f}")
            top = np.argsort(rec.mode_participation)[::-1][:3]
            print("  flutter mode       " + ", ".join(f"mode {i + 1}: {rec.mode_participation[i]:.2f}" for i in top))
            if rec.guide_flutter_speed_mps is not None:
                print(f"  (ROM guide: {rec.guide_flutter_speed_mps:.3f} m/s, {rec.guide_flutter_frequency_hz:.3f} Hz)")
        else:
            print(f"  no flutter found in {args.range} m/s: {rec.status}")
        if rec.max_frequency_hz is not None:
            where = f"{rec.flutter_speed_mps:.3f} m/s" if rec.status == "found" else f"{lo_hi[0]:g} m/s"
            left = ", ".join(f"{r['frequency_hz']:.1f} Hz (growth {r['growth_rate_per_s']:.3g}/s)" for r in rec.excluded_roots)
            print(f"  searched roots below {rec.max_frequency_hz:g} Hz; growing roots left out at {where}: {left or 'none'}")
    return 0 if rec.status in ("found", "stable") else 1
