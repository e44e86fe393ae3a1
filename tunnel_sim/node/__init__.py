"""The tunnel node: command validation and dispatch (:mod:`.commands`) and the thin Zenoh shell (:mod:`.node`)
with its real-time and fast clocks, around the pure rig simulation (:mod:`tunnel_sim.rig.simulation`)."""

__all__: list[str] = []
