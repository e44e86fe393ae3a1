"""The layout of a recording file: header, schemas, channels, chunk positions and metadata.

Read from the summary section when it is intact (its CRC is checked and every record in it parses), else from
the linear scan (:func:`daq.recording.scan.scan_data_section`); what could not be read is a
:class:`daq.recording.mcapfile.Damage` of the layout.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daq.recording.records import U64, RecordDamage, parse_record, walk_records
from daq.recording.scan import ScannedRecord, scan_data_section
from daq.recording.mcapfile import MCAP_MAGIC, Damage

__all__ = ["ChunkRef", "McapLayout", "read_layout"]


@dataclass(frozen=True)
class ChunkRef:
    """Where one chunk is (offset and length of the record in the file) and its message time span (ns)."""

    offset: int
    length: int
    start_ns: int
    end_ns: int


@dataclass
class McapLayout:
    """What a reader needs to know of a file before reading its messages (see :func:`read_layout`).

    It answers ``get_header()``, ``get_summary()`` and ``iter_metadata()`` like mcap's reader does, so
    :func:`daq.recording.schema_compat.schema_support` takes it.
    """

    path: Path
    size: int
    profile: str = ""
    library: str = ""
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)
    chunks: list[ChunkRef] = field(default_factory=list)
    metadata: list[Any] = field(default_factory=list)  # mcap.records.Metadata
    attachments: list[str] = field(default_factory=list)
    statistics: Any = None
    from_summary: bool = False
    damage: list[Damage] = field(default_factory=list)
    scanned: list[ScannedRecord] | None = None  # the scan's records when there was no intact summary

    def get_header(self) -> Any:
        from mcap.records import Header

        return Header(profile=self.profile, library=self.library)

    def get_summary(self) -> Any:
        return self

    def iter_metadata(self) -> Any:
        return iter(self.metadata)


def read_layout(buf: Any, path: str | Path, scan: bool = True) -> McapLayout:
    """Header, schemas, channels, chunk positions and metadata of an open file (``buf``: bytes or mmap).

    The summary section is used when its CRC (in the footer) matches and every record in it parses;
    otherwise a :class:`Damage` says so and (``scan``) the data section is scanned (:func:`scan_data_section`).
    """
    from mcap.opcode import Opcode
    from mcap.records import Header

    p = Path(path)
    layout = McapLayout(path=p, size=len(buf))
    name = str(p)
    head_end = len(MCAP_MAGIC)
    try:
        records = walk_records(buf, head_end, min(len(buf), head_end + 9 + (1 << 20)))
        opcode, b0, b1 = next(records)
        if opcode != Opcode.HEADER:
            raise RecordDamage(f"opcode 0x{opcode:02x} where the Header record should be")
        header = parse_record(Header, buf[b0:b1])
        layout.profile, layout.library = header.profile, header.library
    except (RecordDamage, StopIteration) as exc:
        layout.damage.append(Damage(name, head_end, 9, f"the Header record is damaged ({exc or 'missing'})"))
    try:
        _read_summary(buf, layout)
        layout.from_summary = True
    except RecordDamage as exc:
        layout.schemas, layout.channels, layout.chunks, layout.metadata = {}, {}, [], []
        layout.attachments, layout.statistics = [], None
        if scan:
            layout.damage.append(Damage(name, 0, 0, f"summary section unusable ({exc}): the data section was scanned"))
            _scan_layout(buf, layout)
    return layout


def _read_summary(buf: Any, layout: McapLayout) -> None:
    import zlib

    from mcap.opcode import Opcode
    from mcap.records import AttachmentIndex, Channel, ChunkIndex, MetadataIndex, Schema, Statistics

    size = len(buf)
    footer_at = size - len(MCAP_MAGIC) - 29
    if footer_at < len(MCAP_MAGIC) or buf[footer_at] != Opcode.FOOTER or U64.unpack_from(buf, footer_at + 1)[0] != 20:
        raise RecordDamage("no Footer record before the closing magic")
    summary_start, _offset_start, crc = struct.unpack_from("<QQI", buf, footer_at + 9)
    if summary_start == 0:
        raise RecordDamage("the file has no summary section")
    if not len(MCAP_MAGIC) < summary_start <= footer_at:
        raise RecordDamage(f"the footer's summary start {summary_start} is outside the file")
    if crc != 0 and zlib.crc32(buf[summary_start:footer_at + 25]) != crc:
        raise RecordDamage("summary CRC mismatch")
    metadata_index = []
    for opcode, b0, b1 in walk_records(buf, summary_start, footer_at):
        body = buf[b0:b1]
        if opcode == Opcode.SCHEMA:
            s = parse_record(Schema, body)
            layout.schemas[s.id] = s
        elif opcode == Opcode.CHANNEL:
            c = parse_record(Channel, body)
            layout.channels[c.id] = c
        elif opcode == Opcode.CHUNK_INDEX:
            ci = parse_record(ChunkIndex, body)
            if not (len(MCAP_MAGIC) <= ci.chunk_start_offset and ci.chunk_start_offset + ci.chunk_length <= size):
                raise RecordDamage(f"a chunk index points outside the file (byte {ci.chunk_start_offset})")
            layout.chunks.append(ChunkRef(ci.chunk_start_offset, ci.chunk_length, ci.message_start_time,
                                          ci.message_end_time))
        elif opcode == Opcode.METADATA_INDEX:
            metadata_index.append(parse_record(MetadataIndex, body))
        elif opcode == Opcode.ATTACHMENT_INDEX:
            layout.attachments.append(parse_record(AttachmentIndex, body).name)
        elif opcode == Opcode.STATISTICS:
            layout.statistics = parse_record(Statistics, body)
    layout.chunks.sort(key=lambda c: c.offset)
    _read_indexed_metadata(buf, layout, metadata_index)


def _read_indexed_metadata(buf: Any, layout: McapLayout, metadata_index: list[Any]) -> None:
    """The metadata records the summary's metadata indexes point at (a damaged one is skipped and reported)."""
    from mcap.opcode import Opcode
    from mcap.records import Metadata

    size = len(buf)
    for mi in metadata_index:
        at, n = mi.offset, mi.length
        if at + n > size or n < 9 or buf[at] != Opcode.METADATA:
            layout.damage.append(Damage(str(layout.path), at, n, "a metadata record is damaged (skipped)"))
            continue
        try:
            layout.metadata.append(parse_record(Metadata, buf[at + 9:at + n]))
        except RecordDamage as exc:
            layout.damage.append(Damage(str(layout.path), at, n, f"a metadata record is damaged ({exc}): skipped"))


def _scan_layout(buf: Any, layout: McapLayout) -> None:
    from mcap.opcode import Opcode

    scanned = []
    for r in scan_data_section(buf, str(layout.path), layout.damage):
        if r.opcode == Opcode.CHUNK:
            c = r.content
            layout.chunks.append(ChunkRef(r.offset, r.end - r.offset, c.start_ns, c.end_ns))
        elif r.opcode == Opcode.SCHEMA:
            layout.schemas.setdefault(r.content.id, r.content)
        elif r.opcode == Opcode.CHANNEL:
            layout.channels.setdefault(r.content.id, r.content)
        elif r.opcode == Opcode.METADATA:
            layout.metadata.append(r.content)
        elif r.opcode == Opcode.ATTACHMENT:
            layout.attachments.append(r.content.name)
        scanned.append(r)
    layout.scanned = scanned
