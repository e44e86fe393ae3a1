"""The files of one recording: ``out`` itself, then its numbered segments ``<stem>.001<suffix>``, ...

Written by :mod:`daq.recorder.recorder` (rotation), found by the reader, info and replay.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["segment_path", "existing_segments"]

_SEGMENT_RE_TEMPLATE = r"^{stem}\.(\d{{3,}}){suffix}$"


def segment_path(out: Path, index: int) -> Path:
    """Path of segment ``index`` of a recording: ``out`` itself for 0, ``<stem>.<index:03d><suffix>`` after."""
    out = Path(out)
    if index == 0:
        return out
    return out.with_name(f"{out.stem}.{index:03d}{out.suffix}")


def existing_segments(out: Path) -> list[Path]:
    """The files of a recording that exist: ``out`` then its numbered segments, in order."""
    out = Path(out)
    pattern = re.compile(_SEGMENT_RE_TEMPLATE.format(stem=re.escape(out.stem), suffix=re.escape(out.suffix)))
    found = []
    if out.parent.is_dir():
        for p in out.parent.iterdir():
            m = pattern.match(p.name)
            if m:
                found.append((int(m.group(1)), p))
    return ([out] if out.exists() else []) + [p for _, p in sorted(found)]
