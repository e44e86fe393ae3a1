"""The viewer's command lines: ``daq replay`` (replay) and ``daq monitor`` (monitor), each an ``add_parser``
found by ``daq.cli`` through the ``daq.subcommands`` entry points."""

__all__: list[str] = []
