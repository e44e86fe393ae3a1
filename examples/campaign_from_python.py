"""A small campaign from Python with a configuration object: quieter turbulence, one angle, three speeds.

Starts a tunnel node and a DAQ node as processes on loopback, flies the calibrations and the sweep, analyses
the recording beside the theory and writes everything into ``campaign-out/`` in the current directory (the
configuration object is written there as ``config.toml``, which the nodes and the theory read). About two
minutes on two cores the first time (about 15 s with warm caches)::

    python campaign_from_python.py
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from tunnel_sim import CampaignOptions, CampaignPlan, SimConfig, run_campaign


def main() -> None:
    base = SimConfig()
    cfg = dataclasses.replace(base, tunnel=dataclasses.replace(
        base.tunnel, turbulence=dataclasses.replace(base.tunnel.turbulence, intensity=0.002)))
    plan = CampaignPlan(alphas_deg=(0.0,), speeds_mps=(42.0, 46.0, 50.0), dwell_s=15.0)
    result = run_campaign(CampaignOptions(plan=plan, out_dir=Path("campaign-out"), model="rom",
                                          theory_flutter_model="rom", config=cfg, replay=False, force=True),
                          log=lambda line: None)
    for step in result.failed_steps:
        print(f"step {step.name} {step.status}: {step.message}")
    for row in result.summary:
        theory = row["theory_zero_mps"]
        print(f"alpha {row['alpha_deg']:g} deg: measured onset {row['onset_speed_mps']} m/s (first LCO dwell), "
              f"theory {'-' if theory is None else f'{theory:.2f}'} m/s")
    print("report:", result.report)


if __name__ == "__main__":  # the theory runs in a spawned process, which imports this file again
    main()
