"""The rig's run states and the operator's commands: what each command may do in each state, and the trip.

:class:`RigControl` is the command half of :class:`tunnel_sim.rig.simulation.RigSimulation` (which holds the
state these methods read and write, and the stepping): commands are applied between two DAQ blocks, change the
set point, the angle, the fixtures or the run state, record events, and are refused with
:class:`CommandRefused` (changing nothing) when they do not fit the state. See
:mod:`tunnel_sim.rig.simulation` for the run states and the fixtures.

Interlocks
----------
A refusal by an interlock names it: the message reads ``<action>: interlock <name>: <why>`` and
:attr:`CommandRefused.interlock` is ``<name>`` (one of :data:`INTERLOCKS`).

- ``emergency_stop``: ``emergency_stop`` latches. The set point goes to zero, a calibration fixture comes
  off, and the fan brakes to zero at ``tunnel.estop_deceleration_mps2`` (a constant deceleration, not the
  lag's spin-down). Every motion command (``start``, ``set_speed``, ``set_alpha``, the two calibrations) is
  refused until ``reset``; ``status``, ``emergency_stop`` (again: accepted, the first cause is kept),
  ``calibrate_end`` and ``end_run`` are not motion and stay allowed. The latch and its cause are in
  :meth:`RigControl.status` and in every published tunnel state.
- ``fan_turning``: ``reset`` is refused while the fan is still braking (speed at or above
  ``tunnel.speed_min_running_mps``). ``reset`` with nothing latched is refused (no interlock: there is
  nothing to reset).
- ``alpha_speed``: ``set_alpha`` to a new angle is refused while the tunnel speed, or the set point the
  running fan is heading to, is above ``mount.alpha_change_max_speed_mps``.
- ``mount_moving``: not a refusal: while the mount turns (at ``mount.slew_rate_deg_per_s``), the fan's
  target is held at or below ``mount.alpha_change_max_speed_mps``; it resumes the set point when the mount
  is in position. ``status`` says so in ``interlocks_active``.

``stop`` sets the speed set point to zero as well (the next ``start`` starts from zero).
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

__all__ = ["INTERLOCKS", "MOTION_COMMANDS", "RUN_STATES", "CommandRefused", "RigControl"]


RUN_STATES = ("idle", "running", "calibrating", "stopped", "alarm")
"""Run states, as in :data:`daq.wire.RunState` (lower case)."""


INTERLOCKS = ("emergency_stop", "fan_turning", "alpha_speed", "mount_moving")
"""The interlocks' names (module docstring)."""

MOTION_COMMANDS = ("start", "set_speed", "set_alpha", "calibrate_accelerometer", "calibrate_strain")
"""Commands refused while the emergency stop is latched."""


class CommandRefused(ValueError):
    """A command that does not fit the rig's state or range; the message says what was wrong. Nothing changed.

    Parameters
    ----------
    message : str
        What was wrong (for an interlock: ``<action>: interlock <name>: <why>``).
    interlock : str, optional
        The interlock that refused it (one of :data:`INTERLOCKS`), or None for a range or state refusal.
    """

    def __init__(self, message: str, interlock: str | None = None) -> None:
        super().__init__(message)
        self.interlock = interlock


def _interlock(action: str, name: str, why: str) -> CommandRefused:
    return CommandRefused(f"{action}: interlock {name}: {why}", interlock=name)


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
    alpha_set_deg: float
    _alpha_from_deg: float
    _alpha_t0_s: float
    estop_latched: bool
    estop_cause: str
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
        """What the fan follows now (:meth:`fan_target_at` the current block boundary), m/s."""
        return self.fan_target_at(self.time_s)

    def fan_target_at(self, t_s: float) -> float:
        """What the fan follows at time ``t_s``: the set point while running, else zero; held at or below the
        angle interlock's speed while the mount turns (``mount_moving``), m/s."""
        if self.run_state != "running" or self.estop_latched:
            return 0.0
        if self.alpha_at(t_s) != self.alpha_set_deg:
            return min(self.speed_set_mps, self.cfg.mount.alpha_change_max_speed_mps)
        return self.speed_set_mps

    @property
    def fan_braking(self) -> bool:
        """True while the emergency-stop brake acts on the fan (latched and the fan not yet at zero)."""
        return self.estop_latched and self.fan_speed_mps > 0.0

    def alpha_at(self, t_s: float) -> float:
        """The mount's angle at simulation time ``t_s`` (>= the last set_alpha), deg: a linear slew to the set angle.

        Parameters
        ----------
        t_s : float
            Simulation time, s.
        """
        delta = self.alpha_set_deg - self._alpha_from_deg
        if delta == 0.0:
            return self.alpha_set_deg
        travel = self.cfg.mount.slew_rate_deg_per_s * max(0.0, t_s - self._alpha_t0_s)
        if travel >= abs(delta):
            return self.alpha_set_deg
        return self._alpha_from_deg + math.copysign(travel, delta)

    @property
    def alpha_deg(self) -> float:
        """The mount's angle at the current block boundary, deg."""
        return self.alpha_at(self.time_s)

    @property
    def mount_moving(self) -> bool:
        """True while the mount has not reached its set angle (at the current block boundary)."""
        return self.alpha_deg != self.alpha_set_deg

    def interlocks_active(self) -> list[str]:
        """Interlocks acting now (:data:`INTERLOCKS`), for the state."""
        out = []
        if self.estop_latched:
            out.append("emergency_stop")
        if self.mount_moving:
            out.append("mount_moving")
        return out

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
            "alpha_set_deg": self.alpha_set_deg,
            "estop_latched": self.estop_latched,
            "estop_cause": self.estop_cause or None,
            "interlocks_active": self.interlocks_active(),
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

    def _check_not_latched(self, action: str) -> None:
        if self.estop_latched:
            raise _interlock(action, "emergency_stop", f"the emergency stop is latched ({self.estop_cause}); "
                             "send reset once the fan has stopped")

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
        self._check_not_latched("set_speed")
        if self.run_state == "calibrating":
            raise CommandRefused("set_speed: a calibration is in progress (tunnel off); send calibrate_end first")
        if self.run_state == "alarm":
            raise CommandRefused("set_speed: the rig is in alarm; acknowledge with stop first")
        self.speed_set_mps = u
        self.segment_id += 1
        return self.status()

    def set_alpha(self, alpha_deg: float) -> dict[str, Any]:
        """Root angle of attack of the mount, deg: the mount turns to it at ``mount.slew_rate_deg_per_s``."""
        self._check_not_finished()
        try:
            a = validate_alpha(self.cfg.mount, alpha_deg)
        except ValueError as exc:
            raise CommandRefused(f"set_alpha: {exc}") from None
        self._check_not_latched("set_alpha")
        if self.run_state in ("calibrating", "alarm"):
            raise CommandRefused(f"set_alpha: not while {self.run_state}"
                                 + ("; send calibrate_end first" if self.run_state == "calibrating" else "; acknowledge with stop first"))
        limit = self.cfg.mount.alpha_change_max_speed_mps
        heading = self.speed_set_mps if self.run_state == "running" else 0.0
        if a != self.alpha_set_deg and max(self.fan_speed_mps, heading) > limit:
            raise _interlock("set_alpha", "alpha_speed",
                             f"the tunnel is at {self.fan_speed_mps:.2f} m/s heading to {heading:g} m/s, above "
                             f"{limit:g} m/s, the highest speed at which the angle may change; slow down first")
        now = self.alpha_deg
        self._alpha_from_deg, self._alpha_t0_s, self.alpha_set_deg = now, self.time_s, a
        self.segment_id += 1
        return self.status()

    def start(self) -> dict[str, Any]:
        """Run the tunnel: the fan follows the set point."""
        self._check_not_finished()
        self._check_not_latched("start")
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
        """Fan to zero (normal spin-down) and the set point to zero, or acknowledge an alarm."""
        self._check_not_finished()
        if self.run_state == "running":
            self.speed_set_mps = 0.0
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
        """Latch the emergency stop, from any state: set point to zero, fixtures off, the fan brakes to zero.

        Publishes an alarm event with the cause; a second ``emergency_stop`` while latched is accepted and keeps
        the first cause. Motion commands are refused until :meth:`reset`.
        """
        self._check_not_finished()
        first = not self.estop_latched
        self.speed_set_mps = 0.0
        if self.run_state == "calibrating":
            self._end_calibration("emergency stop")
        if self.run_state != "alarm":
            self._set_state("stopped", "emergency stop")
        # the mount stops where it is
        here = self.alpha_deg
        self._alpha_from_deg, self._alpha_t0_s, self.alpha_set_deg = here, self.time_s, here
        if first:
            self.estop_latched = True
            self.estop_cause = (f"emergency_stop by the operator at t = {self.time_s:.2f} s, "
                                f"fan at {self.fan_speed_mps:.2f} m/s")
        self.segment_id += 1
        decel = self.cfg.tunnel.estop_deceleration_mps2
        self.emit("alarm", f"emergency stop by the operator: latched, fan braking at {decel:g} m/s^2"
                  + ("" if first else " (already latched)"),
                  {"reason": "emergency_stop", "interlock": "emergency_stop", "latched": True,
                   "cause": self.estop_cause, "deceleration_mps2": decel})
        return self.status()

    def reset(self) -> dict[str, Any]:
        """Clear the emergency-stop latch once the fan has stopped (the rig stays stopped, set point zero)."""
        self._check_not_finished()
        if not self.estop_latched:
            raise CommandRefused("reset: nothing is latched (no emergency stop to reset)")
        off = self.cfg.tunnel.speed_min_running_mps
        if self.fan_speed_mps >= off:
            raise _interlock("reset", "fan_turning", f"the fan is still braking ({self.fan_speed_mps:.2f} m/s); "
                             f"reset once it is below {off:g} m/s")
        cause, self.estop_latched, self.estop_cause = self.estop_cause, False, ""
        self.segment_id += 1
        self.emit("alarm", "emergency stop reset by the operator",
                  {"reason": "reset", "interlock": "emergency_stop", "latched": False, "cause": cause})
        return self.status()

    def calibrate_accelerometer(self, amplitude_m: float, frequency_hz: float) -> dict[str, Any]:
        """Piston calibration: the sensor, off the wing, is moved through ``amplitude_m`` at ``frequency_hz``."""
        self._check_not_finished()
        self._check_not_latched("calibrate_accelerometer")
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
        self._check_not_latched("calibrate_strain")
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
