"""The linear scan over a file's data section, resynchronising on the next intact record after damage.

:func:`scan_data_section` yields every readable top-level record in file order; a stretch that does not parse
is skipped and reported as one :class:`daq.recording.mcapfile.Damage`. ``daq recover`` uses it, and the reader when a
file's summary is unusable (:func:`daq.recording.layout.read_layout`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from daq.recording.records import U64, ChunkData, RecordDamage, parse_chunk, parse_record
from daq.recording.mcapfile import Damage

__all__ = ["ScannedRecord", "scan_data_section"]


# A chunk record is found again after damage by its compression field: opcode(1) length(8) start(8) end(8)
# uncompressed size(8) crc(4), then the compression name's length and the name.
_CHUNK_NAME_OFFSET = 37
_RESYNC_PATTERNS = (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4")
_DATA_END = b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00"


@dataclass(frozen=True)
class ScannedRecord:
    """One record found by :func:`scan_data_section`: opcode, byte range, and its parsed content.

    ``content`` is a :class:`ChunkData` (checked) for a chunk, the :mod:`mcap.records` object for a header,
    schema, channel, message, metadata, attachment or data-end record, None for the index records.
    """

    opcode: int
    offset: int
    end: int
    content: object


def _parse_top_level(opcode: int, body: memoryview) -> object:
    from mcap.opcode import Opcode
    from mcap.records import Attachment, Channel, DataEnd, Header, Message, Metadata, Schema

    if opcode == Opcode.CHUNK:
        return parse_chunk(body)
    cls = {Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel, Opcode.METADATA: Metadata,
           Opcode.ATTACHMENT: Attachment, Opcode.DATA_END: DataEnd}.get(opcode)
    if cls is not None:
        return parse_record(cls, body)
    if opcode == Opcode.MESSAGE:
        return parse_record(Message, body, len(body))
    return None


def scan_data_section(buf: Any, path: str, damage: list[Damage], start: int = 8):
    """Every readable top-level record of the file, in file order, resynchronising after damage.

    Walks the records from ``start`` (after the magic). A record that is not an MCAP record, runs past
    the end of the file, or does not parse (a chunk with a bad CRC, undecodable compressed data, a bad
    length) is skipped: the scan searches on for the next intact chunk (found by its compression field
    and accepted only if it decodes and passes its CRC) or data-end record, and appends one :class:`Damage`
    for the skipped stretch. The scan ends at the data-end record, the footer, or the end of the file.

    Yields
    ------
    ScannedRecord
    """
    from mcap.opcode import Opcode

    known = {int(op) for op in Opcode} - {0}
    size = len(buf)
    pos = start
    last_end_ns: int | None = None
    while pos < size:
        opcode = buf[pos]
        reason = ""
        if pos + 9 > size:
            reason = f"truncated record header ({size - pos} bytes)"
        elif opcode not in known:
            reason = f"not an MCAP record (opcode 0x{opcode:02x})"
        else:
            (length,) = U64.unpack_from(buf, pos + 1)
            end = pos + 9 + length
            if end > size:
                reason = f"record {Opcode(opcode).name} announces {length} bytes, {size - pos - 9} remain"
            else:
                try:
                    content = _parse_top_level(opcode, memoryview(buf)[pos + 9:end])
                except RecordDamage as exc:
                    reason = f"{Opcode(opcode).name} record damaged: {exc}"
                else:
                    if isinstance(content, ChunkData):
                        last_end_ns = content.end_ns
                    yield ScannedRecord(opcode, pos, end, content)
                    if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                        return
                    pos = end
                    continue
        found = _resync(buf, pos + 1)
        if found is None:
            damage.append(Damage(path, pos, size - pos, f"{reason}; no intact record after it",
                                 None if last_end_ns is None else last_end_ns / 1e9, None))
            return
        nxt, content = found
        start_ns = content.start_ns if isinstance(content, ChunkData) else None
        damage.append(Damage(path, pos, nxt - pos, f"{reason}; resynchronised on the next intact record",
                             None if last_end_ns is None else last_end_ns / 1e9,
                             None if start_ns is None else start_ns / 1e9))
        pos = nxt


_CHAINABLE = frozenset({0x03, 0x04, 0x05, 0x07, 0x09, 0x0C})  # schema, channel, message, message index, attachment, metadata


def _chain_start(buf: Any, lo: int, hi: int) -> int:
    """The first offset in [lo, hi) from which intact records tile exactly up to ``hi`` (else ``hi``).

    After damage, the records between the damaged stretch and the next intact chunk (metadata, an
    attachment, a channel) are found again this way: a chain of records that parse and end exactly where
    the chunk starts is not there by chance.
    """
    for q in range(lo, hi):
        if buf[q] not in _CHAINABLE:
            continue
        p = q
        while p < hi and p + 9 <= hi and buf[p] in _CHAINABLE:
            end = p + 9 + U64.unpack_from(buf, p + 1)[0]
            if end > hi:
                break
            try:
                _parse_top_level(buf[p], memoryview(buf)[p + 9:end])
            except RecordDamage:
                break
            p = end
        if p == hi:
            return q
    return hi


def _resync(buf: Any, pos: int) -> tuple[int, object] | None:
    """The first offset >= ``pos`` where an intact chunk (or the data-end record) starts, and its content."""
    size = len(buf)
    data = buf  # bytes or mmap (both have find)
    search_from = {p: pos + _CHUNK_NAME_OFFSET for p in _RESYNC_PATTERNS}
    while True:
        candidates = []
        for pattern, frm in search_from.items():
            i = data.find(pattern, frm)
            if i >= 0:
                candidates.append((i - _CHUNK_NAME_OFFSET, pattern))
        j = data.find(_DATA_END, pos)
        if j >= 0 and j + 13 <= size:
            candidates.append((j, _DATA_END))
        if not candidates:
            return None
        at, pattern = min(candidates)
        if pattern == _DATA_END:
            return _chain_start(buf, pos, at), None
        if buf[at] == 0x06:
            (length,) = U64.unpack_from(buf, at + 1)
            if at + 9 + length <= size:
                try:
                    chunk = parse_chunk(memoryview(buf)[at + 9:at + 9 + length])
                except RecordDamage:
                    pass
                else:
                    start = _chain_start(buf, pos, at)
                    return (start, None) if start < at else (at, chunk)
        search_from[pattern] = at + _CHUNK_NAME_OFFSET + 1
        pos = max(pos, at + 1)
