"""The recorder's files: its options, one MCAP segment open for writing (locked against a second recorder), and
what the segments hold when the recording ends.

A segment is opened with an exclusive ``flock`` for as long as it stays open and truncated only once the lock
is held, so a second ``daq record`` on the same file fails without harming the first one's.
"""

from __future__ import annotations

import fcntl
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from google.protobuf.message import Message
from mcap.writer import CompressionType, Writer

from daq import wire

from daq.wire import strict_json
from daq.recording.sequence import Gap

__all__ = [
    "LIBRARY",
    "RecorderError",
    "RecorderOptions",
    "SegmentSummary",
    "RecordingSummary",
    "OpenSegment",
    "refuse_if_locked",
]

LIBRARY = f"vwt-daq (wire schema v{wire.SCHEMA_VERSION})"


class RecorderError(RuntimeError):
    """The recorder cannot start or continue (output exists, disk error...)."""


@dataclass(frozen=True)
class RecorderOptions:
    """Settings of one recording.

    Attributes
    ----------
    out : Path
        Output MCAP file (the first segment).
    rig : str or None
        Rig to record (``vwt/<rig>/...``); None records every rig.
    force : bool
        Overwrite existing output files.
    duration_s : float or None
        Stop after this many wall-clock seconds (None: until stopped or the run ends).
    flush_interval_s : float
        Longest time a received message stays in memory before its chunk is written, s.
    chunk_size_bytes : int
        Uncompressed chunk size past which a chunk is written even before the flush interval.
    rotate_size_bytes : int or None
        Start a new segment when the current file exceeds this size, bytes.
    rotate_duration_s : float or None
        Start a new segment when the current one is this old (wall clock), s.
    queue_capacity : int
        Bound of the queue between the Zenoh callbacks and the writer thread, messages.
    stop_on_run_end : bool
        End the recording when every run seen has published its ``run_end`` event.
    compression : str
        ``"zstd"`` (default), ``"lz4"`` or ``"none"``.
    node_timeout_s : float
        After the node of a run has gone (liveliness token dropped, session disconnected) without its
        ``run_end``, the run counts as ended after this many wall-clock seconds (a crash), s.
    pending_timeout_s : float
        Data of a rig that no node has bound yet (no RunInfo published or served) is held this long, wall s,
        while the run queryable is asked; then it is recorded as foreign.
    quarantine_max_bytes : int
        Bound on the bytes of foreign and rejected payloads recorded over the whole recording (past it they are
        only counted); each payload is kept up to 64 KiB.
    """

    out: Path
    rig: str | None = "default"
    force: bool = False
    duration_s: float | None = None
    flush_interval_s: float = 0.5
    chunk_size_bytes: int = 1024 * 1024
    rotate_size_bytes: int | None = None
    rotate_duration_s: float | None = None
    queue_capacity: int = 10000
    stop_on_run_end: bool = True
    compression: str = "zstd"
    node_timeout_s: float = 10.0
    pending_timeout_s: float = 5.0
    quarantine_max_bytes: int = 64 * 1024 * 1024

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if self.rig is not None:
            wire.validate_name(self.rig)
        for name in ("duration_s", "rotate_duration_s", "rotate_size_bytes"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ValueError(f"{name} must be positive, got {value!r}")
        if not 0 < self.flush_interval_s <= 60:
            raise ValueError(f"flush_interval_s must be in (0, 60] s, got {self.flush_interval_s!r}")
        if self.chunk_size_bytes < 1024:
            raise ValueError(f"chunk_size_bytes must be at least 1024, got {self.chunk_size_bytes!r}")
        if self.queue_capacity < 1:
            raise ValueError(f"queue_capacity must be at least 1, got {self.queue_capacity!r}")
        for name in ("node_timeout_s", "pending_timeout_s"):
            value = getattr(self, name)
            if not 0 < value <= 3600:
                raise ValueError(f"{name} must be in (0, 3600] s, got {value!r}")
        if self.quarantine_max_bytes < 0:
            raise ValueError(f"quarantine_max_bytes must be >= 0, got {self.quarantine_max_bytes!r}")
        if self.compression not in ("zstd", "lz4", "none"):
            raise ValueError(f"compression must be 'zstd', 'lz4' or 'none', got {self.compression!r}")


@dataclass
class SegmentSummary:
    """What one file holds."""

    path: Path
    messages: dict[str, int] = field(default_factory=dict)
    runs: list[str] = field(default_factory=list)
    end_reason: str = ""
    bytes: int = 0


@dataclass
class RecordingSummary:
    """The outcome of a recording, over all its segments."""

    segments: list[SegmentSummary]
    messages: dict[str, int]
    gaps: list[Gap]
    first_sequence: dict[str, dict[str, int]]
    out_of_order: int
    rejected: dict[str, int]
    late_previous_run: int
    queue_high_watermark: int
    end_reason: str
    foreign: dict[str, int] = field(default_factory=dict)

    @property
    def paths(self) -> list[Path]:
        return [s.path for s in self.segments]

    def as_dict(self) -> dict[str, Any]:
        return {
            "files": [str(p) for p in self.paths],
            "messages": self.messages,
            "gaps": [g.as_dict() for g in self.gaps],
            "first_sequence": self.first_sequence,
            "out_of_order": self.out_of_order,
            "rejected": self.rejected,
            "foreign": self.foreign,
            "late_previous_run": self.late_previous_run,
            "queue_high_watermark": self.queue_high_watermark,
            "end_reason": self.end_reason,
        }


def _lock_or_refuse(fd: int, path: Path) -> None:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RecorderError(f"{str(path)!r} is being written by another recorder (the file is locked); "
                            f"not touching it") from None


def _open_locked(path: Path, force: bool) -> Any:
    """Open ``path`` for writing, locked (``flock``, exclusive) for as long as it stays open; truncated only
    once the lock is held, so a second recorder on the same file fails without harming the first one's."""
    flags = os.O_WRONLY | os.O_CREAT | (0 if force else os.O_EXCL)
    try:
        fd = os.open(path, flags, 0o666)
    except FileExistsError as exc:
        raise RecorderError(f"refusing to overwrite {str(path)!r} (use --force)") from exc
    except OSError as exc:
        raise RecorderError(f"cannot create {str(path)!r}: {exc.strerror}") from exc
    _lock_or_refuse(fd, path)
    os.ftruncate(fd, 0)
    return os.fdopen(fd, "wb")


def refuse_if_locked(path: Path) -> None:
    """RecorderError if another recorder holds ``path`` open for writing (checked before opening a session)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    _lock_or_refuse(fd, path)
    os.close(fd)


class OpenSegment:
    """One open MCAP file."""

    def __init__(self, path: Path, index: int, options: RecorderOptions) -> None:
        self.path = path
        self.index = index
        self.file = _open_locked(path, options.force)
        compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                       "none": CompressionType.NONE}[options.compression]
        self.writer = Writer(self.file, chunk_size=options.chunk_size_bytes, compression=compression)
        self.writer.start(profile="", library=LIBRARY)
        self.schema_ids: dict[str, int] = {}
        self.channel_ids: dict[str, int] = {}
        self.summary = SegmentSummary(path=path)
        self.opened_monotonic = time.monotonic()
        self.unflushed = 0
        self.run_infos_written: set[tuple[str, str]] = set()

    def channel(self, key: str, cls: type[Message], encoding: str) -> int:
        cid = self.channel_ids.get(key)
        if cid is None:
            name = cls.DESCRIPTOR.full_name
            sid = self.schema_ids.get(name)
            if sid is None:
                sid = self.writer.register_schema(name=name, encoding="protobuf", data=wire.FILE_DESCRIPTOR_SET)
                self.schema_ids[name] = sid
            parsed = wire.parse_key(key)
            meta = {"zenoh_key_expr": key, "zenoh_encoding": encoding, "rig": parsed.rig, "kind": parsed.topic}
            if parsed.name is not None:
                meta["sensor"] = parsed.name
            cid = self.writer.register_channel(topic=key, message_encoding="protobuf", schema_id=sid, metadata=meta)
            self.channel_ids[key] = cid
        return cid

    def quarantine_channel(self, key: str, rig: str, kind: str) -> int:
        """The channel of ``vwt/<rig>/foreign`` or ``vwt/<rig>/rejected`` (Quarantined messages)."""
        cid = self.channel_ids.get(key)
        if cid is None:
            name = wire.Quarantined.DESCRIPTOR.full_name
            sid = self.schema_ids.get(name)
            if sid is None:
                sid = self.writer.register_schema(name=name, encoding="protobuf", data=wire.FILE_DESCRIPTOR_SET)
                self.schema_ids[name] = sid
            meta = {"zenoh_key_expr": key, "rig": rig, "kind": kind}
            cid = self.writer.register_channel(topic=key, message_encoding="protobuf", schema_id=sid, metadata=meta)
            self.channel_ids[key] = cid
        return cid

    def write(self, cid: int, key: str, log_time_ns: int, publish_time_ns: int, sequence: int, data: bytes) -> None:
        self.writer.add_message(channel_id=cid, log_time=log_time_ns, data=data, publish_time=publish_time_ns,
                                sequence=sequence & 0xFFFFFFFF)
        self.summary.messages[key] = self.summary.messages.get(key, 0) + 1
        self.unflushed += 1

    def metadata(self, name: str, data: dict[str, Any]) -> None:
        self.writer.add_metadata(name, {k: v if isinstance(v, str) else strict_json.dumps(v) for k, v in data.items()})

    def flush(self) -> None:
        self.writer.flush()
        self.unflushed = 0

    def size_bytes(self) -> int:
        return self.file.tell()

    def close(self, reason: str) -> SegmentSummary:
        self.writer.finish()
        self.file.flush()
        os.fsync(self.file.fileno())
        self.summary.bytes = self.file.tell()
        self.file.close()
        self.summary.end_reason = reason
        return self.summary
