"""What one DAQ block of the rig simulation produces: sensor blocks, a truth block, tunnel states and events.

Plain records (arrays and numbers, no I/O) returned by :meth:`tunnel_sim.rig.simulation.RigSimulation.step_block`;
the node (:mod:`tunnel_sim.node.node`) turns them into :mod:`daq.wire` messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tunnel_sim.arrays import Array

__all__ = ["SensorBlockData", "TruthBlockData", "StateData", "EventData", "BlockOutput"]


@dataclass(frozen=True)
class SensorBlockData:
    """One block of one digitised channel.

    Attributes
    ----------
    channel : str
        ``"accelerometer"`` or ``"strain"``.
    sequence : int
        Block number of this channel in the run, from 0.
    t0_s : float
        Simulation time of ``volts[0]``, s.
    sample_period_s : float
        1 / fs, s.
    volts : ndarray of float32, shape (N,)
        Digitised (clipped, quantised) output, V.
    clipped : int
        Number of samples whose converter code saturated.
    """

    channel: str
    sequence: int
    t0_s: float
    sample_period_s: float
    volts: NDArray[np.float32]
    clipped: int


@dataclass(frozen=True)
class TruthBlockData:
    """The simulator's truth over one block, decimated to the truth rate.

    Attributes
    ----------
    sequence : int
    t0_s : float
        Time of the first sample, s.
    sample_period_s : float
        s.
    q_modal : ndarray, shape (m, n)
        Modal coordinates in the structural model's (mass-normalised, unloaded) basis, m sqrt(kg).
    qdot_modal : ndarray, shape (m, n)
        Their rates, m sqrt(kg)/s (not on the wire; for tests).
    tip_deflection_m : ndarray, shape (m,)
        w at the plate tip, m, z up.
    speed_mps : ndarray, shape (m,)
        Actual (lagged) tunnel speed, m/s.
    """

    sequence: int
    t0_s: float
    sample_period_s: float
    q_modal: Array
    qdot_modal: Array
    tip_deflection_m: Array
    speed_mps: Array


@dataclass(frozen=True)
class StateData:
    """Tunnel state at one instant (see :data:`daq.wire.TunnelState`)."""

    sequence: int
    t_s: float
    speed_set_mps: float
    speed_mps: float
    alpha_deg: float
    air_density_kg_m3: float
    turbulence_intensity: float
    turbulence_length_scale_m: float
    turbulence_spectrum: str
    run_state: str
    segment_id: int
    estop_latched: bool = False
    estop_cause: str = ""


@dataclass(frozen=True)
class EventData:
    """Something that happened (see :data:`daq.wire.Event`); ``kind`` is a lower-case EventKind name."""

    sequence: int
    t_s: float
    kind: str
    text: str
    payload: dict[str, Any]


@dataclass
class BlockOutput:
    """What one DAQ block produced: sensor blocks, a truth block, states and events (in time order)."""

    index: int
    t0_s: float
    sensors: list[SensorBlockData]
    truth: TruthBlockData
    states: list[StateData]
    events: list[EventData] = field(default_factory=list)
