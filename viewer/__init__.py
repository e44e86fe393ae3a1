"""The views of a run in Rerun: a recording replayed (replay), a rig followed live (monitor), and their
command lines (cli: ``daq replay`` and ``daq monitor``, added to the ``daq`` command by entry points).

It sits above the three other packages: it reads recordings through :mod:`daq.recording`, draws the plate from
:mod:`tunnel_sim.structure` and takes the live spectrum from :mod:`analysis.processing`.
"""

__all__: list[str] = []
