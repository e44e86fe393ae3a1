"""The wire schema's key expressions: one Zenoh key per topic of a rig, built and taken apart.

``vwt/<rig>/sensor/<name>``, ``truth``, ``state``, ``event``, ``run`` carry data (:data:`TOPIC_MESSAGE` names
each one's message); ``cmd`` is the command queryable, ``alive/<node>`` a node's liveliness token, and
``foreign`` / ``rejected`` are written by the recorder only. Part of the node-DAQ contract, imported through
:mod:`daq.wire`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property

from google.protobuf.message import Message

from daq.wire.messages import Event, RunInfo, SensorBlock, TruthBlock, TunnelState, WireError

__all__ = ["KEY_ROOT", "SENSOR_NAMES", "TOPIC_MESSAGE", "validate_name", "rig_prefix", "sensor_key", "truth_key",
           "state_key", "event_key", "run_key", "cmd_key", "alive_key", "foreign_key", "rejected_key",
           "data_key_exprs", "alive_key_expr", "rig_key_expr", "ParsedKey", "parse_key", "message_class_for_key"]

KEY_ROOT = "vwt"
"""First chunk of every key expression of the project."""

SENSOR_NAMES = ("accelerometer", "strain")
"""Sensor channel names of the default rig (``vwt/<rig>/sensor/<name>``)."""

TOPIC_MESSAGE: dict[str, type[Message]] = {
    "sensor": SensorBlock,
    "truth": TruthBlock,
    "state": TunnelState,
    "event": Event,
    "run": RunInfo,
}
"""Topic kind (second chunk after the rig) -> message class."""

_NAME_RE = re.compile(r"^[A-Za-z0-9_\-]+$")


def validate_name(name: str, what: str = "rig") -> str:
    """Check a rig, sensor or node name: one key-expression chunk of ``[A-Za-z0-9_-]``.

    Returns ``name``; raises :class:`WireError` (saying which characters are allowed) otherwise.
    """
    if not isinstance(name, str) or not _NAME_RE.match(name):
        raise WireError(f"invalid {what} name {name!r}: use letters, digits, '_' or '-' (no '/', '*', '$', '?', '#')")
    return name


def rig_prefix(rig: str) -> str:
    """``vwt/<rig>``: the prefix of every key of one rig."""
    return f"{KEY_ROOT}/{validate_name(rig)}"


def sensor_key(rig: str, sensor: str) -> str:
    """``vwt/<rig>/sensor/<sensor>``: :data:`SensorBlock` of one sensor."""
    return f"{rig_prefix(rig)}/sensor/{validate_name(sensor, 'sensor')}"


def truth_key(rig: str) -> str:
    """``vwt/<rig>/truth``: :data:`TruthBlock`."""
    return f"{rig_prefix(rig)}/truth"


def state_key(rig: str) -> str:
    """``vwt/<rig>/state``: :data:`TunnelState`."""
    return f"{rig_prefix(rig)}/state"


def event_key(rig: str) -> str:
    """``vwt/<rig>/event``: :data:`Event`."""
    return f"{rig_prefix(rig)}/event"


def run_key(rig: str) -> str:
    """``vwt/<rig>/run``: :data:`RunInfo` (publication and queryable)."""
    return f"{rig_prefix(rig)}/run"


def cmd_key(rig: str) -> str:
    """``vwt/<rig>/cmd``: the command queryable."""
    return f"{rig_prefix(rig)}/cmd"


def alive_key(rig: str, node: str) -> str:
    """``vwt/<rig>/alive/<node>``: the node's liveliness token."""
    return f"{rig_prefix(rig)}/alive/{validate_name(node, 'node')}"


def foreign_key(rig: str) -> str:
    """``vwt/<rig>/foreign``: recorder-side channel of samples from a session other than the run's node.

    Not a data key (:func:`parse_key` refuses it): written into the MCAP by the recorder only, carrying
    :data:`Quarantined` messages; a Zenoh sample published on it is itself rejected.
    """
    return f"{rig_prefix(rig)}/foreign"


def rejected_key(rig: str) -> str:
    """``vwt/<rig>/rejected``: recorder-side channel of samples that failed validation (:data:`Quarantined`)."""
    return f"{rig_prefix(rig)}/rejected"


def data_key_exprs(rig: str | None = None) -> list[str]:
    """Key expressions a recorder subscribes to: every DAQ-bound topic of one rig (``None``: all rigs).

    Returns ``[vwt/<rig>/sensor/*, vwt/<rig>/truth, vwt/<rig>/state, vwt/<rig>/event, vwt/<rig>/run]``
    with ``<rig>`` = ``*`` for all rigs. The command and liveliness keys are not data.
    """
    prefix = f"{KEY_ROOT}/*" if rig is None else rig_prefix(rig)
    return [f"{prefix}/sensor/*", f"{prefix}/truth", f"{prefix}/state", f"{prefix}/event", f"{prefix}/run"]


def rig_key_expr(rig: str | None = None) -> str:
    """``vwt/<rig>/**`` (``None``: ``vwt/*/**``): one subscription that covers every data key of a rig at once.

    The recorder uses it (rather than one subscriber per :func:`data_key_exprs` entry) so that all the
    topics start matching at the same instant; samples on keys that are not data keys are ignored.
    """
    prefix = f"{KEY_ROOT}/*" if rig is None else rig_prefix(rig)
    return f"{prefix}/**"


def alive_key_expr(rig: str | None = None) -> str:
    """Key expression of every liveliness token of one rig (``None``: all rigs)."""
    prefix = f"{KEY_ROOT}/*" if rig is None else rig_prefix(rig)
    return f"{prefix}/alive/*"


@dataclass(frozen=True)
class ParsedKey:
    """A data key expression taken apart: ``vwt/<rig>/<topic>[/<name>]``."""

    rig: str
    topic: str  # "sensor", "truth", "state", "event", "run"
    name: str | None  # the sensor name for topic "sensor", else None

    @property
    def message_class(self) -> type[Message]:
        """The message class published on this key."""
        return TOPIC_MESSAGE[self.topic]

    @cached_property
    def key(self) -> str:
        """The concrete key expression put back together (``parse_key(k).key == k``)."""
        tail = f"/{self.name}" if self.name is not None else ""
        return f"{KEY_ROOT}/{self.rig}/{self.topic}{tail}"


def parse_key(key: str) -> ParsedKey:
    """Take a concrete data key expression apart; :class:`WireError` if it is not one of this schema."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[0] != KEY_ROOT:
        raise WireError(f"key expression {key!r} is not under '{KEY_ROOT}/<rig>/'")
    rig, topic, rest = parts[1], parts[2], parts[3:]
    validate_name(rig)
    if topic == "sensor" and len(rest) == 1:
        return ParsedKey(rig, topic, validate_name(rest[0], "sensor"))
    if topic in ("truth", "state", "event", "run") and not rest:
        return ParsedKey(rig, topic, None)
    raise WireError(f"key expression {key!r} is not a data key of the wire schema")


def message_class_for_key(key: str) -> type[Message]:
    """Message class published on a concrete data key expression."""
    return parse_key(key).message_class
