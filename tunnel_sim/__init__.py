"""The virtual delta-wing flutter tunnel: the physics of Attar, Dowell & Tang and the rig around it.

Subpackages
-----------
structure
    Finite-element plate modes and the von Karman nonlinearity (Section 2.1).
aero
    Discrete-time unsteady vortex lattice and its eigenmode reduced-order model (Sections 2.2, 2.4).
aeroelastic
    Coupled system, flutter, static equilibrium at angle of attack, limit cycles (Sections 2.3-2.5, 4), in
    rooms: model, options, marchers, solvers.
rig, node, campaign
    The tunnel around the wing, its Zenoh node, whole campaigns.
storage, outputs
    The caches' file format; the theory's figures and files.
"""

from daq.moved import install as _install_moved

__version__ = "0.1.0"

_MOVED_MODULES: dict[str, str] = {
    "tunnel_sim.aeroelastic.aero_options": "tunnel_sim.aeroelastic.options.aero_options",
    "tunnel_sim.aeroelastic.build": "tunnel_sim.aeroelastic.options.build",
    "tunnel_sim.aeroelastic.flutter": "tunnel_sim.aeroelastic.solvers.flutter",
    "tunnel_sim.aeroelastic.geometric_march": "tunnel_sim.aeroelastic.marchers.geometric_march",
    "tunnel_sim.aeroelastic.inplane_study": "tunnel_sim.studies.inplane_study",
    "tunnel_sim.aeroelastic.kernels": "tunnel_sim.aeroelastic.marchers.kernels",
    "tunnel_sim.aeroelastic.lco": "tunnel_sim.aeroelastic.solvers.lco",
    "tunnel_sim.aeroelastic.lco_response": "tunnel_sim.aeroelastic.marchers.lco_response",
    "tunnel_sim.aeroelastic.march_arguments": "tunnel_sim.aeroelastic.model.march_arguments",
    "tunnel_sim.aeroelastic.marching": "tunnel_sim.aeroelastic.marchers.marching",
    "tunnel_sim.aeroelastic.option_march": "tunnel_sim.aeroelastic.marchers.option_march",
    "tunnel_sim.aeroelastic.root_tracking": "tunnel_sim.aeroelastic.solvers.root_tracking",
    "tunnel_sim.aeroelastic.roots": "tunnel_sim.aeroelastic.model.roots",
    "tunnel_sim.aeroelastic.static": "tunnel_sim.aeroelastic.model.static",
    "tunnel_sim.aeroelastic.stepper": "tunnel_sim.aeroelastic.marchers.stepper",
    "tunnel_sim.aeroelastic.system": "tunnel_sim.aeroelastic.model.system",
    "tunnel_sim.aeroelastic.theory": "tunnel_sim.aeroelastic.solvers.theory",
    "tunnel_sim.aeroelastic.vortex_lift": "tunnel_sim.aeroelastic.options.vortex_lift",
    "tunnel_sim.aeroelastic.vortex_lift_kernel": "tunnel_sim.aeroelastic.options.vortex_lift_kernel",
    "tunnel_sim.aeroelastic.wash_kernel": "tunnel_sim.aeroelastic.marchers.wash_kernel",
    "tunnel_sim.npz_store": "tunnel_sim.storage.npz_store",
    "tunnel_sim.plots": "tunnel_sim.outputs.plots",
    "tunnel_sim.rom_cache": "tunnel_sim.aero.rom_cache",
    "tunnel_sim.theory_outputs": "tunnel_sim.outputs.theory_outputs",
}
"""Old dotted paths of the flat layout -> their new rooms; importing an old path names the new one."""

_install_moved(_MOVED_MODULES)

# Public names, loaded on first use (PEP 562): importing the package stays cheap.

from typing import TYPE_CHECKING as _TYPE_CHECKING

from daq.faces import lazy_face as _lazy_face

if _TYPE_CHECKING:
    from tunnel_sim.config import SimConfig, ConfigError
    from tunnel_sim.config_toml import load_config, config_from_dict, config_to_dict, dump_toml
    from tunnel_sim.aeroelastic.options.build import AeroelasticSetup, build_setup
    from tunnel_sim.aeroelastic.model.roots import root_sweep, RootSweep
    from tunnel_sim.aeroelastic.model.static import static_equilibrium
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record, FlutterRecord, theory_dataset
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco
    from tunnel_sim.rig.simulation import RigSimulation
    from tunnel_sim.node.node import TunnelNode
    from tunnel_sim.node.commands import parse_script
    from tunnel_sim.campaign.plan import CampaignPlan, QUICK_PLAN, PAPER_PLAN
    from tunnel_sim.campaign.options import CampaignOptions, CampaignResult, CampaignError
    from tunnel_sim.campaign.runner import run_campaign
    from tunnel_sim.client.state import RigState
    from tunnel_sim.client.tunnel import NoReply, Refused, Tunnel

_PUBLIC_MODULE_OF = {
    "SimConfig": "config",
    "ConfigError": "config",
    "load_config": "config_toml",
    "config_from_dict": "config_toml",
    "config_to_dict": "config_toml",
    "dump_toml": "config_toml",
    "AeroelasticSetup": "aeroelastic.options.build",
    "build_setup": "aeroelastic.options.build",
    "root_sweep": "aeroelastic.model.roots",
    "RootSweep": "aeroelastic.model.roots",
    "static_equilibrium": "aeroelastic.model.static",
    "flutter_record": "aeroelastic.solvers.theory",
    "FlutterRecord": "aeroelastic.solvers.theory",
    "theory_dataset": "aeroelastic.solvers.theory",
    "simulate_lco": "aeroelastic.solvers.lco",
    "RigSimulation": "rig.simulation",
    "TunnelNode": "node.node",
    "parse_script": "node.commands",
    "CampaignPlan": "campaign.plan",
    "QUICK_PLAN": "campaign.plan",
    "PAPER_PLAN": "campaign.plan",
    "CampaignOptions": "campaign.options",
    "CampaignResult": "campaign.options",
    "CampaignError": "campaign.options",
    "run_campaign": "campaign.runner",
    "Tunnel": "client.tunnel",
    "RigState": "client.state",
    "Refused": "client.tunnel",
    "NoReply": "client.tunnel",
}

__all__ = [
    "SimConfig",
    "ConfigError",
    "load_config",
    "config_from_dict",
    "config_to_dict",
    "dump_toml",
    "AeroelasticSetup",
    "build_setup",
    "root_sweep",
    "RootSweep",
    "static_equilibrium",
    "flutter_record",
    "FlutterRecord",
    "theory_dataset",
    "simulate_lco",
    "RigSimulation",
    "TunnelNode",
    "parse_script",
    "CampaignPlan",
    "QUICK_PLAN",
    "PAPER_PLAN",
    "CampaignOptions",
    "CampaignResult",
    "CampaignError",
    "run_campaign",
    "Tunnel",
    "RigState",
    "Refused",
    "NoReply",
]


__getattr__, __dir__ = _lazy_face(globals(), _PUBLIC_MODULE_OF)
