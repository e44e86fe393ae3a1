"""Study drivers: the sweeps behind the tables in ``docs/`` (thin shells around the pure physics).

Each module runs as ``python -m tunnel_sim.studies.<name> ...`` and writes strict JSON; they are slow (minutes
to tens of minutes) and are not part of the default test suite. The tables they produced are in ``docs/``.
"""

__all__: list[str] = []
