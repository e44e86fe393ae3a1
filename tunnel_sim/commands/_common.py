"""Helpers shared by the ``tunnel-sim`` subcommands."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from daq.wire import arguments, strict_json
from tunnel_sim.config import SimConfig
from tunnel_sim.config_toml import load_config

__all__ = [
    "add_config_argument",
    "config_from_args",
    "plan_from_args",
    "print_json",
    "SPEED_LIMIT_MPS",
    "SIMULATED_LIMIT_S",
    "WALL_LIMIT_S",
    "speeds_type",
    "alphas_type",
    "duration_type",
]


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE`` (TOML; ``-`` reads standard input; the paper's defaults when absent)."""
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="TOML configuration, - for standard input (default: the paper's values)")


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """Load the configuration named by ``--config`` (or the defaults)."""
    return load_config(getattr(args, "config", None))


def plan_from_args(args: argparse.Namespace, cfg: SimConfig) -> Any:
    """The campaign plan that ``--paper``, ``--alphas``, ``--speeds`` and ``--dwell`` ask for.

    Shared by ``tunnel-sim campaign`` and ``tunnel-sim fleet``; the angles are checked against the mount's range
    of ``cfg``. Returns a :class:`tunnel_sim.campaign.CampaignPlan`; raises ValueError with the one line to print.
    """
    import dataclasses

    from tunnel_sim.campaign import PAPER_PLAN, QUICK_PLAN

    changes: dict[str, Any] = {}
    if args.alphas:
        changes["alphas_deg"] = tuple(args.alphas)
    if args.speeds:
        changes["speeds_mps"] = tuple(args.speeds)
    if args.dwell is not None:
        changes["dwell_s"] = args.dwell
    plan = dataclasses.replace(PAPER_PLAN if args.paper else QUICK_PLAN, **changes)
    bad = [a for a in plan.alphas_deg if not cfg.mount.alpha_min_deg <= a <= cfg.mount.alpha_max_deg]
    if bad:
        raise ValueError(f"--alphas: angles {bad} are outside the mount's range "
                         f"[{cfg.mount.alpha_min_deg:g}, {cfg.mount.alpha_max_deg:g}] deg")
    return plan


def print_json(obj: Any) -> None:
    """Print ``obj`` (numpy arrays and scalars allowed) as strict JSON on stdout (non-finite floats as null)."""
    strict_json.dump(obj, sys.stdout, indent=2)
    sys.stdout.write("\n")


SPEED_LIMIT_MPS = 300.0
"""Largest speed any command accepts, m/s (the incompressible lattice; a tunnel's own limit is lower)."""

_ALPHA_LIMIT_DEG = 10.0
"""Largest |alpha0| any command accepts, deg (the plate's von Karman range)."""

SIMULATED_LIMIT_S = 3600.0
"""Longest simulated time of one march (``lco``, ``theory``) or one campaign dwell, s."""

WALL_LIMIT_S = 7 * 86400.0
"""Longest ``--duration`` of a node or router, s (a week)."""


def speeds_type(what: str = "--speeds"):
    """``argparse`` type of a speed list or range: finite, in (0, SPEED_LIMIT_MPS] m/s, at most MAX_RANGE_VALUES."""
    return arguments.values_type(what, 0.0, SPEED_LIMIT_MPS, lo_open=True, unit="m/s")


def alphas_type(what: str = "--alphas"):
    """``argparse`` type of an angle list or range: finite, in [-_ALPHA_LIMIT_DEG, _ALPHA_LIMIT_DEG] deg."""
    return arguments.values_type(what, -_ALPHA_LIMIT_DEG, _ALPHA_LIMIT_DEG, unit="deg")


def duration_type(what: str = "--duration", limit_s: float = SIMULATED_LIMIT_S):
    """``argparse`` type of a duration: finite, in (0, limit_s] s."""
    return arguments.number_type(what, 0.0, limit_s, lo_open=True, unit="s")
