"""The rig's state as the node reports it (the ``state`` of an ok reply), as a typed object with a one-line summary."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

__all__ = ["RigState", "StateError"]


class StateError(ValueError):
    """A reply state that lacks a field or has one of the wrong type (the message names it)."""


def _number(d: Mapping[str, Any], key: str) -> float:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise StateError(f"rig state: {key} must be a finite number, got {str(v)[:40]!r}")
    return float(v)


def _optional_number(d: Mapping[str, Any], key: str) -> float | None:
    return None if d.get(key) is None else _number(d, key)


@dataclass(frozen=True)
class RigState:
    """One ``status`` of the node (SI units in the names).

    Attributes
    ----------
    run_state : str
        ``idle``, ``running``, ``calibrating``, ``stopped`` or ``alarm``.
    t_s : float
        Simulation time of the block boundary the command acted at, s.
    block_index : int
        DAQ blocks stepped so far.
    speed_set_mps, speed_mps : float
        Fan set point and actual tunnel speed, m/s.
    alpha_set_deg, alpha_deg : float
        The mount's set angle and where it is (it slews), deg.
    estop_latched : bool
        The emergency stop is latched (motion refused until ``reset``).
    estop_cause : str or None
        Why it latched.
    interlocks_active : tuple of str
        Interlocks acting now (``emergency_stop``, ``mount_moving``).
    segment_id : int
        Dwell id (increments at every set-point change).
    tip_deflection_m : float or None
        The plate's tip deflection (simulator truth), m.
    calibration : str or None
        ``piston`` or ``static_load`` while a fixture is on.
    finished : bool
        The run has ended.
    run_id : str
    extra : dict
        Every other field of the reply (``clock``, ``aero_model``, ``seed``, ...).
    """

    run_state: str
    t_s: float
    block_index: int
    speed_set_mps: float
    speed_mps: float
    alpha_set_deg: float
    alpha_deg: float
    estop_latched: bool
    estop_cause: str | None
    interlocks_active: tuple[str, ...]
    segment_id: int
    tip_deflection_m: float | None
    calibration: str | None
    finished: bool
    run_id: str
    extra: dict[str, Any] = field(default_factory=dict)

    _KNOWN = ("run_state", "t_s", "block_index", "speed_set_mps", "speed_mps", "alpha_set_deg", "alpha_deg",
              "estop_latched", "estop_cause", "interlocks_active", "segment_id", "tip_deflection_m", "calibration",
              "finished", "run_id")

    @classmethod
    def from_reply(cls, state: Mapping[str, Any]) -> "RigState":
        """Build from an ok reply's ``state`` dict.

        Raises
        ------
        StateError
            A field missing or of the wrong type.
        """
        if not isinstance(state, Mapping):
            raise StateError(f"rig state must be an object, got {type(state).__name__}")
        for key in ("run_state", "run_id"):
            if not isinstance(state.get(key), str):
                raise StateError(f"rig state: {key} must be a string, got {str(state.get(key))[:40]!r}")
        for key in ("estop_latched", "finished"):
            if not isinstance(state.get(key), bool):
                raise StateError(f"rig state: {key} must be true or false, got {str(state.get(key))[:40]!r}")
        active = state.get("interlocks_active")
        if not isinstance(active, list) or not all(isinstance(a, str) for a in active):
            raise StateError("rig state: interlocks_active must be a list of names")
        cause, cal = state.get("estop_cause"), state.get("calibration")
        if cause is not None and not isinstance(cause, str) or cal is not None and not isinstance(cal, str):
            raise StateError("rig state: estop_cause and calibration must be strings or null")
        return cls(run_state=state["run_state"], t_s=_number(state, "t_s"), block_index=int(_number(state, "block_index")),
                   speed_set_mps=_number(state, "speed_set_mps"), speed_mps=_number(state, "speed_mps"),
                   alpha_set_deg=_number(state, "alpha_set_deg"), alpha_deg=_number(state, "alpha_deg"),
                   estop_latched=state["estop_latched"], estop_cause=cause, interlocks_active=tuple(active),
                   segment_id=int(_number(state, "segment_id")),
                   tip_deflection_m=_optional_number(state, "tip_deflection_m"), calibration=cal,
                   finished=state["finished"], run_id=state["run_id"],
                   extra={k: v for k, v in state.items() if k not in cls._KNOWN})

    @property
    def mount_moving(self) -> bool:
        """The mount has not reached its set angle."""
        return self.alpha_deg != self.alpha_set_deg

    def summary(self) -> str:
        """The state in a few words, one line: ``running, fan 12.3 m/s (set 20), alpha 1.00 deg, t = 3.4 s``."""
        parts = [self.run_state, f"fan {self.speed_mps:.1f} m/s (set {self.speed_set_mps:g})",
                 f"alpha {self.alpha_deg:.2f} deg" + (f" -> {self.alpha_set_deg:g}" if self.mount_moving else "")]
        if self.estop_latched:
            parts.append("E-STOP LATCHED (reset to clear)")
        if self.calibration:
            parts.append(f"fixture {self.calibration}")
        if self.finished:
            parts.append("run ended")
        parts.append(f"t = {self.t_s:.1f} s")
        return ", ".join(parts)
