"""A recording into Rerun: the entity paths and the blueprint (layout), one handler per topic (log), the
plate drawn from the structural model (plate), the MCAP loop (convert).

``layout`` and ``log`` load no physics (the monitor and the replay share them); ``plate`` rebuilds the
structural model from the RunInfo, so this room sits above :mod:`tunnel_sim.structure`.
"""

__all__: list[str] = []
