"""Validation of decoded wire messages: finite, bounded, and (per channel and run) ordered in time.

The recorder checks every message of the run's node before it reaches the run's channels (what fails is
recorded apart, on ``vwt/<rig>/rejected``, with the reason); the reader applies the same per-message check to
what a file holds, so a bad message written by an older recorder is skipped with a warning instead of
poisoning the arrays.

:func:`invalid_reason` is the per-message check (no state); :class:`OrderValidator` adds the ordering rule
over a live stream: on one key expression within one run, a message with a higher sequence number than the
last accepted one must not go back in simulation time (blocks must move forward).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

import numpy as np
from google.protobuf.message import Message

__all__ = [
    "MAX_TIME_S",
    "MAX_SEQUENCE",
    "MAX_BLOCK_SAMPLES",
    "MAX_SAMPLE_PERIOD_S",
    "MAX_N_MODES",
    "MAX_TEXT_CHARS",
    "MAX_JSON_CHARS",
    "MAX_JSON_DEPTH",
    "MAX_CONFIG_CHARS",
    "ARRAY_FIELDS",
    "invalid_reason",
    "nonfinite_reason",
    "json_depth",
    "OrderValidator",
]

MAX_TIME_S = 1.0e7
"""Largest simulation time accepted, s (about 116 days of run: any real run is far shorter; the MCAP log time,
ns, stays far inside int64)."""
MAX_SEQUENCE = 2**53
"""Largest sequence number accepted (exact in float64 and int64 alike)."""
MAX_BLOCK_SAMPLES = 1_000_000
"""Most samples in one sensor or truth block."""
MAX_SAMPLE_PERIOD_S = 60.0
"""Longest sample period accepted, s."""
MAX_N_MODES = 10_000
"""Most modes in a truth block or RunInfo."""
MAX_TEXT_CHARS = 65_536
"""Longest event text accepted, characters."""
MAX_JSON_CHARS = 1 << 20
"""Longest JSON text (event payload, RunInfo model summary) accepted, characters."""
MAX_JSON_DEPTH = 64
"""Deepest nesting of arrays/objects accepted in a JSON text."""
MAX_CONFIG_CHARS = 16 << 20
"""Longest RunInfo configuration TOML accepted, characters."""

_JSON_STRING = re.compile(r'"(?:[^"\\]|\\.)*"', re.DOTALL)


def json_depth(text: str) -> int:
    """Deepest nesting of ``[``/``{`` in a JSON text, without recursion (strings are skipped).

    Works on any text (an unbalanced one gives the deepest point reached); linear in its length.
    """
    depth = deepest = 0
    for ch in _JSON_STRING.sub("", text):
        if ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
        elif ch in "]}":
            depth -= 1
    return deepest


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name}")


def _json_reason(text: str, what: str) -> str | None:
    if not text:
        return None
    if len(text) > MAX_JSON_CHARS:
        return f"{what} is {len(text)} characters long (limit {MAX_JSON_CHARS})"
    depth = json_depth(text)
    if depth > MAX_JSON_DEPTH:
        return f"{what} nests {depth} levels deep (limit {MAX_JSON_DEPTH})"
    try:
        json.loads(text, parse_constant=_reject_constant)
    except ValueError as exc:  # JSONDecodeError, the NaN/Infinity tokens, integers over the digit limit
        return f"{what} is not strict JSON: {str(exc)[:120]}"
    return None


def _time_reason(name: str, t_s: float) -> str | None:
    if not math.isfinite(t_s):
        return f"{name} = {t_s!r} is not finite"
    if not 0.0 <= t_s <= MAX_TIME_S:
        return f"{name} = {t_s!r} s is outside [0, {MAX_TIME_S:g}] s"
    return None


def _period_reason(period_s: float) -> str | None:
    if not (math.isfinite(period_s) and 0.0 < period_s <= MAX_SAMPLE_PERIOD_S):
        return f"sample_period_s = {period_s!r} is outside (0, {MAX_SAMPLE_PERIOD_S:g}] s"
    return None


def _finite_reason(name: str, values: Any) -> str | None:
    """A repeated field (or a list of scalars) with a non-finite element: which one."""
    if not len(values):
        return None
    a = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(a)
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        return f"{name}[{k}] = {float(a[k])!r} is not finite"
    return None


def _scalars_reason(message: Message, names: tuple[str, ...]) -> str | None:
    for name in names:
        value = getattr(message, name)
        if not math.isfinite(value):
            return f"{name} = {value!r} is not finite"
    return None


def _sequence_reason(sequence: int) -> str | None:
    if sequence > MAX_SEQUENCE:
        return f"sequence {sequence} exceeds {MAX_SEQUENCE}"
    return None


def _sensor_reason(m: Message) -> str | None:
    n = len(m.values)
    if n > MAX_BLOCK_SAMPLES:
        return f"block of {n} samples (limit {MAX_BLOCK_SAMPLES})"
    return (_sequence_reason(m.sequence) or _time_reason("t0_s", m.t0_s) or _period_reason(m.sample_period_s)
            or _time_reason("end of block", m.t0_s + n * m.sample_period_s)
            or _scalars_reason(m, ("range_min_v", "range_max_v", "resolution_v")))


def _truth_reason(m: Message) -> str | None:
    n = len(m.tip_deflection_m)
    n_modes = int(m.n_modes)
    if n > MAX_BLOCK_SAMPLES:
        return f"block of {n} samples (limit {MAX_BLOCK_SAMPLES})"
    if not 1 <= n_modes <= MAX_N_MODES:
        return f"n_modes = {n_modes} is outside [1, {MAX_N_MODES}]"
    if len(m.q_modal) != n * n_modes:
        return f"q_modal has {len(m.q_modal)} values, expected {n} samples x {n_modes} modes"
    if len(m.speed_mps) not in (0, n):
        return f"speed_mps has {len(m.speed_mps)} values, expected {n}"
    return (_sequence_reason(m.sequence) or _time_reason("t0_s", m.t0_s) or _period_reason(m.sample_period_s)
            or _time_reason("end of block", m.t0_s + n * m.sample_period_s))


def _state_reason(m: Message) -> str | None:
    return (_sequence_reason(m.sequence) or _time_reason("t_s", m.t_s)
            or _scalars_reason(m, ("speed_set_mps", "speed_mps", "alpha_deg", "air_density_kg_m3",
                                   "turbulence_intensity", "turbulence_length_scale_m")))


def _event_reason(m: Message) -> str | None:
    if len(m.text) > MAX_TEXT_CHARS:
        return f"event text is {len(m.text)} characters long (limit {MAX_TEXT_CHARS})"
    return _sequence_reason(m.sequence) or _time_reason("t_s", m.t_s) or _json_reason(m.payload_json, "payload_json")


def _run_info_reason(m: Message) -> str | None:
    if len(m.config_toml) > MAX_CONFIG_CHARS:
        return f"config_toml is {len(m.config_toml)} characters long (limit {MAX_CONFIG_CHARS})"
    if int(m.n_modes) > MAX_N_MODES or len(m.frequencies_hz) > MAX_N_MODES:
        return f"n_modes = {m.n_modes} ({len(m.frequencies_hz)} frequencies) exceeds {MAX_N_MODES}"
    return (_finite_reason("frequencies_hz", m.frequencies_hz)
            or _finite_reason("instrument positions/rates",
                              [v for i in m.instruments for v in (i.x_m, i.y_m, i.sample_rate_hz)])
            or _json_reason(m.model_summary_json, "model_summary_json"))


_CHECKS = {"sensor": _sensor_reason, "truth": _truth_reason, "state": _state_reason, "event": _event_reason,
           "run": _run_info_reason}


ARRAY_FIELDS: dict[str, tuple[str, ...]] = {"sensor": ("values",),
                                            "truth": ("q_modal", "tip_deflection_m", "speed_mps")}
"""The sample arrays of each topic, which must be finite (checked by :func:`invalid_reason` with ``arrays``)."""


def nonfinite_reason(name: str, values: Any) -> str | None:
    """Why an array (a message's sample field, or the numpy array made of it) is not finite, or None."""
    return _finite_reason(name, values)


def invalid_reason(topic: str, message: Message, arrays: bool = True) -> str | None:
    """Why a decoded message cannot be part of a run (one line), or None if it can.

    Parameters
    ----------
    topic : str
        The key's topic kind (``sensor``, ``truth``, ``state``, ``event``, ``run``; :func:`daq.wire.parse_key`).
    message : protobuf message
        The decoded message of that topic.
    arrays : bool
        Also check that the sample arrays (:data:`ARRAY_FIELDS`) are finite; False for a caller that checks
        the numpy arrays it makes of them anyway (:func:`nonfinite_reason`), the reader.
    """
    why = _CHECKS[topic](message)
    if why is None and arrays:
        for name in ARRAY_FIELDS.get(topic, ()):
            why = _finite_reason(name, getattr(message, name))
            if why is not None:
                break
    return why


def _start_time_s(topic: str, message: Message) -> float:
    return float(message.t0_s if topic in ("sensor", "truth") else message.t_s)


class OrderValidator:
    """Time ordering per (key expression, run): a newer message (higher sequence) may not go back in time.

    Blocks (sensor, truth) must start strictly after the newest accepted block started; state and events
    may share a time but never go back. A message with a lower sequence than the newest (a late or repeated
    one) is judged by the sequence tracker, not here.
    """

    def __init__(self) -> None:
        self._newest: dict[tuple[str, str], tuple[int, float]] = {}

    def check(self, key: str, topic: str, message: Message) -> str | None:
        """The ordering violation of ``message`` on ``key`` (one line) or None; accepted messages are noted."""
        sequence, t_s = int(message.sequence), _start_time_s(topic, message)
        newest = self._newest.get((key, message.run_id))
        if newest is not None and sequence > newest[0]:
            backwards = t_s <= newest[1] if topic in ("sensor", "truth") else t_s < newest[1]
            if backwards:
                return (f"time runs backwards: sequence {sequence} at t = {t_s!r} s after sequence {newest[0]} "
                        f"at t = {newest[1]!r} s")
        if newest is None or sequence > newest[0]:
            self._newest[(key, message.run_id)] = (sequence, t_s)
        return None

    def forget_run(self, run_id: str) -> None:
        """Drop the state of ``run_id`` (a run restarted with the same id counts from 0 again)."""
        for key in [k for k in self._newest if k[1] == run_id]:
            del self._newest[key]
