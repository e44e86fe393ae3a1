"""The wire schema's messages: protobuf descriptors built in code, their classes, enums and descriptor set.

The protobuf messages are built in code (no ``protoc``): a ``FileDescriptorProto`` is assembled here, added to a
private descriptor pool and turned into Python classes with ``google.protobuf.message_factory.GetMessageClass``.
The serialized ``FileDescriptorSet`` (:data:`FILE_DESCRIPTOR_SET`) is what the recorder stores as the MCAP
schema, so any MCAP reader (``mcap`` + ``mcap-protobuf-support``, Foxglove, Rerun) decodes the recording without
this project. Part of the node-DAQ contract, imported through :mod:`daq.wire`.
"""

from __future__ import annotations

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

__all__ = ["SCHEMA_VERSION", "PACKAGE", "PROTO_FILE_NAME", "FILE_DESCRIPTOR_SET", "WireError", "SensorBlock",
           "TruthBlock", "TunnelState", "Event", "RunInfo", "InstrumentInfo", "Quarantined", "RunState", "EventKind",
           "MESSAGE_CLASSES"]

SCHEMA_VERSION = 1
"""Version of this wire schema (in the protobuf package name and in :data:`RunInfo`)."""

PACKAGE = f"vwt.wire.v{SCHEMA_VERSION}"
"""Protobuf package of every message."""

PROTO_FILE_NAME = f"vwt/wire/v{SCHEMA_VERSION}/wire.proto"
"""Name of the (virtual) .proto file in the FileDescriptorSet."""


class WireError(ValueError):
    """A message, key expression or encoding that does not follow this schema."""


# --------------------------------------------------------------------------------------------------
# Protobuf descriptors, built in code
# --------------------------------------------------------------------------------------------------

_F = descriptor_pb2.FieldDescriptorProto
_SCALAR = {
    "string": _F.TYPE_STRING,
    "uint64": _F.TYPE_UINT64,
    "uint32": _F.TYPE_UINT32,
    "double": _F.TYPE_DOUBLE,
    "float": _F.TYPE_FLOAT,
    "bool": _F.TYPE_BOOL,
    "bytes": _F.TYPE_BYTES,
}

# (name, number, type, repeated, type_name for enums/messages)
_ENUMS: dict[str, list[tuple[str, int]]] = {
    "RunState": [
        ("RUN_STATE_UNSPECIFIED", 0),
        ("RUN_STATE_IDLE", 1),
        ("RUN_STATE_RUNNING", 2),
        ("RUN_STATE_CALIBRATING", 3),
        ("RUN_STATE_STOPPED", 4),
        ("RUN_STATE_ALARM", 5),
    ],
    "EventKind": [
        ("EVENT_KIND_UNSPECIFIED", 0),
        ("EVENT_KIND_COMMAND", 1),
        ("EVENT_KIND_STATE_CHANGE", 2),
        ("EVENT_KIND_CALIBRATION", 3),
        ("EVENT_KIND_ALARM", 4),
        ("EVENT_KIND_RUN_START", 5),
        ("EVENT_KIND_RUN_END", 6),
    ],
}

_MESSAGES: dict[str, list[tuple[str, int, str, bool]]] = {
    # One block of one digitised channel, as the DAQ card delivers it.
    "SensorBlock": [
        ("rig", 1, "string", False),
        ("channel", 2, "string", False),  # sensor name: "accelerometer", "strain"
        ("run_id", 3, "string", False),
        ("sequence", 4, "uint64", False),  # per channel, from 0 in each run
        ("t0_s", 5, "double", False),  # simulation time of values[0], s
        ("sample_period_s", 6, "double", False),  # 1 / DAQ sample rate, s
        ("values", 7, "float", True),  # packed; volts as digitised (quantised, clipped)
        ("unit", 8, "string", False),  # unit of values: "V"
        ("range_min_v", 9, "double", False),  # digitiser input range, lower end, V
        ("range_max_v", 10, "double", False),  # digitiser input range, upper end, V
        ("resolution_v", 11, "double", False),  # one quantisation step (LSB), V
        ("bits", 12, "uint32", False),  # converter resolution, bits
    ],
    # The simulator's truth (not an instrument): for replay and tests, never for the analysis.
    "TruthBlock": [
        ("rig", 1, "string", False),
        ("run_id", 2, "string", False),
        ("sequence", 3, "uint64", False),
        ("t0_s", 4, "double", False),  # simulation time of the first sample, s
        ("sample_period_s", 5, "double", False),  # s
        ("n_modes", 6, "uint32", False),
        ("q_modal", 7, "double", True),  # row-major (n_samples, n_modes), m sqrt(kg) (mass-normalised)
        ("tip_deflection_m", 8, "double", True),  # (n_samples,), w at the plate tip, m, z up
        ("speed_mps", 9, "double", True),  # (n_samples,), actual tunnel speed, m/s
    ],
    # The tunnel's state, at a modest rate.
    "TunnelState": [
        ("rig", 1, "string", False),
        ("run_id", 2, "string", False),
        ("sequence", 3, "uint64", False),
        ("t_s", 4, "double", False),  # simulation time, s
        ("speed_set_mps", 5, "double", False),  # fan set point, m/s
        ("speed_mps", 6, "double", False),  # actual speed (after the fan lag), m/s
        ("alpha_deg", 7, "double", False),  # root angle of attack of the mount, deg
        ("air_density_kg_m3", 8, "double", False),
        ("turbulence_intensity", 9, "double", False),  # sigma_u / U, dimensionless
        ("turbulence_length_scale_m", 10, "double", False),  # integral length scale, m
        ("run_state", 11, ".vwt.wire.v1.RunState", False),
        ("segment_id", 12, "uint32", False),  # increments at every set-point change (dwell id)
        ("turbulence_spectrum", 13, "string", False),  # "dryden" or "von_karman"
        # Added in v1 (compatible: docs/RECORDING_FORMAT.md); recordings made before read false / "".
        ("estop_latched", 14, "bool", False),  # the emergency stop is latched (motion refused until reset)
        ("estop_cause", 15, "string", False),  # why it latched, one line ("" when not latched)
    ],
    # Everything that happens: commands, state changes, calibration set values, alarms, run start/end.
    "Event": [
        ("rig", 1, "string", False),
        ("run_id", 2, "string", False),
        ("sequence", 3, "uint64", False),
        ("t_s", 4, "double", False),  # simulation time, s
        ("kind", 5, ".vwt.wire.v1.EventKind", False),
        ("text", 6, "string", False),  # one human-readable line
        ("payload_json", 7, "string", False),  # JSON object (e.g. calibration set values, SI units in keys)
    ],
    # One instrument of the rig, in RunInfo.
    "InstrumentInfo": [
        ("name", 1, "string", False),  # channel name, as in sensor_key()
        ("kind", 2, "string", False),  # "velocity_accelerometer", "strain_gauge"
        ("x_m", 3, "double", False),  # position on the plate, m (ARCHITECTURE.md frame)
        ("y_m", 4, "double", False),
        ("unit", 5, "string", False),  # unit of the published values ("V")
        ("sample_rate_hz", 6, "double", False),
        ("description", 7, "string", False),
    ],
    # The run: published at run start and served by a queryable on the same key.
    "RunInfo": [
        ("rig", 1, "string", False),
        ("run_id", 2, "string", False),
        ("node", 3, "string", False),  # node name (as in alive_key)
        ("description", 4, "string", False),  # node description (software, version, host)
        ("config_toml", 5, "string", False),  # the full SimConfig as TOML (tunnel_sim.config_toml.dump_toml)
        ("frequencies_hz", 6, "double", True),  # in-vacuo natural frequencies of the model, Hz
        ("n_modes", 7, "uint32", False),
        ("instruments", 8, ".vwt.wire.v1.InstrumentInfo", True),
        ("seed", 9, "uint64", False),
        ("fast_mode", 10, "bool", False),
        ("schema_version", 11, "uint32", False),
        ("start_wall_time_ns", 12, "uint64", False),  # wall clock at run start, ns since the Unix epoch
        ("model_summary_json", 13, "string", False),  # further model facts as JSON (SI units in keys)
    ],
    # Written by the recorder, never published by a node: a received sample kept apart from the run's channels,
    # on vwt/<rig>/foreign (published by a session other than the run's node) or vwt/<rig>/rejected (failed
    # validation). Compatible addition (docs/RECORDING_FORMAT.md): readers of the run's channels ignore it.
    "Quarantined": [
        ("key_expr", 1, "string", False),  # the Zenoh key the sample arrived on
        ("encoding", 2, "string", False),  # its Zenoh encoding
        ("payload", 3, "bytes", False),  # its payload (the first max bytes of the recorder's quota)
        ("payload_size", 4, "uint64", False),  # the payload's full size, bytes (> len(payload): truncated)
        ("source_zid", 5, "string", False),  # Zenoh session id of the publisher ("" if the sample carried none)
        ("reason", 6, "string", False),  # why it is not in the run: one line
        ("receive_wall_time_ns", 7, "uint64", False),  # recorder's wall clock at receipt, ns since the epoch
    ],
}


def _build_file_descriptor() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(name=PROTO_FILE_NAME, package=PACKAGE, syntax="proto3")
    for enum_name, values in _ENUMS.items():
        enum = fdp.enum_type.add(name=enum_name)
        for value_name, number in values:
            enum.value.add(name=value_name, number=number)
    for msg_name, fields in _MESSAGES.items():
        msg = fdp.message_type.add(name=msg_name)
        for name, number, type_, repeated in fields:
            field = msg.field.add(name=name, number=number, json_name=_json_name(name))
            field.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
            if type_ in _SCALAR:
                field.type = _SCALAR[type_]
            else:
                short = type_.rsplit(".", 1)[-1]
                field.type = _F.TYPE_ENUM if short in _ENUMS else _F.TYPE_MESSAGE
                field.type_name = f".{PACKAGE}.{short}"
    return fdp


def _json_name(name: str) -> str:
    head, *rest = name.split("_")
    return head + "".join(p[:1].upper() + p[1:] for p in rest)


_FILE_PROTO = _build_file_descriptor()
_POOL = descriptor_pool.DescriptorPool()
_POOL.Add(_FILE_PROTO)

FILE_DESCRIPTOR_SET: bytes = descriptor_pb2.FileDescriptorSet(file=[_FILE_PROTO]).SerializeToString()
"""Serialized ``google.protobuf.FileDescriptorSet`` of the schema: the MCAP schema data of every channel."""


def _message_class(name: str) -> type[Message]:
    return message_factory.GetMessageClass(_POOL.FindMessageTypeByName(f"{PACKAGE}.{name}"))


SensorBlock: type[Message] = _message_class("SensorBlock")
TruthBlock: type[Message] = _message_class("TruthBlock")
TunnelState: type[Message] = _message_class("TunnelState")
Event: type[Message] = _message_class("Event")
RunInfo: type[Message] = _message_class("RunInfo")
InstrumentInfo: type[Message] = _message_class("InstrumentInfo")
Quarantined: type[Message] = _message_class("Quarantined")


class _EnumValues:
    """Integer constants of a protobuf enum, with name look-up both ways."""

    def __init__(self, enum_name: str, prefix: str) -> None:
        self._desc = _POOL.FindEnumTypeByName(f"{PACKAGE}.{enum_name}")
        self._prefix = prefix
        for value in self._desc.values:
            setattr(self, value.name[len(prefix):], value.number)

    def numbers(self) -> list[int]:
        """Every number the enum defines, in declaration order."""
        return [value.number for value in self._desc.values]

    def name(self, number: int) -> str:
        """Short lower-case name (``"running"``) of an enum number; ``"unknown(<n>)"`` if not defined."""
        value = self._desc.values_by_number.get(int(number))
        return value.name[len(self._prefix):].lower() if value is not None else f"unknown({int(number)})"

    def value(self, name: str) -> int:
        """Enum number of a short name (``"running"`` or ``"RUNNING"``)."""
        full = self._prefix + name.upper()
        if full not in self._desc.values_by_name:
            allowed = [v.name[len(self._prefix):].lower() for v in self._desc.values]
            raise WireError(f"unknown {self._desc.name} {name!r}; expected one of {allowed}")
        return self._desc.values_by_name[full].number


RunState = _EnumValues("RunState", "RUN_STATE_")
"""Run states: ``RunState.IDLE``, ``RUNNING``, ``CALIBRATING``, ``STOPPED``, ``ALARM`` (ints)."""

EventKind = _EnumValues("EventKind", "EVENT_KIND_")
"""Event kinds: ``EventKind.COMMAND``, ``STATE_CHANGE``, ``CALIBRATION``, ``ALARM``, ``RUN_START``,
``RUN_END`` (ints)."""

MESSAGE_CLASSES: dict[str, type[Message]] = {
    cls.DESCRIPTOR.full_name: cls for cls in (SensorBlock, TruthBlock, TunnelState, Event, RunInfo, Quarantined)
}
"""Full protobuf name -> message class, for every top-level wire message."""
