"""The recording as numpy arrays: one :class:`Run` per run instance, its channels, events and RunInfo.

What :func:`daq.recording.reader.load_recording` returns (:class:`McapRecording`); the per-sample times are rebuilt from
each block's ``t0_s`` and ``sample_period_s``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from daq import wire
from daq.recording.mcapfile import Damage
from daq.recording.sequence import Gap, gaps_in

__all__ = [
    "SensorChannel",
    "TruthChannel",
    "StateChannel",
    "EventRecord",
    "Run",
    "McapRecording",
    "STATE_FIELDS",
]


@dataclass
class SensorChannel:
    """One digitised channel over a run.

    Attributes
    ----------
    name : str
        Channel name (``accelerometer``, ``strain``).
    t_s : ndarray (n,)
        Simulation time of each sample, s (float64).
    values_v : ndarray (n,)
        Digitised values, volts (float32, the exact published numbers).
    sample_period_s : float
        Sample period of the first block, s (``sample_periods_s`` has every block's).
    unit : str
        Unit of ``values_v`` as published (``"V"``).
    range_min_v, range_max_v, resolution_v : float
        Digitiser range and LSB, V; ``bits`` its resolution.
    sequence, block_t0_s, block_samples, sample_periods_s : ndarray (n_blocks,)
        Per block: sequence number, first-sample time (s), sample count, period (s).
    gaps : list of Gap
    malformed_sequence, malformed_t0_s, malformed_samples : ndarray (n_malformed,)
        Blocks kept OUT of the data because their length is not the run's declared block size
        (:func:`daq.recording.sequence.declared_block_samples`): sequence number, first-sample time (s) and
        length. They were received (not gaps), but their samples are not in ``t_s``/``values_v``.
    declared_block_samples : int or None
        The run's declared block size, samples.
    block_offsets : ndarray (n_blocks,) or None
        Loaded without the samples (``load_recording(..., sensor_values=False)``): where each block's samples
        are in ``spill``, samples from its start.
    spill : daq.recording.reader.SampleSpill or None
        The channel's samples, written aside as they were decoded (loaded without the samples).
    """

    name: str
    t_s: np.ndarray
    values_v: np.ndarray
    sample_period_s: float
    unit: str
    range_min_v: float
    range_max_v: float
    resolution_v: float
    bits: int
    sequence: np.ndarray
    block_t0_s: np.ndarray
    block_samples: np.ndarray
    sample_periods_s: np.ndarray
    gaps: list[Gap]
    malformed_sequence: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    malformed_t0_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    malformed_samples: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    declared_block_samples: int | None = None
    block_offsets: np.ndarray | None = None
    spill: Any = None

    @property
    def malformed_spans_s(self) -> list[tuple[float, float]]:
        """Time spans (s) of the malformed blocks: each from its first sample to one declared block later."""
        n = self.declared_block_samples or 0
        return [(float(t0), float(t0 + max(n, int(k)) * self.sample_period_s))
                for t0, k in zip(self.malformed_t0_s, self.malformed_samples)]

    @property
    def sample_rate_hz(self) -> float:
        """1 / sample_period_s, Hz."""
        return 1.0 / self.sample_period_s


@dataclass
class TruthChannel:
    """The simulator's truth over a run (for replay and tests only).

    Attributes
    ----------
    t_s : ndarray (n,)
        Simulation time, s.
    q_modal : ndarray (n, n_modes)
        Modal coordinates, m sqrt(kg).
    tip_deflection_m : ndarray (n,)
        Tip deflection, m (z up).
    speed_mps : ndarray (n,)
        Tunnel speed, m/s.
    sequence, block_t0_s : ndarray (n_blocks,)
    gaps : list of Gap
    """

    t_s: np.ndarray
    q_modal: np.ndarray
    tip_deflection_m: np.ndarray
    speed_mps: np.ndarray
    sample_period_s: float
    sequence: np.ndarray
    block_t0_s: np.ndarray
    gaps: list[Gap]

    @property
    def n_modes(self) -> int:
        return int(self.q_modal.shape[1])


STATE_FIELDS = ("t_s", "speed_set_mps", "speed_mps", "alpha_deg", "air_density_kg_m3", "turbulence_intensity",
                 "turbulence_length_scale_m")


@dataclass
class StateChannel:
    """Tunnel states over a run, one row per message (arrays of shape (n,)).

    ``run_state`` holds the :data:`daq.wire.RunState` numbers; :meth:`run_state_names` the names.
    ``estop_latched`` (bool) is the emergency-stop latch (TunnelState field 14; false in recordings made before
    it existed).
    """

    t_s: np.ndarray
    speed_set_mps: np.ndarray
    speed_mps: np.ndarray
    alpha_deg: np.ndarray
    air_density_kg_m3: np.ndarray
    turbulence_intensity: np.ndarray
    turbulence_length_scale_m: np.ndarray
    run_state: np.ndarray
    segment_id: np.ndarray
    sequence: np.ndarray
    gaps: list[Gap]
    estop_latched: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    def run_state_names(self) -> list[str]:
        return [wire.RunState.name(int(v)) for v in self.run_state]


@dataclass
class EventRecord:
    """One event: simulation time (s), kind name, text, payload (parsed JSON; ``{}`` when empty)."""

    t_s: float
    kind: str
    text: str
    payload: dict[str, Any]
    sequence: int


@dataclass
class Run:
    """Everything recorded of one run of one rig."""

    rig: str
    run_id: str
    info: Any | None = None  # wire.RunInfo message
    instance: int = 0  # > 0: the same run_id restarted (node started again with a fixed --run-id)
    sensors: dict[str, SensorChannel] = field(default_factory=dict)
    truth: TruthChannel | None = None
    state: StateChannel | None = None
    events: list[EventRecord] = field(default_factory=list)

    @property
    def gaps(self) -> list[Gap]:
        """Every gap of the run, over all channels."""
        out: list[Gap] = []
        for ch in self.sensors.values():
            out += ch.gaps
        for ch in (self.truth, self.state):
            if ch is not None:
                out += ch.gaps
        out += gaps_in(f"{wire.event_key(self.rig)}", self.run_id, np.array([e.sequence for e in self.events], np.int64),
                        np.array([e.t_s for e in self.events]))
        return out

    @property
    def config_toml(self) -> str | None:
        return self.info.config_toml if self.info is not None else None


@dataclass
class McapRecording:
    """A recording: its files, its runs (in order of first appearance), its MCAP metadata records, its damage."""

    paths: list[Path]
    runs: list[Run]
    metadata: list[tuple[str, dict[str, str]]]
    damage: list[Damage] = field(default_factory=list)
    spill: Any = None  # loaded without the samples: the channels' spills (list of daq.recording.reader.SampleSpill)

    def run(self, run_id: str | None = None, rig: str | None = None, instance: int | None = None) -> Run:
        """The run ``run_id`` (or the only run, optionally of one ``rig``); ValueError if ambiguous/absent.

        ``instance`` picks one of several runs that share a run_id (a node restarted with a fixed run id).
        """
        runs = [r for r in self.runs if (rig is None or r.rig == rig) and (run_id is None or r.run_id == run_id)
                and (instance is None or r.instance == instance)]
        if len(runs) == 1:
            return runs[0]
        have = [f"{r.rig}/{r.run_id}" + (f"#{r.instance}" if r.instance else "") for r in self.runs]
        if not runs:
            raise ValueError(f"no run {run_id or ''} {('of rig ' + rig) if rig else ''} in the recording; runs: {have}")
        raise ValueError(f"the recording holds {len(runs)} matching runs {have}; pass run_id (and instance)")
