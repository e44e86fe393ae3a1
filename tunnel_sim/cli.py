"""``tunnel-sim``: the command line of the simulator.

Each subcommand lives in its own module of :mod:`tunnel_sim.commands` and defines
``add_parser(subparsers)``, which registers the subcommand and sets ``func(args) -> int`` on it. The CLI
is a thin shell: it parses, calls the pure physics, prints (a table for people, ``--json`` for scripts).

Exit codes (the class of what went wrong; the one-line message on stderr names the input):

- 0: done;
- 1: the command ran and its result is a failure (``cmd``: the node refused; ``flutter``: no onset; ...);
- 2: bad input: an option, the ``--config`` file (unreadable, not UTF-8, not TOML, nested too deeply, a number
  that cannot be read, a key out of range), a ``--script`` file, a Zenoh endpoint or configuration file;
- 3: no answer (``cmd``: no node answered within ``--timeout``);
- 4: ``run``: the rig is already held by another node (its liveliness token is declared).

Every command runs with one BLAS thread. Its dense linear algebra is mid-size (at most the full lattice's 665
states), where a second thread gains little on an idle machine and costs a great deal on a busy one: measured
on two shared cores at a load average of 4, the 120 x 120 inverse of the vortex lattice took 213 ms with two
OpenBLAS threads and 0.45 ms with one, a dense eigensolve of 665 states 6.3 s against 0.52 s.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from daq.wire import arguments
from tunnel_sim.config import ConfigError

import tunnel_sim.commands as _commands

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every subcommand module of :mod:`tunnel_sim.commands`."""
    parser = arguments.OneLineErrorParser(
        prog="tunnel-sim",
        description="Virtual delta-wing flutter tunnel (Attar, Dowell & Tang): theory, rig and campaign.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{_commands.__name__}.{info.name}")
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tunnel-sim``; returns the process exit code."""
    from threadpoolctl import threadpool_limits

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with threadpool_limits(1, user_api="blas"):
            return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"tunnel-sim: configuration error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tunnel-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
