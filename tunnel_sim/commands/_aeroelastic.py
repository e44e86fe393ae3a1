"""Shared pieces of the aeroelastic subcommands (flutter, lco, theory)."""

from __future__ import annotations

import argparse
import math
import sys

from tunnel_sim.commands._common import add_config_argument, config_from_args

__all__ = [
    "add_model_arguments",
    "check_alpha",
    "check_speed",
    "check_zeta",
    "setup_from_args",
    "add_point_argument",
    "resolve_point",
]


def add_model_arguments(p: argparse.ArgumentParser, default_model: str = "full") -> None:
    """``--config``, ``--inplane``, ``--zeta`` and ``--model``."""
    add_config_argument(p)
    p.add_argument("--inplane", choices=("zero", "full"), default=None, help="in-plane root condition (default: config, 'zero')")
    p.add_argument("--zeta", type=float, default=None, help="modal damping ratio on every mode (default: config, 0.04)")
    p.add_argument("--model", choices=("full", "rom"), default=default_model, help=f"aerodynamics: full lattice or ROM (default {default_model})")


def check_alpha(alpha_deg: float) -> float:
    """Theory accepts |alpha0| <= 10 deg (the plate's von Karman range); raise a clear error otherwise."""
    if not math.isfinite(alpha_deg) or abs(alpha_deg) > 10.0:
        raise SystemExit(f"tunnel-sim: --alpha must be a finite angle within [-10, 10] deg, got {alpha_deg!r}")
    return alpha_deg


def check_speed(speed_mps: float) -> float:
    """Theory accepts 0 < U <= 300 m/s (incompressible lattice); raise a clear error otherwise."""
    if not math.isfinite(speed_mps) or not 0.0 < speed_mps <= 300.0:
        raise SystemExit(f"tunnel-sim: --speed must be a finite speed in (0, 300] m/s, got {speed_mps!r}")
    return speed_mps


def check_zeta(zeta: float | None) -> float | None:
    if zeta is not None and (not math.isfinite(zeta) or not 0.0 <= zeta < 1.0):
        raise SystemExit(f"tunnel-sim: --zeta must lie in [0, 1), got {zeta!r}")
    return zeta


def setup_from_args(args: argparse.Namespace):
    """Build the aeroelastic setup of ``--config`` with a note on stderr (the ROM from its disk cache)."""
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aero.rom_cache import rom_source_from_environment

    cfg = config_from_args(args)
    print("tunnel-sim: building the plate modes (cached) and the vortex lattice ...", file=sys.stderr, flush=True)
    return build_setup(cfg, rom_source=rom_source_from_environment())


def add_point_argument(p: argparse.ArgumentParser) -> None:
    """``--point X,Y`` (m) or ``--point accelerometer``: where, besides the tip, the response is reported."""
    p.add_argument("--point", default=None, metavar="X,Y",
                   help="also report the response at this point of the plate, x,y in m, or 'accelerometer' / "
                        "'strain_gauge' for the configured instrument's position (default: the tip)")


def resolve_point(text: str | None, cfg) -> tuple[list[float] | None, str]:
    """The ``--point`` value as ((x, y) m or None for the tip, label); a clear error for bad input."""
    if text is None:
        return None, "tip"
    name = text.strip().lower()
    if name in ("accelerometer", "strain_gauge"):
        inst = getattr(cfg.instruments, name)
        return [float(inst.x_m), float(inst.y_m)], name
    if name == "tip":
        return None, "tip"
    try:
        xy = [float(v) for v in text.split(",")]
        if len(xy) != 2 or not all(math.isfinite(v) for v in xy):
            raise ValueError
    except ValueError:
        raise SystemExit(f"tunnel-sim: cannot read --point {text!r}: use X,Y in metres (e.g. 0.355,0.33) or "
                         "'accelerometer'") from None
    return xy, "point"
