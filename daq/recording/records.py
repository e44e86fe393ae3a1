"""One MCAP record taken apart with every size checked: chunks decompressed and CRC-checked, records walked.

- :func:`parse_chunk`: a chunk record's body, its sizes, decompression and CRC checked;
- :func:`walk_records`: the (opcode, body) ranges of consecutive records, each length checked;
- :func:`parse_record`: one record body through :mod:`mcap.records`;

each raising :class:`RecordDamage` (caught by the readers and turned into a :class:`daq.recording.mcapfile.Damage`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = ["U64", "RecordDamage", "ChunkData", "parse_chunk", "walk_records", "parse_record"]


class RecordDamage(Exception):
    """Internal: a record that does not parse (caught by the readers and turned into a :class:`daq.recording.mcapfile.Damage`)."""


_CHUNK_FIXED = struct.Struct("<QQQI")  # message start, message end, uncompressed size, uncompressed crc
_U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")
"""Little-endian uint64: the length field of every record."""
_MAX_UNCOMPRESSED = 1 << 31  # 2 GiB: no chunk of a recording is larger; a damaged size field is refused


@dataclass(frozen=True)
class ChunkData:
    """A chunk record taken apart and checked: its time span (ns) and its decompressed records."""

    start_ns: int
    end_ns: int
    records: bytes


def parse_chunk(body: bytes | memoryview) -> ChunkData:
    """Decode one chunk record's body (after opcode and length), checking sizes, compression and CRC.

    Raises
    ------
    RecordDamage
        A field that does not fit the record, an unknown compression, data that do not decompress to
        the announced size, or a CRC mismatch.
    """
    import zlib

    import lz4.frame
    import zstandard

    n = len(body)
    if n < _CHUNK_FIXED.size + 4 + 8:
        raise RecordDamage(f"chunk record of {n} bytes is too short")
    start_ns, end_ns, size, crc = _CHUNK_FIXED.unpack_from(body, 0)
    (clen,) = _U32.unpack_from(body, 28)
    if 32 + clen + 8 > n:
        raise RecordDamage(f"chunk compression name of {clen} bytes runs past the record")
    compression = bytes(body[32:32 + clen])
    (rlen,) = U64.unpack_from(body, 32 + clen)
    if 40 + clen + rlen != n:
        raise RecordDamage(f"chunk records length {rlen} does not match the record ({n - 40 - clen} bytes)")
    if size > _MAX_UNCOMPRESSED:
        raise RecordDamage(f"chunk announces {size} uncompressed bytes")
    records = body[40 + clen:]
    try:
        if compression == b"zstd":
            data = zstandard.ZstdDecompressor().decompress(records, max_output_size=size)
        elif compression == b"lz4":
            data = lz4.frame.decompress(bytes(records))
        elif compression == b"":
            data = bytes(records)
        else:
            raise RecordDamage(f"unknown chunk compression {compression[:16]!r}")
    except RecordDamage:
        raise
    except Exception as exc:  # zstandard.ZstdError, lz4's RuntimeError: the compressed bytes are damaged
        raise RecordDamage(f"{compression.decode('ascii', 'replace')} data do not decompress ({exc})") from None
    if len(data) != size:
        raise RecordDamage(f"chunk decompresses to {len(data)} bytes, {size} announced")
    if crc != 0 and zlib.crc32(data) != crc:
        raise RecordDamage("chunk CRC mismatch")
    return ChunkData(start_ns, end_ns, data)


def walk_records(buf: bytes | memoryview, start: int = 0, end: int | None = None):
    """(opcode, body_start, body_end) of each record in ``buf[start:end]``.

    Raises
    ------
    RecordDamage
        A record header or body that runs past ``end``.
    """
    end = len(buf) if end is None else end
    pos = start
    unpack = U64.unpack_from
    while pos < end:
        if pos + 9 > end:
            raise RecordDamage(f"record header at byte {pos} runs past the end")
        (length,) = unpack(buf, pos + 1)
        body_end = pos + 9 + length
        if body_end > end:
            raise RecordDamage(f"record at byte {pos} announces {length} bytes, {end - pos - 9} remain")
        yield buf[pos], pos + 9, body_end
        pos = body_end


def parse_record(cls: type, body: bytes | memoryview, *extra: int):
    """``cls.read`` (an :mod:`mcap.records` class) of one record body; :class:`RecordDamage` if malformed."""
    from io import BytesIO

    from mcap.data_stream import ReadDataStream

    try:
        return cls.read(ReadDataStream(BytesIO(bytes(body))), *extra)
    except Exception as exc:  # EndOfFile, struct.error, UnicodeDecodeError of a damaged body
        raise RecordDamage(f"{cls.__name__} record does not parse ({type(exc).__name__})") from None
