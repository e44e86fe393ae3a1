"""The clearance plan: an envelope expansion with the flutter prediction in the loop (``tunnel-sim campaign
--clearance``).

- :mod:`.planner`: the decisions, pure (dwells flown + predictions -> the next action and why);
- :mod:`.settings`: its parameters from TOML;
- :mod:`.link`: the campaign's end of the Zenoh link to a lockstep node (commands, the blocks of each dwell);
- :mod:`.analyst`: the predictor: the analysis' identification and prediction in their own process;
- :mod:`.flight`: the loop (calibrate, then per angle: dwell, identify, predict, decide) and the plan table.
"""

from tunnel_sim.campaign.clearance.planner import (ClearancePlanConfig, Decision, FlownDwell, MethodPrediction,
                                                   next_action)

__all__ = ["ClearancePlanConfig", "Decision", "FlownDwell", "MethodPrediction", "next_action"]
