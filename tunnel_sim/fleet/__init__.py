"""Fleets of campaigns on Dask: many ``tunnel-sim campaign`` members (seeds x ``--vary`` values), each in its own
process group on its own Zenoh endpoint, on a ``LocalCluster`` or an existing scheduler; ``fleet.json`` lists
every member, its status and its results.

Typical use from Python::

    from tunnel_sim.campaign import CampaignPlan
    from tunnel_sim.config_toml import dump_toml, load_config
    from tunnel_sim.fleet import FleetOptions, FleetSpec, run_fleet

    base = load_config(None)
    spec = FleetSpec(seeds=(1, 2, 3), vary={"structure.modal_damping": (0.02, 0.04)}, model="rom",
                     plan=CampaignPlan(alphas_deg=(0.0,), speeds_mps=(44.0, 46.0, 48.0, 50.0), dwell_s=12.0),
                     base_config_toml=dump_toml(base))
    result = run_fleet(spec, base, FleetOptions(out_dir=Path("fleet"), workers=2))
"""

from tunnel_sim.fleet.runner import FLEET_FILE, FleetOptions, FleetResult, check_out_dir, run_fleet
from tunnel_sim.fleet.spec import FleetError, FleetSpec, Member, members_of, parse_seeds, parse_vary

__all__ = ["FLEET_FILE", "FleetError", "FleetOptions", "FleetResult", "FleetSpec", "Member", "check_out_dir",
           "members_of", "parse_seeds", "parse_vary", "run_fleet"]
