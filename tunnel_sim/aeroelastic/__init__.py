"""The coupled aeroelastic model: discrete-time system, flutter, static equilibrium, limit cycles.

The names below are loaded on first use (PEP 562), so that importing one module of the package, e.g.
:mod:`tunnel_sim.aeroelastic.options.build` for a flutter search, does not load the others (the marcher loads numba,
the flutter search scipy.optimize).
"""

from typing import TYPE_CHECKING as _TYPE_CHECKING

from daq.faces import lazy_face as _lazy_face

if _TYPE_CHECKING:
    from tunnel_sim.aeroelastic.solvers.flutter import FlutterPoint, find_flutter, find_flutter_refined, growth_rate
    from tunnel_sim.aeroelastic.model.roots import RootSweep, root_sweep, roots_at_speed
    from tunnel_sim.aeroelastic.marchers.marching import MarchResult, MarchState, NewtonDivergence, march
    from tunnel_sim.aeroelastic.model.static import StaticDivergence, StaticState, static_equilibrium
    from tunnel_sim.aeroelastic.model.system import AeroelasticModel, AeroelasticSystem, ModalStructure

_MODULE_OF = {
    "AeroelasticModel": "model.system",
    "AeroelasticSystem": "model.system",
    "ModalStructure": "model.system",
    "MarchState": "marchers.marching",
    "MarchResult": "marchers.marching",
    "march": "marchers.marching",
    "NewtonDivergence": "marchers.marching",
    "StaticState": "model.static",
    "StaticDivergence": "model.static",
    "static_equilibrium": "model.static",
    "roots_at_speed": "model.roots",
    "root_sweep": "model.roots",
    "RootSweep": "model.roots",
    "find_flutter": "solvers.flutter",
    "find_flutter_refined": "solvers.flutter",
    "growth_rate": "solvers.flutter",
    "FlutterPoint": "solvers.flutter",
}

__all__ = [
    "AeroelasticModel",
    "AeroelasticSystem",
    "ModalStructure",
    "MarchState",
    "MarchResult",
    "march",
    "NewtonDivergence",
    "StaticState",
    "StaticDivergence",
    "static_equilibrium",
    "roots_at_speed",
    "root_sweep",
    "RootSweep",
    "find_flutter",
    "find_flutter_refined",
    "growth_rate",
    "FlutterPoint",
]


__getattr__, __dir__ = _lazy_face(globals(), _MODULE_OF)
