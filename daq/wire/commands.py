"""The command envelope: a JSON query on ``vwt/<rig>/cmd`` and its one reply, encoded and checked both ways.

A query carries ``{"action": "<name>", <params>}``; the reply is ``{"ok": true, "state": {...}}`` or
``{"ok": false, "error": "<what was wrong>"}``. :data:`COMMAND_PARAMS` names the actions and their parameters
(with units). A refusal by one of the node's interlocks reads ``refused: <action>: interlock <name>: <why>``
(:data:`INTERLOCK_ERROR`; ``emergency_stop`` latches until ``reset``). Range checks (speed range, angle range, the current run state) are the node's; the envelope
checks only the shape and that numbers are finite. Part of the node-DAQ contract, imported through
:mod:`daq.wire`.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Mapping

from daq.wire.messages import WireError

__all__ = ["CommandError", "COMMAND_PARAMS", "INTERLOCK_ERROR", "refusing_interlock", "encode_command", "decode_command", "encode_reply_ok",
           "encode_reply_error", "decode_reply"]


class CommandError(WireError):
    """A command or reply payload that does not follow the command envelope."""


COMMAND_PARAMS: dict[str, dict[str, str]] = {
    "status": {},
    "start": {},
    "stop": {},
    "emergency_stop": {},
    "reset": {},
    "end_run": {},
    "set_speed": {"speed_mps": "tunnel speed set point, m/s"},
    "set_alpha": {"alpha_deg": "root angle of attack, deg"},
    "calibrate_accelerometer": {
        "amplitude_m": "piston displacement amplitude, m",
        "frequency_hz": "piston frequency, Hz",
    },
    "calibrate_strain": {"tip_deflection_m": "static-load tip deflection, m"},
    "calibrate_end": {},
}
"""Actions of the command queryable -> their parameters (all required, all finite numbers) with units.

The node may accept more actions by passing its own table to :func:`decode_command`."""

_ENVELOPE_KEYS = ("action",)

INTERLOCK_ERROR = re.compile(r"^refused: (?P<action>[a-z_]+): interlock (?P<interlock>[a-z_]+): ")
"""How an error reply names the interlock that refused the command (groups ``action`` and ``interlock``)."""


def refusing_interlock(error: str) -> str | None:
    """The interlock named by an error reply's text, or None when no interlock refused it."""
    m = INTERLOCK_ERROR.match(error) if isinstance(error, str) else None
    return m.group("interlock") if m else None


def _reject_constant(name: str) -> Any:
    raise CommandError(f"non-finite number {name} in JSON payload")


def _loads(data: bytes | str, what: str) -> Any:
    if isinstance(data, (bytes, bytearray, memoryview)):
        try:
            text = bytes(data).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise CommandError(f"{what} is not UTF-8 text: {exc}") from exc
    else:
        text = str(data)
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise CommandError(f"{what} is not valid JSON ({exc.msg} at position {exc.pos}): {text[:80]!r}") from exc
    except CommandError:
        raise  # a non-finite constant (parse_constant)
    except RecursionError:
        raise CommandError(f"{what} is nested too deeply to decode") from None
    except ValueError as exc:  # e.g. an integer beyond the interpreter's integer-string digit limit
        raise CommandError(f"{what} cannot be decoded: {str(exc)[:120]}") from None


def _dumps(obj: Mapping[str, Any], what: str) -> bytes:
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":"), sort_keys=True).encode("utf-8")
    except ValueError as exc:
        raise CommandError(f"{what} contains a non-finite number: {exc}") from exc
    except TypeError as exc:
        raise CommandError(f"{what} is not JSON-serialisable: {exc}") from exc


def _check_params(action: str, params: Mapping[str, Any], table: Mapping[str, Mapping[str, str]]) -> None:
    expected = table[action]
    missing = [p for p in expected if p not in params]
    extra = [p for p in params if p not in expected]
    if missing:
        described = ", ".join(f"{p} ({expected[p]})" for p in missing)
        raise CommandError(f"action {action!r} needs {described}")
    if extra:
        raise CommandError(f"action {action!r} takes no parameter {', '.join(map(repr, extra))}; "
                           f"its parameters are {list(expected) or 'none'}")
    for name, value in params.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CommandError(f"{action}: {name} must be a number ({expected[name]}), got {value!r}")
        if not math.isfinite(float(value)):
            raise CommandError(f"{action}: {name} must be finite, got {value!r}")


def encode_command(action: str, table: Mapping[str, Mapping[str, str]] = COMMAND_PARAMS, **params: Any) -> bytes:
    """JSON payload of a command query: ``{"action": action, **params}``.

    Parameters
    ----------
    action : str
        One of ``table``'s actions.
    table : mapping
        Actions -> parameter descriptions (default :data:`COMMAND_PARAMS`).
    **params
        The action's parameters (finite numbers, SI units as named).

    Raises
    ------
    CommandError
        Unknown action, missing/extra parameter, non-numeric or non-finite value.
    """
    if action not in table:
        raise CommandError(f"unknown action {action!r}; known actions: {sorted(table)}")
    _check_params(action, params, table)
    return _dumps({"action": action, **params}, "command")


def decode_command(
    data: bytes | str | None, table: Mapping[str, Mapping[str, str]] = COMMAND_PARAMS
) -> tuple[str, dict[str, float]]:
    """Parse and validate a command payload; returns ``(action, params)``.

    Raises :class:`CommandError` with a message fit for the reply's ``error`` field when the payload is
    empty, not JSON, not an object, lacks ``action``, names an unknown action, or has missing, extra,
    non-numeric or non-finite parameters.
    """
    if data is None or len(data) == 0:
        raise CommandError('empty command payload; expected JSON {"action": "...", ...}')
    obj = _loads(data, "command payload")
    if not isinstance(obj, dict):
        raise CommandError(f'command payload must be a JSON object {{"action": "...", ...}}, got {type(obj).__name__}')
    action = obj.get("action")
    if not isinstance(action, str):
        raise CommandError(f'command payload needs a string "action"; got {action!r}')
    if action not in table:
        raise CommandError(f"unknown action {action!r}; known actions: {sorted(table)}")
    params = {k: v for k, v in obj.items() if k not in _ENVELOPE_KEYS}
    _check_params(action, params, table)
    return action, {k: float(v) for k, v in params.items()}


def encode_reply_ok(state: Mapping[str, Any]) -> bytes:
    """Reply payload of a successful command: ``{"ok": true, "state": state}`` (finite numbers only)."""
    if not isinstance(state, Mapping):
        raise CommandError(f"reply state must be a mapping, got {type(state).__name__}")
    return _dumps({"ok": True, "state": dict(state)}, "reply")


def encode_reply_error(error: str) -> bytes:
    """Reply payload of a refused command: ``{"ok": false, "error": error}``."""
    if not isinstance(error, str) or not error:
        raise CommandError("reply error must be a non-empty string saying what was wrong")
    return _dumps({"ok": False, "error": error}, "reply")


def decode_reply(data: bytes | str) -> dict[str, Any]:
    """Parse and validate a reply payload; returns the dict (``ok`` and ``state`` or ``error``)."""
    obj = _loads(data, "reply payload")
    if not isinstance(obj, dict) or not isinstance(obj.get("ok"), bool):
        raise CommandError(f'reply must be a JSON object with a boolean "ok", got {str(obj)[:80]!r}')
    if obj["ok"]:
        if not isinstance(obj.get("state"), dict) or set(obj) != {"ok", "state"}:
            raise CommandError('an ok reply must be {"ok": true, "state": {...}}')
    else:
        if not isinstance(obj.get("error"), str) or set(obj) != {"ok", "error"}:
            raise CommandError('an error reply must be {"ok": false, "error": "..."}')
    return obj
