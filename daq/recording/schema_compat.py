"""Which wire-schema version a recording was written with, and whether this reader reads it.

The rule (``docs/RECORDING_FORMAT.md``): ``SCHEMA_VERSION`` changes only for an incompatible change of the
wire schema, which also moves the messages to a new protobuf package (``vwt.wire.v<N>``). Compatible changes
(a new optional field, a new topic) keep the version: an older reader skips what it does not know. So:

- a file of a version in :data:`SUPPORTED_SCHEMA_VERSIONS` is read in full (older versions keep a decoder);
- a file of a newer version is refused by :func:`check_supported` with a one-line message naming both
  versions (reading it with this schema would silently misread renumbered or re-meant fields);
- a file that says nothing (no ``recording`` metadata and no ``vwt.wire.v<N>`` schema: another recorder,
  or a hand-made file) is read as the current version, and :func:`schema_support` says ``"unknown"``.

The version is taken from the ``recording`` metadata record the recorder writes (``schema_version``), and
otherwise from the package of the MCAP schema names (``vwt.wire.v1.SensorBlock``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daq import wire
from daq.recording.mcapfile import McapFileError

__all__ = ["SUPPORTED_SCHEMA_VERSIONS", "UnsupportedSchemaError", "SchemaSupport", "schema_support", "check_file",
           "check_supported"]

SUPPORTED_SCHEMA_VERSIONS: frozenset[int] = frozenset({1})
"""Wire-schema versions this reader decodes completely (the current one and every older one kept)."""

_PACKAGE_RE = re.compile(r"^vwt\.wire\.v(\d+)\.")


class UnsupportedSchemaError(McapFileError):
    """A recording written with a wire schema this reader does not know (newer than it)."""


@dataclass(frozen=True)
class SchemaSupport:
    """What a recording says about its format, and what this reader makes of it.

    Attributes
    ----------
    schema_version : int or None
        The file's wire-schema version (None: the file does not say).
    source : str
        Where it came from: ``"metadata"`` (the recorder's ``recording`` record), ``"schema"`` (the
        package of the MCAP schema names) or ``"none"``.
    recorder : str or None
        The writer's identity: the ``recorder`` metadata, else the MCAP header's ``library``.
    status : str
        ``"full"`` (read completely), ``"unknown"`` (no version: read as the current one),
        ``"newer"`` (refused: written by a newer version).
    """

    schema_version: int | None
    source: str
    recorder: str | None
    status: str

    @property
    def fully_supported(self) -> bool:
        return self.status == "full"

    def as_dict(self) -> dict[str, Any]:
        return {"schema_version": self.schema_version, "schema_version_source": self.source,
                "recorder": self.recorder, "reader_schema_versions": sorted(SUPPORTED_SCHEMA_VERSIONS),
                "support": self.status, "fully_supported": self.fully_supported}


def schema_support(reader: Any) -> SchemaSupport:
    """The format of an open recording (``mcap.reader.make_reader(f)``); reads header, summary, metadata."""
    header = reader.get_header()
    recorder = header.library or None
    version: int | None = None
    source = "none"
    for record in reader.iter_metadata():
        if record.name != "recording":
            continue
        recorder = record.metadata.get("recorder") or recorder
        text = record.metadata.get("schema_version")
        if text is not None and version is None:
            try:
                version, source = int(text), "metadata"
            except ValueError:
                raise McapFileError(f"the recording metadata's schema_version {text!r} is not an integer") from None
    if version is None:
        summary = reader.get_summary()
        found = set()
        for schema in (summary.schemas.values() if summary is not None else ()):
            m = _PACKAGE_RE.match(schema.name)
            if m:
                found.add(int(m.group(1)))
        if found:
            version, source = max(found), "schema"
    if version is None:
        status = "unknown"
    elif version in SUPPORTED_SCHEMA_VERSIONS:
        status = "full"
    elif version > wire.SCHEMA_VERSION:
        status = "newer"
    else:  # an old version whose decoder was dropped: a broken promise, refused like a newer one
        status = "unsupported"
    return SchemaSupport(version, source, recorder, status)


def check_supported(support: SchemaSupport, path: str | Path) -> None:
    """Raise :class:`UnsupportedSchemaError` (one line) unless this reader reads the file.

    A file without a version is accepted (read as the current version).
    """
    if support.status in ("full", "unknown"):
        return
    have = ", ".join(f"v{v}" for v in sorted(SUPPORTED_SCHEMA_VERSIONS))
    what = "a newer" if support.status == "newer" else "an unsupported"
    raise UnsupportedSchemaError(
        f"{str(path)!r} was written with {what} wire schema v{support.schema_version} "
        f"(by {support.recorder or 'an unknown recorder'}); this reader (wire schema {have}) cannot decode it: "
        f"upgrade the vwt package to read it")


def check_file(path: str | Path) -> SchemaSupport:
    """Open ``path`` (a complete MCAP file), :func:`check_supported` it and return its :class:`SchemaSupport`."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        support = schema_support(make_reader(f))
    check_supported(support, path)
    return support
