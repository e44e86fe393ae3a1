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

from daq._moved import install as _install_moved

__version__ = "0.1.0"

MOVED_MODULES: dict[str, str] = {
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

_install_moved(MOVED_MODULES)
