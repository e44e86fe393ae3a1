"""Helpers shared by the ``tunnel-sim`` subcommands."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from daq.wire import strict_json
from tunnel_sim.config import SimConfig
from tunnel_sim.config_toml import load_config


def add_config_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--config FILE`` (TOML; ``-`` reads standard input; the paper's defaults when absent)."""
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="TOML configuration, - for standard input (default: the paper's values)")


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """Load the configuration named by ``--config`` (or the defaults)."""
    return load_config(getattr(args, "config", None))


def print_json(obj: Any) -> None:
    """Print ``obj`` (numpy arrays and scalars allowed) as strict JSON on stdout (non-finite floats as null)."""
    strict_json.dump(obj, sys.stdout, indent=2)
    sys.stdout.write("\n")
