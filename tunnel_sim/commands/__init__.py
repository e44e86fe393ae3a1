"""Subcommands of ``tunnel-sim``: one module each, whose ``__all__`` is ``add_parser(subparsers)`` (registers
the subcommand and sets ``func`` to the module's ``run``) and ``run(args) -> int`` (the exit status).

Shared helpers for the subcommands live in :mod:`tunnel_sim.commands._common` (modules whose name
starts with an underscore are not subcommands).
"""

__all__: list[str] = []
