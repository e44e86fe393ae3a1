"""Fleets of campaigns on Dask: many ``tunnel-sim campaign`` members (seeds x ``--vary`` values), each in its own
process group on its own Zenoh endpoint, on a ``LocalCluster`` or an existing scheduler; ``fleet.json`` lists
every member, its status and its results.

Typical use from Python::

    from pathlib import Path
    from tunnel_sim import CampaignPlan, dump_toml, load_config
    from tunnel_sim.fleet import FleetOptions, FleetSpec, run_fleet

    base = load_config(None)
    spec = FleetSpec(seeds=(1, 2, 3), vary={"structure.modal_damping": (0.02, 0.04)}, model="rom",
                     plan=CampaignPlan(alphas_deg=(0.0,), speeds_mps=(44.0, 46.0, 48.0, 50.0), dwell_s=12.0),
                     base_config_toml=dump_toml(base))
    result = run_fleet(spec, base, FleetOptions(out_dir=Path("fleet"), workers=2))

The names load on first use (PEP 562): a member's process-group guard (``python -m tunnel_sim.fleet.guard``,
started once per member) and a worker's import of :mod:`tunnel_sim.fleet.member` do not pull in the runner,
the configuration and ``distributed`` through this package.
"""

from typing import TYPE_CHECKING as _TYPE_CHECKING

from daq.faces import lazy_face as _lazy_face

if _TYPE_CHECKING:
    from tunnel_sim.fleet.runner import FLEET_FILE, FleetOptions, FleetResult, check_out_dir, run_fleet
    from tunnel_sim.fleet.spec import FleetError, FleetSpec, Member, members_of, parse_seeds, parse_vary

_MODULE_OF = {name: "runner" for name in ("FLEET_FILE", "FleetOptions", "FleetResult", "check_out_dir", "run_fleet")}
_MODULE_OF.update({name: "spec" for name in ("FleetError", "FleetSpec", "Member", "members_of", "parse_seeds",
                                             "parse_vary")})

__all__ = ["FLEET_FILE", "FleetError", "FleetOptions", "FleetResult", "FleetSpec", "Member", "check_out_dir",
           "members_of", "parse_seeds", "parse_vary", "run_fleet"]

__getattr__, __dir__ = _lazy_face(globals(), _MODULE_OF)
