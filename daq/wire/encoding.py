"""The wire schema's encodings: the Zenoh encoding string of each message, and its bytes decoded with checks.

Part of the node-DAQ contract, imported through :mod:`daq.wire`.
"""

from __future__ import annotations

from google.protobuf.message import DecodeError, Message

from daq.wire.messages import MESSAGE_CLASSES, PACKAGE, WireError

__all__ = ["PROTOBUF_ENCODING", "JSON_ENCODING", "encoding_for", "message_class_for_encoding", "decode"]

PROTOBUF_ENCODING = "application/protobuf"
"""Zenoh encoding of every protobuf sample (with the message's full name as schema)."""

JSON_ENCODING = "application/json"
"""Zenoh encoding of command and reply payloads."""


def encoding_for(message: type[Message] | Message) -> str:
    """Zenoh encoding string of a message class or instance: ``application/protobuf;vwt.wire.v1.<Name>``."""
    return f"{PROTOBUF_ENCODING};{message.DESCRIPTOR.full_name}"


def message_class_for_encoding(encoding: str) -> type[Message]:
    """Message class named by a Zenoh encoding string (see :func:`encoding_for`)."""
    text = str(encoding)
    base, _, schema = text.partition(";")
    if base != PROTOBUF_ENCODING or schema not in MESSAGE_CLASSES:
        raise WireError(
            f"encoding {text!r} is not one of this schema's ({PROTOBUF_ENCODING};{PACKAGE}.<Message>)"
        )
    return MESSAGE_CLASSES[schema]


def decode(cls: type[Message], data: bytes | bytearray | memoryview) -> Message:
    """Parse ``data`` as a ``cls`` message; :class:`WireError` on malformed bytes."""
    msg = cls()
    try:
        msg.ParseFromString(bytes(data))
    except DecodeError as exc:
        raise WireError(f"malformed {cls.DESCRIPTOR.name} payload ({len(data)} bytes): {exc}") from exc
    return msg

