"""A recording file as a whole: is it MCAP at all, is it complete, and what is damaged in it.

- :func:`check_mcap_file`: is this a (complete) MCAP file at all (one-line errors naming the fix);
- the errors a user sees (:class:`McapFileError`, :class:`TruncatedMcapError`, :class:`DamagedMcapError`);
- :class:`Damage`: what was skipped, reported by the reader, ``daq info`` and ``daq recover`` alike.

The file's structure is read step by step elsewhere: one record taken apart and checked
(:mod:`daq.recording.records`), the linear scan that resynchronises after damage (:mod:`daq.recording.scan`), and the
layout (header, schemas, channels, chunks, metadata) from the summary or the scan (:mod:`daq.recording.layout`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["MCAP_MAGIC", "McapFileError", "TruncatedMcapError", "DamagedMcapError", "Damage", "check_mcap_file"]

MCAP_MAGIC = b"\x89MCAP0\r\n"
"""The 8 bytes that open and close every MCAP file."""


class McapFileError(ValueError):
    """A file that is not a readable MCAP recording; the message says why and what to do."""


class TruncatedMcapError(McapFileError):
    """An MCAP file without its footer (the recorder was killed): ``daq recover`` rebuilds it."""


def check_mcap_file(path: str | Path, need_footer: bool = True) -> Path:
    """Check that ``path`` is an MCAP file (and, if ``need_footer``, a complete one).

    Raises
    ------
    McapFileError
        Missing, empty, a directory, or not starting with the MCAP magic (garbage).
    TruncatedMcapError
        Starts like MCAP but lacks the closing magic/footer (``need_footer`` only).
    """
    p = Path(path)
    if not p.exists():
        raise McapFileError(f"{str(p)!r} does not exist")
    if p.is_dir():
        raise McapFileError(f"{str(p)!r} is a directory, not an MCAP file")
    size = p.stat().st_size
    if size == 0:
        raise McapFileError(f"{str(p)!r} is empty (0 bytes): not an MCAP file")
    with open(p, "rb") as f:
        head = f.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise McapFileError(f"{str(p)!r} is not an MCAP file (it does not start with the MCAP magic bytes)")
        if need_footer:
            if size < 2 * len(MCAP_MAGIC) + 9:
                raise TruncatedMcapError(f"{str(p)!r} is a truncated MCAP file ({size} bytes, no footer); "
                                         f"rebuild it with: daq recover {p} OUT.mcap")
            f.seek(size - len(MCAP_MAGIC), os.SEEK_SET)
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise TruncatedMcapError(f"{str(p)!r} is a truncated MCAP file (no footer: the recorder was "
                                         f"probably killed); rebuild it with: daq recover {p} OUT.mcap")
    return p


# --------------------------------------------------------------------------------------------------
# Damage: what the reader, ``daq info`` and ``daq recover`` report when part of a file is unreadable
# --------------------------------------------------------------------------------------------------

class DamagedMcapError(McapFileError):
    """A recording whose structure is damaged so that nothing (or not enough) of it can be read."""


@dataclass(frozen=True)
class Damage:
    """One damaged stretch of a recording file, skipped by the reader (and by ``daq recover``).

    Attributes
    ----------
    path : str
        The file.
    offset, length : int
        Byte range of the damaged record(s) in the file.
    what : str
        What is damaged and how (``chunk CRC mismatch``, ``zstd data does not decompress``...).
    start_s, end_s : float or None
        Log (= simulation) time span of the messages lost with it, s, when the file says (the chunk index,
        or the intact chunks on either side); None when unknown.
    """

    path: str
    offset: int
    length: int
    what: str
    start_s: float | None = None
    end_s: float | None = None

    def message(self) -> str:
        """One line for a user: file, bytes, what is wrong, which time span is lost."""
        span = "" if self.start_s is None or self.end_s is None else (
            f"; messages of t = {self.start_s:.3f} .. {self.end_s:.3f} s lost")
        return f"{self.path!r}: {self.what} (bytes {self.offset}..{self.offset + self.length}){span}"

    def as_dict(self) -> dict[str, object]:
        return {"file": self.path, "offset": self.offset, "length": self.length, "what": self.what,
                "start_s": self.start_s, "end_s": self.end_s}
