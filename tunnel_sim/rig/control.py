"""The rig's run states and the operator's commands: what each command may do in each state, and the trip.

:class:`RigControl` is the command half of :class:`tunnel_sim.rig.simulation.RigSimulation` (which holds the
state these methods read and write, and the stepping): commands are applied between two DAQ blocks, change the
set point, the angle, the fixtures or the run state, record events, and are refused with
:class:`CommandRefused` (changing nothing) when they do not fit the state. See
:mod:`tunnel_sim.rig.simulation` for the run states and the fixtures.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tunnel_sim.aeroelastic.marchers.stepper import AeroelasticStepper
from tunnel_sim.arrays import Array
from tunnel_sim.config import SimConfig
from tunnel_sim.rig.blocks import EventData
from tunnel_sim.rig.fan import validate_alpha, validate_speed
from tunnel_sim.rig.fixtures import PistonSetting, static_load_calibration

__all__ = ["RUN_STATES", "CommandRefused", "RigControl"]


RUN_STATES = ("idle", "running", "calibrating", "stopped", "alarm")
"""Run states, as in :data:`daq.wire.RunState` (lower case)."""


class CommandRefused(ValueError):
    """A command that does not fit the rig's state or range; the message says what was wrong. Nothing changed."""


class RigControl:
    """Run states, events and commands of the rig (the state lives in :class:`RigSimulation`)."""

    # state held by the simulation (set in RigSimulation.__init__)
    cfg: SimConfig
    setup: Any
    seed: int
    aero_model: str
    fs_hz: float
    block_samples: int
    n_modes: int
    thickness_m: float
    stepper: AeroelasticStepper
    basis: Array
    tip_mode_values: Array
    static_modal: Any
    run_state: str
    speed_set_mps: float
    alpha_deg: float
    fan_speed_mps: float
    segment_id: int
    block_index: int
    finished: bool
    _piston: PistonSetting | None
    _static_q: Array | None
    _static_event: dict[str, Any] | None
    _pre_calibration_state: str
    _events: list[EventData]
    _event_seq: int
    _rows_next: int

    # stepping, provided by the simulation
    def _reseat(self, q: Array, v: Array, index: int) -> None:
        raise NotImplementedError

    def _drop_rows_from(self, index: int) -> None:
        raise NotImplementedError

    def _boundary_index(self) -> int:
        raise NotImplementedError

    # ------------------------------------------------------------------ events and state
    def emit(self, kind: str, text: str, payload: dict[str, Any] | None = None, t_s: float | None = None) -> EventData:
        """Record an event at ``t_s`` (default: the current block boundary); published with the next block."""
        ev = EventData(self._event_seq, self.time_s if t_s is None else float(t_s), kind, text, dict(payload or {}))
        self._event_seq += 1
        self._events.append(ev)
        return ev

    def take_events(self) -> list[EventData]:
        """Events recorded since the last call, in order."""
        out, self._events = self._events, []
        return out

    @property
    def time_s(self) -> float:
        """Simulation time of the current block boundary, s."""
        return self.block_index * self.block_samples / self.fs_hz

    @property
    def fan_target_mps(self) -> float:
        """What the fan follows: the set point while running, else zero."""
        return self.speed_set_mps if self.run_state == "running" else 0.0

    def status(self) -> dict[str, Any]:
        """The rig's state as a JSON-ready dict (SI units in the keys)."""
        q = self.stepper.state.q @ self.basis.T if self._static_q is None else self._static_q
        tip = float(q @ self.tip_mode_values)
        return {
            "run_state": self.run_state,
            "t_s": self.time_s,
            "block_index": self.block_index,
            "speed_set_mps": self.speed_set_mps,
            "speed_mps": self.fan_speed_mps,
            "alpha_deg": self.alpha_deg,
            "segment_id": self.segment_id,
            "tip_deflection_m": tip if math.isfinite(tip) else None,
            "calibration": ("piston" if self._piston is not None else "static_load" if self._static_q is not None else None),
            "aero_model": self.aero_model,
            "seed": self.seed,
            "finished": self.finished,
        }

    def _set_state(self, new: str, reason: str, t_s: float | None = None) -> None:
        if new != self.run_state:
            old, self.run_state = self.run_state, new
            self.emit("state_change", f"{old} -> {new}: {reason}", {"state": new, "previous": old, "reason": reason}, t_s)

    def _check_not_finished(self) -> None:
        if self.finished:
            raise CommandRefused("the run has ended (end_run); start a new node for a new run")

    def _check_tunnel_off(self, action: str) -> None:
        if self.run_state == "running":
            raise CommandRefused(f"{action}: the tunnel is running; stop it first (the fixtures need the tunnel off)")
        if self.run_state == "calibrating":
            raise CommandRefused(f"{action}: a calibration is in progress; send calibrate_end first")
        if self.run_state == "alarm":
            raise CommandRefused(f"{action}: the rig is in alarm; acknowledge with stop first")
        off = self.cfg.tunnel.speed_min_running_mps
        if self.fan_speed_mps >= off:
            raise CommandRefused(f"{action}: the fan is still spinning down ({self.fan_speed_mps:.2f} m/s); "
                                 f"wait until it is below {off:g} m/s")

    # ------------------------------------------------------------------ commands
    def set_speed(self, speed_mps: float) -> dict[str, Any]:
        """Tunnel speed set point, m/s (the fan follows it with its lag while running)."""
        self._check_not_finished()
        try:
            u = validate_speed(self.cfg.tunnel, speed_mps)
        except ValueError as exc:
            raise CommandRefused(f"set_speed: {exc}") from None
        if self.run_state == "calibrating":
            raise CommandRefused("set_speed: a calibration is in progress (tunnel off); send calibrate_end first")
        if self.run_state == "alarm":
            raise CommandRefused("set_speed: the rig is in alarm; acknowledge with stop first")
        self.speed_set_mps = u
        self.segment_id += 1
        return self.status()

    def set_alpha(self, alpha_deg: float) -> dict[str, Any]:
        """Root angle of attack of the mount, deg."""
        self._check_not_finished()
        try:
            a = validate_alpha(self.cfg.mount, alpha_deg)
        except ValueError as exc:
            raise CommandRefused(f"set_alpha: {exc}") from None
        if self.run_state in ("calibrating", "alarm"):
            raise CommandRefused(f"set_alpha: not while {self.run_state}"
                                 + ("; send calibrate_end first" if self.run_state == "calibrating" else "; acknowledge with stop first"))
        self.alpha_deg = a
        self.segment_id += 1
        return self.status()

    def start(self) -> dict[str, Any]:
        """Run the tunnel: the fan follows the set point."""
        self._check_not_finished()
        if self.run_state == "running":
            raise CommandRefused("start: the tunnel is already running")
        if self.run_state == "calibrating":
            raise CommandRefused("start: a calibration is in progress; send calibrate_end first")
        if self.run_state == "alarm":
            raise CommandRefused("start: the rig is in alarm; acknowledge with stop first")
        self._set_state("running", "start")
        self.segment_id += 1
        return self.status()

    def stop(self) -> dict[str, Any]:
        """Fan to zero (normal spin-down), or acknowledge an alarm."""
        self._check_not_finished()
        if self.run_state == "running":
            self._set_state("stopped", "stop")
        elif self.run_state == "alarm":
            self._reseat(np.zeros(self.n_modes), np.zeros(self.n_modes), self._rows_next)
            self._set_state("stopped", "alarm acknowledged")
        elif self.run_state == "calibrating":
            raise CommandRefused("stop: a calibration is in progress; send calibrate_end first")
        else:
            raise CommandRefused(f"stop: the tunnel is not running (state {self.run_state})")
        self.segment_id += 1
        return self.status()

    def emergency_stop(self) -> dict[str, Any]:
        """Set point to zero and fixtures off, from any state; publishes an alarm event."""
        self._check_not_finished()
        self.speed_set_mps = 0.0
        if self.run_state == "calibrating":
            self._end_calibration("emergency stop")
        if self.run_state != "alarm":
            self._set_state("stopped", "emergency stop")
        self.segment_id += 1
        self.emit("alarm", "emergency stop by the operator: fan set point to zero", {"reason": "emergency_stop"})
        return self.status()

    def calibrate_accelerometer(self, amplitude_m: float, frequency_hz: float) -> dict[str, Any]:
        """Piston calibration: the sensor, off the wing, is moved through ``amplitude_m`` at ``frequency_hz``."""
        self._check_not_finished()
        self._check_tunnel_off("calibrate_accelerometer")
        nyq = 0.5 * self.fs_hz
        if not (amplitude_m > 0.0 and amplitude_m <= 0.05):
            raise CommandRefused(f"calibrate_accelerometer: amplitude_m {amplitude_m:g} m is outside the piston's "
                                 "range (0, 0.05] m")
        if not (0.0 < frequency_hz < nyq):
            raise CommandRefused(f"calibrate_accelerometer: frequency_hz {frequency_hz:g} Hz is outside (0, {nyq:g}) Hz "
                                 "(the DAQ's Nyquist frequency)")
        self._piston = PistonSetting(float(amplitude_m), float(frequency_hz), self.time_s)
        self._pre_calibration_state = self.run_state
        self._set_state("calibrating", "piston on the accelerometer")
        self.segment_id += 1
        self.emit("calibration", f"piston: {amplitude_m * 1e3:g} mm at {frequency_hz:g} Hz", self._piston.event())
        return self.status()

    def calibrate_strain(self, tip_deflection_m: float) -> dict[str, Any]:
        """Static-load calibration: a tip load holds the tip at ``tip_deflection_m`` while the gauge is read."""
        self._check_not_finished()
        self._check_tunnel_off("calibrate_strain")
        limit = self.cfg.protection.max_tip_deflection_over_h * self.thickness_m
        if tip_deflection_m == 0.0 or abs(tip_deflection_m) > limit:
            raise CommandRefused(f"calibrate_strain: tip_deflection_m {tip_deflection_m:g} m must be non-zero and "
                                 f"within +/- {limit:g} m (the protection limit)")
        bc = self.cfg.structure.inplane_bc
        st = self.setup.structure
        try:
            cal = static_load_calibration(
                float(tip_deflection_m), self.static_modal, self.thickness_m,
                math.radians(self.cfg.instruments.strain_gauge.angle_deg), tuple(self.setup.tip_point_m),
                nonlinear_force=lambda q: st.nonlinear_force(q, bc), nonlinear_tangent=lambda q: st.nonlinear_tangent(q, bc))
        except ValueError as exc:
            raise CommandRefused(f"calibrate_strain: {exc}") from None
        self._pre_calibration_state = self.run_state
        self._static_q = np.asarray(cal.q_modal, dtype=float)
        self._static_event = cal.event()
        self._drop_rows_from(self._boundary_index())
        self._set_state("calibrating", "static tip load on")
        self.segment_id += 1
        self.emit("calibration", f"static load: tip at {tip_deflection_m * 1e3:g} mm ({cal.load_n:.4g} N)", cal.event())
        return self.status()

    def calibrate_end(self) -> dict[str, Any]:
        """Remove the fixture (piston off; static load released from its shape at rest)."""
        self._check_not_finished()
        if self.run_state != "calibrating":
            raise CommandRefused(f"calibrate_end: no calibration in progress (state {self.run_state})")
        self._end_calibration("calibrate_end")
        self.segment_id += 1
        return self.status()

    def _end_calibration(self, reason: str) -> None:
        if self._piston is not None:
            self._piston = None
        if self._static_q is not None:
            q = self._static_q
            self._static_q = None
            self._reseat(q, np.zeros(self.n_modes), self._rows_next)
            self.emit("calibration", "static load released",
                      {"fixture": "static_load", "tip_deflection_m": 0.0, "load_n": 0.0})
        back = self._pre_calibration_state if self._pre_calibration_state in ("idle", "stopped") else "stopped"
        self._set_state(back, reason)

    def end_run(self) -> dict[str, Any]:
        """End the run: publishes the run-end event; every later command is refused."""
        self._check_not_finished()
        if self.run_state == "calibrating":
            self._end_calibration("end_run")
        self.speed_set_mps = 0.0
        self.finished = True
        self.emit("run_end", "run ended", {"blocks": self.block_index})
        return self.status()

    # ------------------------------------------------------------------ protection
    def _trip(self, reason: str) -> None:
        """Protection: fan to zero, plate reset to rest (held in still air), alarm event."""
        self.speed_set_mps = 0.0
        self._piston = None
        self._static_q = None
        index = self._rows_next
        self._reseat(np.zeros(self.n_modes), np.zeros(self.n_modes), index)
        t_trip = index / self.fs_hz  # the first DAQ sample of the plate at rest
        self.emit("alarm", reason, {"reason": reason, "tip_deflection_m_limit":
                                    self.cfg.protection.max_tip_deflection_over_h * self.thickness_m}, t_trip)
        self._set_state("alarm", "protection tripped", t_trip)
        self.segment_id += 1
