"""The one loop over a recording file's messages: chunks checked (sizes, decompression, CRC), damage reported.

:func:`iter_messages` decodes with the wire schema; :func:`iter_raw_messages` yields the raw payloads (the
replay); :func:`open_recording_file` maps a file and reads its layout (summary checked, or a scan).
"""

from __future__ import annotations

import mmap
import struct
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterable, Iterator

from google.protobuf.message import DecodeError
from mcap.opcode import Opcode
from mcap.records import Channel

from daq import wire
from daq.recording.layout import ChunkRef, McapLayout, read_layout
from daq.recording.records import RecordDamage, parse_chunk, parse_record
from daq.recording.scan import ScannedRecord, scan_data_section
from daq.recording.mcapfile import Damage, check_mcap_file

__all__ = ["ALL_KINDS", "iter_messages", "iter_raw_messages", "iter_chunk_messages", "open_recording_file"]


_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_LENGTH = struct.Struct("<Q")

ALL_KINDS: frozenset[str] = frozenset(wire.TOPIC_MESSAGE)
"""Every topic kind of the wire schema (``sensor``, ``truth``, ``state``, ``event``, ``run``)."""


def _chunk_messages(records: bytes, channels: dict[int, Any], chunk: ChunkRef | None, path: str,
                    damage: list[Damage]) -> Iterator[tuple[str, bytes, int, int, int]]:
    """The messages of one decompressed (CRC-checked) chunk; channel records in it are added to ``channels``.

    Walks the records with ``struct`` (the generic mcap record classes cost ~15 us per message; this ~1 us).
    A record running past the chunk, or a message on a channel the file never declared, is damage.
    """
    unpack_head = _MESSAGE_HEAD.unpack_from
    unpack_len = _LENGTH.unpack_from
    pos, end = 0, len(records)
    unknown = 0
    while pos < end:
        if pos + 9 > end:
            break
        opcode = records[pos]
        (length,) = unpack_len(records, pos + 1)
        stop = pos + 9 + length
        if stop > end:
            break
        if opcode == Opcode.MESSAGE and length >= 22:
            cid, seq, log_ns, pub_ns = unpack_head(records, pos + 9)
            ch = channels.get(cid)
            if ch is None:
                unknown += 1
            else:
                yield ch.topic, records[pos + 31:stop], log_ns, pub_ns, seq
        elif opcode == Opcode.CHANNEL:
            try:
                c = parse_record(Channel, records[pos + 9:stop])
            except RecordDamage:
                pass
            else:
                channels.setdefault(c.id, c)
        pos = stop
    offset, length = (chunk.offset, chunk.length) if chunk is not None else (0, 0)
    span = (chunk.start_ns / 1e9, chunk.end_ns / 1e9) if chunk is not None else (None, None)
    if pos != end:
        damage.append(Damage(path, offset, length, f"a record at byte {pos} of the decompressed chunk runs past "
                             f"its end: the rest of the chunk is lost", *span))
    if unknown:
        damage.append(Damage(path, offset, length, f"{unknown} message(s) on channels the file does not declare",
                             *span))


def _file_messages(buf: Any, layout: McapLayout, damage: list[Damage]) -> Iterator[tuple[str, bytes, int, int, int]]:
    """(topic, data, log_time_ns, publish_time_ns, sequence) of every intact message of one file, in file order.

    With an intact summary: each chunk of the chunk index, checked (:func:`daq.recording.records.parse_chunk`: sizes,
    decompression, CRC); a damaged chunk is skipped and appended to ``damage`` with the time span it held.
    Without one: the records the linear scan found (it already skipped and reported the damage).
    """
    path = str(layout.path)
    channels = dict(layout.channels)
    if layout.scanned is not None:
        yield from _scanned_messages(layout.scanned, channels, path, damage)
        return
    yield from iter_chunk_messages(buf, layout, layout.chunks, damage, channels)
    if not layout.chunks and layout.statistics is not None and layout.statistics.message_count:
        # an unchunked file: its messages are top-level records
        for r in scan_data_section(buf, path, damage):
            if r.opcode == Opcode.MESSAGE and r.content.channel_id in channels:
                m = r.content
                yield channels[m.channel_id].topic, m.data, m.log_time, m.publish_time, m.sequence


def iter_chunk_messages(buf: Any, layout: McapLayout, refs: Iterable[ChunkRef], damage: list[Damage],
                        channels: dict[int, Any] | None = None) -> Iterator[tuple[str, bytes, int, int, int]]:
    """(topic, data, log_time_ns, publish_time_ns, sequence) of the messages of some chunks of the chunk index.

    Each chunk is checked as :func:`iter_messages` checks it (a damaged one is skipped and appended to
    ``damage``); random access by time reads only the chunks whose span it needs.
    """
    path = str(layout.path)
    channels = dict(layout.channels) if channels is None else channels
    for ref in refs:
        body = memoryview(buf)[ref.offset + 9:ref.offset + ref.length]
        try:
            if ref.length < 9 or buf[ref.offset] != Opcode.CHUNK or \
                    struct.unpack_from("<Q", buf, ref.offset + 1)[0] != ref.length - 9:
                raise RecordDamage("no chunk record where the chunk index points")
            chunk = parse_chunk(body)
        except RecordDamage as exc:
            damage.append(Damage(path, ref.offset, ref.length, f"chunk damaged ({exc}): skipped",
                                 ref.start_ns / 1e9, ref.end_ns / 1e9))
            continue
        finally:
            body.release()
            _drop_pages(buf, ref.offset, ref.length)
        yield from _chunk_messages(chunk.records, channels, ref, path, damage)


def _drop_pages(buf: Any, offset: int, length: int) -> None:
    """Let the kernel take back the mapped pages of a chunk once it is decompressed (``MADV_DONTNEED``): they
    stay in the page cache, not in the process's resident set, so that reading a file of any length through
    its mapping does not hold the whole file resident (an hour's 40 MB MCAP did, a third of the peak of
    ``analysis lco``). A later access reads them in again; a buffer that is not a mapping is left alone."""
    if not isinstance(buf, mmap.mmap) or not hasattr(mmap, "MADV_DONTNEED"):
        return
    start = offset - offset % mmap.PAGESIZE
    end = min(len(buf), offset + length)
    end -= end % mmap.PAGESIZE  # whole pages only: the last one may hold the next chunk's start
    if end > start:
        try:
            buf.madvise(mmap.MADV_DONTNEED, start, end - start)
        except (OSError, ValueError):  # advice only
            pass


def _scanned_messages(scanned: list[ScannedRecord], channels: dict[int, Any], path: str, damage: list[Damage]
                      ) -> Iterator[tuple[str, bytes, int, int, int]]:
    """The messages of the records a linear scan found (the file's summary was unusable)."""
    for r in scanned:
        if r.opcode == Opcode.CHUNK:
            ref = ChunkRef(r.offset, r.end - r.offset, r.content.start_ns, r.content.end_ns)
            yield from _chunk_messages(r.content.records, channels, ref, path, damage)
        elif r.opcode == Opcode.CHANNEL:
            channels.setdefault(r.content.id, r.content)
        elif r.opcode == Opcode.MESSAGE:
            m = r.content
            ch = channels.get(m.channel_id)
            if ch is not None:
                yield ch.topic, m.data, m.log_time, m.publish_time, m.sequence


@contextmanager
def open_recording_file(path: str | Path) -> Iterator[tuple[Any, McapLayout]]:
    """The file mapped read-only and its :class:`~daq.recording.layout.McapLayout` (summary checked, else scanned).

    Raises
    ------
    McapFileError
        Missing, empty, not MCAP, truncated (no footer: the message names ``daq recover``).
    """
    p = check_mcap_file(path)
    with open(p, "rb") as f:
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            yield mm, read_layout(mm, p)
        finally:
            mm.close()


def iter_messages(path: str | Path, decode: Iterable[str] = ALL_KINDS, damage: list[Damage] | None = None,
                  layout: McapLayout | None = None, buf: Any = None, skip: Any = None
                  ) -> Iterator[tuple[wire.ParsedKey, Any, int]]:
    """Every intact message of one recording file, decoded with the wire schema: ``(key, message, log_time_ns)``.

    The one loop of the project over a file's messages: chunks are checked (CRC, sizes, decompression)
    and a damaged chunk or a damaged stretch of the file is skipped and appended to ``damage`` (the way
    ``daq recover`` skips it), so the caller reports it; a message that does not decode with its schema
    class is skipped and reported the same way. Topics that are not data keys of the wire schema are skipped.

    Parameters
    ----------
    path : path
        One MCAP file.
    decode : iterable of str
        Topic kinds (:data:`ALL_KINDS`) whose messages are decoded; the others are yielded with
        ``message`` None (their key and log time only).
    damage : list of Damage, optional
        Receives every damage found (the summary's included); when None, damage is skipped silently.
    layout, buf : optional
        An already open file (:func:`open_recording_file`), to avoid reading its layout twice.
    skip : callable(topic, why), optional
        Also told of each message that does not decode (the reader warns with it).

    Yields
    ------
    (daq.wire.ParsedKey, message or None, int)
    """
    found: list[Damage] = [] if damage is None else damage
    if layout is None or buf is None:
        with open_recording_file(path) as (mm, lay):
            found += lay.damage
            yield from iter_messages(path, decode, found, lay, mm, skip)
        return
    decode = frozenset(decode)
    # topic -> (key, FromString or None) once per topic; None: not a data key of this schema, skipped
    by_topic: dict[str, tuple[wire.ParsedKey, Any] | None] = {}
    str_path = str(path)
    for topic, data, log_ns, _pub_ns, _seq in _file_messages(buf, layout, found):
        if topic in by_topic:
            entry = by_topic[topic]
        else:
            entry = by_topic[topic] = _topic_entry(topic, decode)
        if entry is None:
            continue
        parsed, from_string = entry
        if from_string is None:
            yield parsed, None, log_ns
            continue
        try:
            message = from_string(data)
        except DecodeError as exc:
            found.append(Damage(str_path, 0, 0, f"a message on {topic} at t = {log_ns / 1e9:.3f} s does not decode "
                                f"as {parsed.message_class.DESCRIPTOR.name} ({exc}): skipped",
                                log_ns / 1e9, log_ns / 1e9))
            if skip is not None:
                skip(topic, f"does not decode as {parsed.message_class.DESCRIPTOR.name}: {exc}")
            continue
        yield parsed, message, log_ns


def _topic_entry(topic: str, decode: frozenset[str]) -> tuple[wire.ParsedKey, Any] | None:
    """How :func:`iter_messages` treats a topic: its parsed key and decoder, or None to skip it.

    Evaluated once per topic: a channel to skip by its topic prefix is one ``if topic.startswith(...): return
    None`` here.
    """
    try:
        parsed = wire.parse_key(topic)
    except wire.WireError:
        return None  # not a channel of this schema: ignored
    return parsed, (parsed.message_class.FromString if parsed.topic in decode else None)


def iter_raw_messages(paths: Iterable[str | Path], damage: list[Damage] | None = None
                      ) -> Iterator[tuple[str, bytes, int, int, int]]:
    """(topic, data, log_time_ns, publish_time_ns, sequence) of every intact message of the files, in file order.

    Damaged chunks are skipped (appended to ``damage`` when given), as in :func:`iter_messages`.
    """
    found: list[Damage] = [] if damage is None else damage
    for path in paths:
        with open_recording_file(path) as (mm, layout):
            found += layout.damage
            yield from _file_messages(mm, layout, found)
