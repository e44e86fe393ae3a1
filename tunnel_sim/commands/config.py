"""``tunnel-sim config``: show or check a configuration."""

from __future__ import annotations

import argparse

from tunnel_sim.commands._common import add_config_argument, config_from_args
from tunnel_sim.config_toml import dump_toml

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print the configuration (defaults or --config) as TOML")
    add_config_argument(p)
    p.add_argument("--dump", action="store_true", help="print the (default or loaded) configuration as TOML")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)  # loading validates: an invalid file fails here with the key named
    if args.dump:
        print(dump_toml(cfg), end="")
    else:
        print(f"configuration OK ({args.config or 'defaults'}); --dump prints it as TOML")
    return 0
