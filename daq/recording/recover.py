"""Rebuilding a valid, indexed MCAP file from a truncated or damaged one (``daq recover BROKEN OUT``).

A recorder killed with SIGKILL (or a full disk, a power cut) leaves a file without its summary and footer;
mcap's indexed reader refuses it. Every chunk the recorder finished is complete in the file, though, so a
linear scan of the records (opcode, length, body) recovers them (:func:`daq.recording.scan.scan_data_section`).
A record that is damaged (not an MCAP record, a length that runs past the file, a chunk whose CRC does not
match or whose data do not decompress) does not stop the scan: it resynchronises on the next intact chunk
and goes on, and the skipped stretch is reported. Only the record being written when the process died
(running past the end of the file, nothing intact after it) ends the scan as a truncation.

Schemas and channels come from the records found, else from the input's summary when it is intact, else
(their chunk is lost) they are rebuilt from the wire schema: each lost channel's messages are identified by
the one wire message class they decode as exactly, and its key from their ``rig`` (and sensor ``channel``)
fields. Messages (exact bytes, log and publish times, sequence), metadata and attachments are written to a
new file with the mcap writer, which adds the chunk and message indexes, the statistics and the footer. The
output is written under a temporary name and renamed at the end, so the input is never truncated, even
when OUT is a hard link to it (which is refused anyway).
"""

from __future__ import annotations

import mmap
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from google.protobuf import unknown_fields
from google.protobuf.message import DecodeError
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

from daq import wire
from daq.recording.layout import read_layout
from daq.recording.records import ChunkData, RecordDamage, parse_record, walk_records
from daq.recording.scan import scan_data_section
from daq.recording.mcapfile import MCAP_MAGIC, Damage, McapFileError, check_mcap_file

__all__ = ["RecoverReport", "recover", "RecoverError", "RecoverOutputError"]

class RecoverError(McapFileError):
    """The input cannot be recovered, or the output cannot be written."""


class RecoverOutputError(RecoverError):
    """The output cannot be written: it exists (no ``force``), it is the input itself, or creating it failed."""


@dataclass
class RecoverReport:
    """What the recovery found and wrote.

    Attributes
    ----------
    messages : dict
        Topic -> messages written to the output.
    chunks_recovered, chunks_damaged : int
        Complete chunks copied, and damaged stretches skipped (a chunk with a bad CRC or undecodable data,
        a record with a damaged length...: ``damage`` says which).
    rebuilt_channels : dict
        Topic -> messages whose channel record was lost and that were attributed by the wire schema.
    unattributed_messages : int
        Messages of lost channels that no wire message class decodes exactly (not written).
    damage : list of Damage
        Every damaged stretch skipped (the truncated end is not damage: see ``stop_reason``).
    data_section_complete : bool
        The input's data section was complete (the scan reached its DataEnd record): at most the summary
        and footer were missing.
    scanned_bytes, input_bytes : int
        Bytes of the input consumed by complete records, and the input size (the difference is lost).
    stop_reason : str
        Why the scan stopped.
    """

    input_path: Path
    output_path: Path
    messages: dict[str, int] = field(default_factory=dict)
    metadata: int = 0
    attachments: int = 0
    chunks_recovered: int = 0
    chunks_damaged: int = 0
    data_section_complete: bool = False
    scanned_bytes: int = 0
    input_bytes: int = 0
    stop_reason: str = ""
    rebuilt_channels: dict[str, int] = field(default_factory=dict)
    unattributed_messages: int = 0
    damage: list[Damage] = field(default_factory=list)
    header_damage: str = ""

    @property
    def total_messages(self) -> int:
        return sum(self.messages.values())

    def as_dict(self) -> dict[str, Any]:
        return {"input": str(self.input_path), "output": str(self.output_path), "messages": self.messages,
                "total_messages": self.total_messages, "metadata": self.metadata, "attachments": self.attachments,
                "chunks_recovered": self.chunks_recovered, "chunks_damaged": self.chunks_damaged,
                "data_section_complete": self.data_section_complete, "scanned_bytes": self.scanned_bytes, "input_bytes": self.input_bytes,
                "lost_bytes": self.input_bytes - self.scanned_bytes, "stop_reason": self.stop_reason,
                "rebuilt_channels": self.rebuilt_channels, "unattributed_messages": self.unattributed_messages,
                "damage": [d.as_dict() for d in self.damage], "header_damage": self.header_damage or None}


class _Rewriter:
    """Maps the input's schema/channel ids onto a new writer, registering them on first use.

    Messages whose channel is unknown (its record was in a lost chunk) wait in ``orphans`` until the end
    (:meth:`finish_orphans`: the input's summary, else the wire schema, says which channel they were on).
    """

    def __init__(self, writer: Writer, report: RecoverReport) -> None:
        self.writer = writer
        self.report = report
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.schema_map: dict[int, int] = {}
        self.channel_map: dict[int, int] = {}
        self.orphans: dict[int, list[Message]] = {}
        self.wire_schema_ids: dict[str, int] = {}

    def schema(self, s: Schema) -> None:
        self.schemas.setdefault(s.id, s)

    def channel(self, c: Channel) -> None:
        self.channels.setdefault(c.id, c)

    def _out_channel(self, channel_id: int) -> int | None:
        out = self.channel_map.get(channel_id)
        if out is not None:
            return out
        c = self.channels.get(channel_id)
        if c is None:
            return None
        sid = 0
        if c.schema_id != 0:
            s = self.schemas.get(c.schema_id)
            if s is None:
                return None
            sid = self.schema_map.get(s.id)
            if sid is None:
                sid = self.writer.register_schema(name=s.name, encoding=s.encoding, data=s.data)
                self.schema_map[s.id] = sid
        out = self.writer.register_channel(topic=c.topic, message_encoding=c.message_encoding, schema_id=sid,
                                           metadata=dict(c.metadata))
        self.channel_map[channel_id] = out
        return out

    def message(self, m: Message) -> None:
        cid = self._out_channel(m.channel_id)
        if cid is None:
            self.orphans.setdefault(m.channel_id, []).append(m)
            return
        self._write(cid, self.channels[m.channel_id].topic, m)

    def _write(self, cid: int, topic: str, m: Message) -> None:
        self.writer.add_message(channel_id=cid, log_time=m.log_time, data=m.data, publish_time=m.publish_time,
                                sequence=m.sequence)
        self.report.messages[topic] = self.report.messages.get(topic, 0) + 1

    def finish_orphans(self, summary_schemas: dict[int, Schema], summary_channels: dict[int, Channel]) -> None:
        """Write the messages of lost channels: from the input's summary, else rebuilt with the wire schema."""
        for s in summary_schemas.values():
            self.schema(s)
        for c in summary_channels.values():
            self.channel(c)
        for channel_id, messages in sorted(self.orphans.items()):
            cid = self._out_channel(channel_id)
            if cid is not None:
                for m in messages:
                    self._write(cid, self.channels[channel_id].topic, m)
                continue
            for topic, cls, group in _attribute_by_wire_schema(messages):
                if cls is None:
                    self.report.unattributed_messages += len(group)
                    continue
                out = self._wire_channel(topic, cls)
                for m in group:
                    self._write(out, topic, m)
                self.report.rebuilt_channels[topic] = self.report.rebuilt_channels.get(topic, 0) + len(group)
        self.orphans.clear()

    def _wire_channel(self, topic: str, cls: Any) -> int:
        """A channel registered as the recorder registers it (:mod:`daq.recorder.recorder`), for a rebuilt topic."""
        name = cls.DESCRIPTOR.full_name
        sid = self.wire_schema_ids.get(name)
        if sid is None:
            sid = self.wire_schema_ids[name] = self.writer.register_schema(
                name=name, encoding="protobuf", data=wire.FILE_DESCRIPTOR_SET)
        parsed = wire.parse_key(topic)
        meta = {"zenoh_key_expr": topic, "zenoh_encoding": wire.encoding_for(cls), "rig": parsed.rig,
                "kind": parsed.topic, "rebuilt_by": "daq recover (channel record lost)"}
        if parsed.name is not None:
            meta["sensor"] = parsed.name
        for out_id, c in self.channels.items():  # the same topic may already be known under another id
            if c.topic == topic and out_id in self.channel_map:
                return self.channel_map[out_id]
        return self.writer.register_channel(topic=topic, message_encoding="protobuf", schema_id=sid, metadata=meta)


def _exact_class(data: bytes) -> list[Any]:
    """The wire message classes that decode ``data`` exactly (no unknown field, same bytes re-encoded)."""
    out = []
    for cls in wire.TOPIC_MESSAGE.values():
        try:
            m = cls.FromString(data)
        except DecodeError:
            continue
        if len(unknown_fields.UnknownFieldSet(m)) == 0 and m.SerializeToString() == data:
            out.append(cls)
    return out


def _wire_topic(cls: Any, data: bytes) -> str | None:
    """The key a wire message of class ``cls`` was published on (from its rig and sensor fields)."""
    m = cls.FromString(data)
    kind = next(k for k, c in wire.TOPIC_MESSAGE.items() if c is cls)
    try:
        if kind == "sensor":
            return wire.sensor_key(m.rig, m.channel)
        return {"truth": wire.truth_key, "state": wire.state_key, "event": wire.event_key,
                "run": wire.run_key}[kind](m.rig)
    except wire.WireError:
        return None


def _attribute_by_wire_schema(messages: list[Message]) -> list[tuple[str, Any, list[Message]]]:
    """Split the messages of one lost channel by the topic the wire schema gives them.

    A channel carries one message class: the class that decodes every one of its messages exactly (checked
    on up to 64 of them). Returns ``(topic, class, messages)`` groups; class None for those that could not
    be attributed (no single class, or no valid rig name).
    """
    sample = messages[:: max(1, len(messages) // 64)][:64]
    common: set[Any] | None = None
    for m in sample:
        classes = set(_exact_class(bytes(m.data)))
        common = classes if common is None else common & classes
    if not common or len(common) != 1:
        return [("", None, messages)]
    (cls,) = common
    groups: dict[str, list[Message]] = {}
    lost: list[Message] = []
    for m in messages:
        try:
            topic = _wire_topic(cls, bytes(m.data))
        except DecodeError:
            topic = None
        if topic is None:
            lost.append(m)
        else:
            groups.setdefault(topic, []).append(m)
    out: list[tuple[str, Any, list[Message]]] = [(t, cls, g) for t, g in groups.items()]
    if lost:
        out.append(("", None, lost))
    return out


def _check_paths(broken: Path, out: Path, force: bool) -> None:
    """Refuse an input that is not MCAP, and an output that is the input (same file, link) or exists."""
    try:
        check_mcap_file(broken, need_footer=False)
    except McapFileError as exc:
        raise RecoverError(f"cannot recover: {exc}") from exc
    if out.exists():
        try:
            same = os.path.samefile(out, broken)
        except OSError:
            same = out.resolve() == broken.resolve()
        if same:
            raise RecoverOutputError(f"the output {str(out)!r} is the broken file itself (the same file, a hard or "
                               f"symbolic link to it); choose another name")
        if not force:
            raise RecoverOutputError(f"refusing to overwrite {str(out)!r} (use --force)")
        if out.is_dir():
            raise RecoverOutputError(f"the output {str(out)!r} is a directory")


def _copy_records(mm: Any, broken: Path, writer: Writer, rw: _Rewriter, report: RecoverReport) -> None:
    """The scan: every intact record of the input into the writer; fills the report's counts."""
    from mcap.records import Header

    started = False
    for r in scan_data_section(mm, str(broken), report.damage):
        content = r.content
        if r.opcode == Opcode.HEADER and not started:
            assert isinstance(content, Header)
            writer.start(profile=content.profile, library=content.library or "vwt-daq recover")
            started = True
        elif not started:
            writer.start(profile="", library="vwt-daq recover")
            started = True
        if r.opcode == Opcode.CHUNK:
            assert isinstance(content, ChunkData)
            _copy_chunk(content.records, rw)
            report.chunks_recovered += 1
        elif r.opcode == Opcode.SCHEMA:
            rw.schema(content)  # type: ignore[arg-type]
        elif r.opcode == Opcode.CHANNEL:
            rw.channel(content)  # type: ignore[arg-type]
        elif r.opcode == Opcode.MESSAGE:
            rw.message(content)  # type: ignore[arg-type]
        elif r.opcode == Opcode.METADATA:
            writer.add_metadata(content.name, dict(content.metadata))  # type: ignore[attr-defined]
            report.metadata += 1
        elif r.opcode == Opcode.ATTACHMENT:
            a: Any = content
            writer.add_attachment(create_time=a.create_time, log_time=a.log_time, name=a.name,
                                  media_type=a.media_type, data=a.data)
            report.attachments += 1
        elif r.opcode in (Opcode.DATA_END, Opcode.FOOTER):
            report.data_section_complete = True
        # message indexes, chunk indexes, statistics...: rebuilt by the writer
        report.scanned_bytes = r.end
    if not started:
        writer.start(profile="", library="vwt-daq recover")


def _copy_chunk(records: bytes, rw: _Rewriter) -> None:
    """The schemas, channels and messages of one decompressed, CRC-checked chunk."""
    try:
        for opcode, b0, b1 in walk_records(records):
            if opcode == Opcode.SCHEMA:
                rw.schema(parse_record(Schema, records[b0:b1]))
            elif opcode == Opcode.CHANNEL:
                rw.channel(parse_record(Channel, records[b0:b1]))
            elif opcode == Opcode.MESSAGE:
                rw.message(parse_record(Message, records[b0:b1], b1 - b0))
    except RecordDamage:
        pass  # a CRC-valid chunk with a broken inner record: keep what came before it


def _finish_report(report: RecoverReport) -> None:
    """Tell the truncated end (the record being written when the recorder died: the stop reason) from damage."""
    tail = report.damage[-1] if report.damage else None
    at_end = tail is not None and tail.offset + tail.length == report.input_bytes
    if tail is not None and at_end and "no intact record after it" in tail.what and (
            "announces" in tail.what or "truncated record header" in tail.what):
        report.damage.pop()
        report.stop_reason = f"truncated at byte {tail.offset}: {tail.what.split(';')[0]}"
    elif report.data_section_complete:
        report.stop_reason = "end of the data section (the file was complete)"
    elif tail is not None and at_end:
        report.stop_reason = f"damaged end at byte {tail.offset}: {tail.what}"
    else:
        report.stop_reason = "end of file"
    report.chunks_damaged = len(report.damage)


def recover(broken: str | Path, out: str | Path, force: bool = False) -> RecoverReport:
    """Rebuild a valid indexed MCAP file ``out`` from a (possibly truncated or damaged) MCAP file ``broken``.

    Parameters
    ----------
    broken : path
        The damaged recording (a complete one is copied as is, re-chunked).
    out : path
        The file to write; refused if it exists unless ``force``, and if it is ``broken`` itself (the same
        path, or a hard or symbolic link to it).
    force : bool
        Overwrite ``out``.

    Returns
    -------
    RecoverReport

    Raises
    ------
    RecoverError
        ``broken`` is missing, empty or not MCAP (garbage), or nothing at all can be recovered from it
        (its Header is damaged and no intact record follows); ``out`` exists or cannot be written.
    """
    broken, out = Path(broken), Path(out)
    _check_paths(broken, out, force)
    report = RecoverReport(input_path=broken, output_path=out, input_bytes=broken.stat().st_size)
    tmp = out.with_name(f".{out.name}.recovering-{os.getpid()}")
    try:
        f = open(broken, "rb")
    except OSError as exc:
        raise RecoverError(f"cannot read {str(broken)!r}: {exc.strerror}") from exc
    try:
        out_file = open(tmp, "xb")
    except OSError as exc:
        f.close()
        raise RecoverOutputError(f"cannot create {str(out)!r}: {exc.strerror}") from exc
    try:
        with f, out_file:
            mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
            try:
                layout = read_layout(mm, broken, scan=False)  # the summary's channels, if it is intact
                report.header_damage = next((d.what for d in layout.damage if "Header" in d.what), "")
                writer = Writer(out_file, compression=CompressionType.ZSTD)
                rw = _Rewriter(writer, report)
                report.scanned_bytes = len(MCAP_MAGIC)
                _copy_records(mm, broken, writer, rw, report)
                rw.finish_orphans(layout.schemas, layout.channels)  # empty unless the summary is intact
                _finish_report(report)
                if report.total_messages == 0 and report.metadata == 0 and report.header_damage:
                    raise RecoverError(f"cannot recover {str(broken)!r}: the MCAP magic is not followed by a "
                                       f"Header record and no intact record follows (garbage, or cut right after "
                                       f"the magic); nothing to recover")
                writer.add_metadata("recovered", {
                    "source": str(broken), "recovered_wall_time_ns": str(time.time_ns()),
                    "scanned_bytes": str(report.scanned_bytes), "input_bytes": str(report.input_bytes),
                    "chunks_recovered": str(report.chunks_recovered), "chunks_damaged": str(report.chunks_damaged),
                    "stop_reason": report.stop_reason})
                writer.finish()
            finally:
                mm.close()
        if out.exists() and not force:
            raise RecoverOutputError(f"refusing to overwrite {str(out)!r} (it appeared while recovering; use --force)")
        os.replace(tmp, out)
    except OSError as exc:  # writing the output (the input is mapped): no space, read-only, permission
        raise RecoverOutputError(f"cannot write {str(out)!r}: {exc.strerror or exc}") from exc
    finally:
        tmp.unlink(missing_ok=True)
    return report
