"""The wire schema shared by the tunnel node and the DAQ: protobuf messages, key expressions, commands.

This module is THE contract between ``tunnel_sim.node`` (which publishes) and ``daq`` (which records).
Both sides import it; nothing else defines a message, a key or a command envelope.

Messages
--------
The protobuf messages (:mod:`daq.wire.messages`) are built in code, without ``protoc``. The serialized
``FileDescriptorSet`` (:data:`FILE_DESCRIPTOR_SET`) is what the recorder stores as the MCAP schema, so any MCAP
reader (``mcap`` + ``mcap-protobuf-support``, Foxglove, Rerun) decodes the recording without this project.

======================  ================================  ============================================
key expression          message                           published
======================  ================================  ============================================
``vwt/<rig>/sensor/<n>`` :data:`SensorBlock`               one block per DAQ block (0.1 s by default)
``vwt/<rig>/truth``     :data:`TruthBlock`                modal coordinates, tip deflection (~200 Hz)
``vwt/<rig>/state``     :data:`TunnelState`               tunnel state (10 Hz)
``vwt/<rig>/event``     :data:`Event`                     every command, state change, calibration...
``vwt/<rig>/run``       :data:`RunInfo`                   at each run start; also served by a queryable
``vwt/<rig>/cmd``       JSON (queryable)                  commands in, replies out
``vwt/<rig>/alive/<n>`` liveliness token                  while node ``<n>`` runs
======================  ================================  ============================================

Rules the publisher follows (the recorder relies on them):

- Every message carries ``run_id`` (a new one for every start of the node: a restart is a new run) and a
  ``sequence`` counted from 0 within the run, separately for each key expression (each sensor has its
  own counter). A jump in ``sequence`` is a gap; a new ``run_id`` is a new run.
- Every time in a message is **simulation time** in seconds since the start of the run (``t0_s``,
  ``t_s``), never wall time, so fast mode and real-time mode of the same seed give the same bytes.
  Wall time travels only as the Zenoh timestamp of the sample (publish with
  ``timestamp=session.new_timestamp()``; the recorder stores it as the MCAP publish time).
- DAQ-bound publishers (sensor, truth, state, event, run) use ``Reliability.RELIABLE`` and the encoding
  :func:`encoding_for`, i.e. ``application/protobuf;<full message name>``. The tunnel node publishes with
  ``CongestionControl.DROP`` (a subscriber that stops reading loses messages itself, a sequence gap, and
  never holds the node); :data:`PUBLISHER_QOS` (BLOCK) is the default of
  :func:`daq.wire.session.declare_data_publisher`, used by the test fixture publisher.
- :data:`RunInfo` is published on ``run`` at the start of each run AND served by a queryable on the same
  key (reply: the current RunInfo bytes), so a recorder started after the node still gets it.
- The run ends with an :data:`Event` of kind ``EVENT_KIND_RUN_END``; the recorder then finalises its file.
- A restart is a new ``run_id``; the recorder starts a new file segment for it. (A restart that reuses
  its run_id is detected from the sequences starting at 0 again, and also gets its own segment.)

The recorder subscribes with the single key expression :func:`rig_key_expr` (``vwt/<rig>/**``), so every
topic matches at the same instant; a publisher that waits for its recorder checks
``publisher.matching_status.matching`` (the property returns a ``MatchingStatus``, not a bool).

Commands
--------
A query on ``vwt/<rig>/cmd`` carries the JSON payload ``{"action": "<name>", <params>}``; the reply is
``{"ok": true, "state": {...}}`` or ``{"ok": false, "error": "<what was wrong>"}`` (one reply per query,
always). :func:`encode_command`, :func:`decode_command`, :func:`encode_reply_ok`,
:func:`encode_reply_error` and :func:`decode_reply` implement the envelope; :data:`COMMAND_PARAMS` names
the actions and their parameters (with units). Range checks (speed range, angle range, the current run
state) are the node's; the envelope checks only the shape and that numbers are finite.

Rooms
-----
Every name of the contract is imported from here. Behind this face: :mod:`daq.wire.messages` (the messages,
enums and descriptor set), :mod:`daq.wire.keys` (key expressions), :mod:`daq.wire.encoding` (encodings and
decoding) and :mod:`daq.wire.commands` (the command envelope). None of them imports the physics.

The names are loaded on first use (PEP 562), so that importing a light module of the contract
(:mod:`daq.wire.session`, :mod:`daq.wire.strict_json`) does not load protobuf.
"""

from typing import TYPE_CHECKING as _TYPE_CHECKING

from daq.faces import lazy_face as _lazy_face

if _TYPE_CHECKING:
    from daq.wire.commands import (COMMAND_PARAMS, INTERLOCK_ERROR, CommandError, decode_command, decode_reply,
                                   encode_command, encode_reply_error, encode_reply_ok, refusing_interlock)
    from daq.wire.encoding import JSON_ENCODING, PROTOBUF_ENCODING, decode, encoding_for, message_class_for_encoding
    from daq.wire.keys import (KEY_ROOT, SENSOR_NAMES, TOPIC_MESSAGE, ParsedKey, alive_key, alive_key_expr, cmd_key,
                               data_key_exprs, event_key, foreign_key, message_class_for_key, parse_key, rejected_key,
                               rig_key_expr, rig_prefix, run_key, sensor_key, state_key, truth_key, validate_name)
    from daq.wire.messages import (FILE_DESCRIPTOR_SET, MESSAGE_CLASSES, PACKAGE, PROTO_FILE_NAME, SCHEMA_VERSION, Event,
                                   EventKind, InstrumentInfo, Quarantined, RunInfo, RunState, SensorBlock, TruthBlock,
                                   TunnelState, WireError)

_MODULE_OF: dict[str, str] = {
    "COMMAND_PARAMS": "commands",
    "INTERLOCK_ERROR": "commands",
    "refusing_interlock": "commands",
    "CommandError": "commands",
    "decode_command": "commands",
    "decode_reply": "commands",
    "encode_command": "commands",
    "encode_reply_error": "commands",
    "encode_reply_ok": "commands",
    "JSON_ENCODING": "encoding",
    "PROTOBUF_ENCODING": "encoding",
    "decode": "encoding",
    "encoding_for": "encoding",
    "message_class_for_encoding": "encoding",
    "KEY_ROOT": "keys",
    "SENSOR_NAMES": "keys",
    "TOPIC_MESSAGE": "keys",
    "ParsedKey": "keys",
    "alive_key": "keys",
    "alive_key_expr": "keys",
    "cmd_key": "keys",
    "data_key_exprs": "keys",
    "event_key": "keys",
    "foreign_key": "keys",
    "message_class_for_key": "keys",
    "parse_key": "keys",
    "rejected_key": "keys",
    "rig_key_expr": "keys",
    "rig_prefix": "keys",
    "run_key": "keys",
    "sensor_key": "keys",
    "state_key": "keys",
    "truth_key": "keys",
    "validate_name": "keys",
    "FILE_DESCRIPTOR_SET": "messages",
    "MESSAGE_CLASSES": "messages",
    "PACKAGE": "messages",
    "PROTO_FILE_NAME": "messages",
    "SCHEMA_VERSION": "messages",
    "Event": "messages",
    "EventKind": "messages",
    "InstrumentInfo": "messages",
    "Quarantined": "messages",
    "RunInfo": "messages",
    "RunState": "messages",
    "SensorBlock": "messages",
    "TruthBlock": "messages",
    "TunnelState": "messages",
    "WireError": "messages",
}

__all__ = [
    "SCHEMA_VERSION",
    "PACKAGE",
    "PROTO_FILE_NAME",
    "FILE_DESCRIPTOR_SET",
    "SensorBlock",
    "TruthBlock",
    "TunnelState",
    "Event",
    "RunInfo",
    "InstrumentInfo",
    "Quarantined",
    "RunState",
    "EventKind",
    "MESSAGE_CLASSES",
    "TOPIC_MESSAGE",
    "SENSOR_NAMES",
    "KEY_ROOT",
    "validate_name",
    "rig_prefix",
    "sensor_key",
    "truth_key",
    "state_key",
    "event_key",
    "run_key",
    "cmd_key",
    "alive_key",
    "foreign_key",
    "rejected_key",
    "data_key_exprs",
    "alive_key_expr",
    "rig_key_expr",
    "ParsedKey",
    "parse_key",
    "message_class_for_key",
    "encoding_for",
    "message_class_for_encoding",
    "PROTOBUF_ENCODING",
    "JSON_ENCODING",
    "decode",
    "WireError",
    "CommandError",
    "COMMAND_PARAMS",
    "INTERLOCK_ERROR",
    "refusing_interlock",
    "encode_command",
    "decode_command",
    "encode_reply_ok",
    "encode_reply_error",
    "decode_reply",
    "PUBLISHER_QOS",
]

PUBLISHER_QOS: dict[str, str] = {"congestion_control": "BLOCK", "reliability": "RELIABLE"}
"""Default QoS of :func:`daq.wire.session.declare_data_publisher`, by zenoh enum member name (``zenoh.CongestionControl.BLOCK``,
``zenoh.Reliability.RELIABLE``); the tunnel node overrides the congestion control with DROP."""


__getattr__, __dir__ = _lazy_face(globals(), _MODULE_OF)
