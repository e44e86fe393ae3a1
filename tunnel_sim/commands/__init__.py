"""Subcommands of ``tunnel-sim``: one module each, each with ``add_parser(subparsers)``.

Shared helpers for the subcommands live in :mod:`tunnel_sim.commands._common` (modules whose name
starts with an underscore are not subcommands).
"""

__all__: list[str] = []
