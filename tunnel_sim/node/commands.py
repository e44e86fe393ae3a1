"""Command validation and dispatch for the tunnel node, and scripted command sequences.

A command is the JSON envelope of :mod:`daq.wire` (``{"action": ..., <params>}``). :func:`dispatch` validates it
(envelope: JSON object, known action, required finite numeric parameters — :func:`daq.wire.decode_command`;
rig: speed and angle ranges, run state — :class:`tunnel_sim.rig.simulation.RigSimulation`), applies it to the
simulation at the current block boundary and returns the reply bytes. Every command gets exactly one reply;
a refused command changes nothing in the simulation. Every command except ``status`` (a read) is recorded as
a ``command`` event with its parameters and outcome, so a recording holds the exact command sequence with the
simulation time at which each was applied (a script can be rebuilt from it).

Error classes (the reply's ``error`` starts with one of these words):

- ``malformed``: empty, not UTF-8, not JSON, not an object, no string ``action``;
- ``unknown``: an action not in :data:`COMMANDS`;
- ``invalid``: a missing or extra parameter, a non-number, NaN or infinity;
- ``refused``: out of range (speed, angle, fixture settings) or not allowed in the current run state;
- ``internal``: any other exception while decoding or applying (a bug): the node replies and goes on.

Bounds (a command comes from anyone who can reach the queryable): a payload longer than
:data:`MAX_COMMAND_BYTES` or nested deeper than :data:`MAX_COMMAND_NESTING` is refused as ``malformed``
before it is parsed (the reply says which bound and its value), an integer too long for Python's integer
parser (> 4300 digits) or too large for a float is ``invalid``, and what a reply or a ``command`` event echoes
of the payload (the error text, the raw payload) is cut to :data:`MAX_ECHO_CHARS` characters, so a refused
command costs the recording a few hundred bytes whatever it carried.

Scripts
-------
A script (``tunnel-sim run --script FILE``) is a JSON list (or JSON lines) of commands with a simulation
time, ``{"t_s": 2.0, "action": "set_speed", "speed_mps": 30.0}``. Each is applied at the first block boundary
at or after ``t_s`` (boundaries are ``k N / fs``; ``t_s`` within 1e-9 s of a boundary counts as on it), in file
order for equal boundaries, before any command received over Zenoh at that boundary. This is what makes
fast and real-time runs identical: the boundary, not the wall clock, decides when a command acts.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daq import wire
from daq.wire import strict_json
from tunnel_sim.rig.simulation import CommandRefused, RigSimulation

__all__ = ["COMMANDS", "MAX_COMMAND_BYTES", "MAX_COMMAND_NESTING", "MAX_ECHO_CHARS", "ScriptCommand", "ScriptError",
           "decode_command", "dispatch", "apply_command", "load_script", "parse_script", "boundary_index"]

MAX_COMMAND_BYTES = 4096
"""Longest command payload the node parses, bytes (a real command is under 200)."""

MAX_COMMAND_NESTING = 8
"""Deepest nesting of JSON arrays/objects the node parses (a real command is one flat object: depth 1)."""

MAX_ECHO_CHARS = 240
"""Longest text a reply or a ``command`` event echoes from a refused payload (error text, payload), characters."""

_MAX_SCRIPT_BYTES = 4 * 1024 * 1024
"""Largest script file read, bytes (a regular file only: a FIFO or a device is refused unopened)."""

_MAX_SCRIPT_DEPTH = MAX_COMMAND_NESTING + 2
"""Deepest nesting of a script document (a list of commands, each an object of bounded nesting)."""

COMMANDS: dict[str, dict[str, str]] = dict(wire.COMMAND_PARAMS)
"""The node's actions and their parameters (units): exactly :data:`daq.wire.COMMAND_PARAMS`."""


class ScriptError(ValueError):
    """A command script that cannot be used; the message names the entry and what is wrong."""


@dataclass(frozen=True)
class ScriptCommand:
    """One scripted command: its simulation time and its action and parameters."""

    t_s: float
    action: str
    params: dict[str, float]


def apply_command(sim: RigSimulation, action: str, params: dict[str, float]) -> dict[str, Any]:
    """Apply a decoded command to the simulation; returns the new state, raises :class:`CommandRefused`."""
    if action == "status":
        return sim.status()
    if action == "set_speed":
        return sim.set_speed(params["speed_mps"])
    if action == "set_alpha":
        return sim.set_alpha(params["alpha_deg"])
    if action == "start":
        return sim.start()
    if action == "stop":
        return sim.stop()
    if action == "emergency_stop":
        return sim.emergency_stop()
    if action == "reset":
        return sim.reset()
    if action == "calibrate_accelerometer":
        return sim.calibrate_accelerometer(params["amplitude_m"], params["frequency_hz"])
    if action == "calibrate_strain":
        return sim.calibrate_strain(params["tip_deflection_m"])
    if action == "calibrate_end":
        return sim.calibrate_end()
    if action == "end_run":
        return sim.end_run()
    raise CommandRefused(f"unknown action {action!r}")  # unreachable: decode_command checked it


def _clip(text: str, limit: int = MAX_ECHO_CHARS) -> str:
    """``text`` cut to ``limit`` characters, the cut said with the original length."""
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters, cut)"


def _json_nesting_depth(text: str, stop_above: int | None = None) -> int:
    """Deepest nesting of arrays/objects in JSON ``text`` (brackets inside strings ignored), without parsing.

    Stops scanning once the depth exceeds ``stop_above`` (returns that depth + 1).
    """
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if stop_above is not None and deepest > stop_above:
                    return deepest
        elif ch in "]}":
            depth -= 1
    return deepest


class _Refused(Exception):
    """A payload refused before or while decoding, with its error class."""

    def __init__(self, cls: str, message: str) -> None:
        self.cls = cls
        super().__init__(message)


def decode_command(payload: bytes | str | None) -> tuple[str, dict[str, float]]:
    """Bounded :func:`daq.wire.decode_command`: returns ``(action, params)`` or raises :class:`wire.CommandError`.

    The message starts with the error class (``malformed``/``unknown``/``invalid``/``internal``) and is at most
    about :data:`MAX_ECHO_CHARS` characters whatever the payload held. Never raises anything else.
    """
    try:
        return _decode_bounded(payload)
    except _Refused as exc:
        raise wire.CommandError(_clip(f"{exc.cls}: {exc}")) from None
    except wire.CommandError as exc:
        raise wire.CommandError(_clip(f"{_classify(exc)}: {exc}")) from None
    except (ValueError, OverflowError) as exc:  # > 4300-digit integer; integer too large for a float
        raise wire.CommandError(_clip(f"invalid: a number in the command cannot be used ({exc})")) from None
    except RecursionError:
        raise wire.CommandError(f"malformed: command nested too deeply (limit {MAX_COMMAND_NESTING})") from None
    except Exception as exc:  # a bug in decoding must not stop the node
        raise wire.CommandError(_clip(f"internal: {type(exc).__name__} while decoding the command: {exc}")) from None


def _decode_bounded(payload: bytes | str | None) -> tuple[str, dict[str, float]]:
    if payload is not None:
        size = len(payload.encode("utf-8", "surrogatepass")) if isinstance(payload, str) else len(payload)
        if size > MAX_COMMAND_BYTES:
            raise _Refused("malformed", f"command payload is {size} bytes; the node parses at most {MAX_COMMAND_BYTES}")
        text = payload if isinstance(payload, str) else bytes(payload).decode("utf-8", "replace")
        depth = _json_nesting_depth(text, MAX_COMMAND_NESTING)
        if depth > MAX_COMMAND_NESTING:
            raise _Refused("malformed", f"command payload nested deeper than {MAX_COMMAND_NESTING} levels")
    return wire.decode_command(payload, COMMANDS)


def _classify(exc: wire.CommandError) -> str:
    """Error class of an envelope error: ``unknown``, ``invalid`` (parameters) or ``malformed`` (payload)."""
    msg = str(exc)
    if msg.startswith("unknown action"):
        return "unknown"
    if msg.startswith("non-finite"):  # NaN / Infinity tokens, rejected while parsing: an invalid value
        return "invalid"
    if msg.startswith(("empty command", "command payload")):
        return "malformed"
    return "invalid"


def dispatch(sim: RigSimulation, payload: bytes | str | None, extra_state: dict[str, Any] | None = None) -> tuple[bytes, bool]:
    """Validate and apply one command payload; returns ``(reply bytes, ok)``.

    Parameters
    ----------
    sim : RigSimulation
        The simulation, at a block boundary.
    payload : bytes or str or None
        The query payload (the JSON command envelope).
    extra_state : dict, optional
        Node facts merged into an ok reply's state (e.g. the clock's lateness); not recorded.

    Returns
    -------
    reply : bytes
        ``{"ok": true, "state": {...}}`` or ``{"ok": false, "error": "<class>: <what was wrong>"}``.
    ok : bool
    """
    try:
        action, params = decode_command(payload)
    except wire.CommandError as exc:
        error = str(exc)
        try:
            text = payload[:MAX_ECHO_CHARS] if isinstance(payload, str) else \
                bytes(payload or b"")[:MAX_ECHO_CHARS].decode("utf-8", "replace")
        except Exception:  # an object that is neither str nor bytes-like
            text = f"<{type(payload).__name__}>"
        sim.emit("command", f"command refused: {error}", {"ok": False, "error": error, "payload": _clip(text)})
        return wire.encode_reply_error(error), False
    announced = action == "end_run" and not sim.finished
    if announced:  # recorded before the run-end event, so that run_end is the last event of a run
        sim.emit("command", "end_run", {"action": action, "params": params, "ok": True})
    try:
        state = apply_command(sim, action, params)
    except CommandRefused as exc:
        error = _clip(f"refused: {exc}")
        if action != "status":
            sim.emit("command", f"{action} refused: {exc}", {"action": action, "params": params, "ok": False, "error": error})
        return wire.encode_reply_error(error), False
    except Exception as exc:  # a bug must not stop the node; the simulation methods validate before mutating
        error = _clip(f"internal: error while applying {action}: {type(exc).__name__}: {exc}")
        sim.emit("command", error, {"action": action, "params": params, "ok": False, "error": error})
        return wire.encode_reply_error(error), False
    if action != "status" and not announced:
        described = " ".join(f"{k}={v:g}" for k, v in params.items())
        sim.emit("command", f"{action} {described}".strip(), {"action": action, "params": params, "ok": True})
    state = dict(state)
    if extra_state:
        state.update(extra_state)
    return wire.encode_reply_ok(_json_ready(state)), True


def _json_ready(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if hasattr(obj, "item"):
        return _json_ready(obj.item())
    return obj


def parse_script(entries: list[Any], where: str = "script") -> list[ScriptCommand]:
    """Validate script entries (``{"t_s": ..., "action": ..., <params>}``); sorted by time, stable.

    Raises
    ------
    ScriptError
        Naming the entry: not an object, missing/negative/non-finite ``t_s``, or an invalid command.
    """
    if not isinstance(entries, list):
        raise ScriptError(f"{where}: expected a JSON list of commands, got {type(entries).__name__}")
    out: list[ScriptCommand] = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise ScriptError(_clip(f"{where}[{i}]: expected an object {{\"t_s\": ..., \"action\": ...}}, got {_short_repr(entry)}"))
        entry = dict(entry)
        t = entry.pop("t_s", None)
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not _finite(t) or t < 0.0:
            raise ScriptError(_clip(f"{where}[{i}]: t_s must be a finite simulation time >= 0 s, got {_short_repr(t)}"))
        try:
            action, params = decode_command(json.dumps(entry))
        except wire.CommandError as exc:
            raise ScriptError(f"{where}[{i}]: {exc}") from None
        except (ValueError, OverflowError, RecursionError) as exc:  # json.dumps of a > 4300-digit integer
            raise ScriptError(_clip(f"{where}[{i}]: a value cannot be used ({type(exc).__name__}: {exc})")) from None
        out.append(ScriptCommand(float(t), action, params))
    return sorted(out, key=lambda c: c.t_s)


def load_script(path: str | Path) -> list[ScriptCommand]:
    """Read a script file: a JSON list, or one JSON object per line (blank lines and ``#`` lines ignored)."""
    p = Path(path)
    try:
        text = strict_json.read_regular_file(p, f"script {str(p)!r}", _MAX_SCRIPT_BYTES).decode("utf-8")
    except OSError as exc:
        raise ScriptError(f"cannot read script {str(p)!r}: {exc.strerror}") from None
    except strict_json.JsonInputError as exc:
        raise ScriptError(str(exc)) from None
    except UnicodeDecodeError as exc:
        raise ScriptError(f"script {str(p)!r} is not UTF-8 text (byte {exc.object[exc.start]:#04x} at offset {exc.start})") from None
    stripped = text.strip()
    origin = f"script {str(p)!r}"
    try:
        if stripped.startswith("["):
            entries = strict_json.loads_bounded(stripped, origin, _MAX_SCRIPT_BYTES, _MAX_SCRIPT_DEPTH)
        else:
            entries = [strict_json.loads_bounded(line, origin, _MAX_SCRIPT_BYTES, _MAX_SCRIPT_DEPTH)
                       for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    except strict_json.JsonInputError as exc:
        raise ScriptError(_clip(str(exc))) from None
    except ValueError as exc:  # an integer of more than 4300 digits
        raise ScriptError(_clip(f"script {str(p)!r} holds a number that cannot be used: {exc}")) from None
    return parse_script(entries, str(p))


def _finite(x: float) -> bool:
    try:
        return math.isfinite(x)
    except OverflowError:  # an integer too large for a float
        return False


def _short_repr(obj: Any) -> str:
    try:
        return _clip(repr(obj), 80)
    except ValueError:  # repr of a > 4300-digit integer
        return f"an integer of more than {sys.get_int_max_str_digits()} digits"


def boundary_index(t_s: float, block_duration_s: float) -> int:
    """Index of the first block boundary at or after ``t_s`` (within 1e-9 s)."""
    return max(0, int(math.ceil(t_s / block_duration_s - 1e-9)))
