"""Where recordings go by default: ``recordings/`` and the names of the folders and files in it.

The repository's top-level ``recordings/`` folder is the lab's data shelf: ``tunnel-sim campaign`` and
``daq record`` write there unless given ``--out``. Names say when, which rig and which run, and are never
reused (an existing name gets a ``_2``, ``_3``... suffix), so nothing is overwritten:

- a campaign: ``recordings/<YYYY-MM-DD>_<rig>_campaign-seed<N>/`` (several rigs: ``<rig1>+<rig2>``); the
  rig's run id inside it is ``campaign-<rig>-seed<N>``;
- ``daq record``: ``recordings/<YYYY-MM-DD>_<rig>_<HHMMSS>.mcap`` (local wall-clock time of the start; the run
  id is not known until the node's RunInfo arrives, after the file is opened; ``daq info`` shows it).

The folder is relative to the current directory (a user runs the tools from the clone). User recordings
are git-ignored; ``recordings/samples/`` (the shipped sample) and ``recordings/README.md`` are not.

The functions here are pure except :func:`claim_directory` and :func:`free_file_path`, which look at (and
for the directory, create) the file system, so that the name chosen is the name used.
"""

from __future__ import annotations

import datetime as _dt
import re
from pathlib import Path
from typing import Iterable

__all__ = ["RECORDINGS_DIR", "safe_component", "recording_name", "campaign_name", "record_name",
           "claim_directory", "free_file_path"]

RECORDINGS_DIR = Path("recordings")
"""The default home of recordings, relative to the current directory."""

_UNSAFE = re.compile(r"[^A-Za-z0-9.+-]+")


def safe_component(text: str) -> str:
    """``text`` as one file-name component: runs of anything but letters, digits, ``.+-`` become ``-``.

    Underscores are replaced too: they separate the date, rig and label of a name.
    """
    cleaned = _UNSAFE.sub("-", text).strip("-.")
    return cleaned or "unnamed"


def recording_name(date: _dt.date, rig: str, label: str) -> str:
    """``<YYYY-MM-DD>_<rig>_<label>`` with each part made file-name safe."""
    return f"{date:%Y-%m-%d}_{safe_component(rig)}_{safe_component(label)}"


def campaign_name(rigs: Iterable[str], seed: int, date: _dt.date) -> str:
    """Folder name of a campaign: ``<date>_<rig1>+<rig2>_campaign-seed<seed>``."""
    return recording_name(date, "+".join(safe_component(r) for r in rigs), f"campaign-seed{seed}")


def record_name(rig: str | None, start: _dt.datetime) -> str:
    """File name (no suffix) of a ``daq record`` started at ``start``: ``<date>_<rig or all>_<HHMMSS>``."""
    return recording_name(start.date(), rig if rig else "all", f"{start:%H%M%S}")


def _candidates(name: str) -> Iterable[str]:
    yield name
    n = 2
    while True:
        yield f"{name}_{n}"
        n += 1


def claim_directory(parent: Path, name: str) -> Path:
    """Create and return ``parent/name`` (or ``parent/name_2``, ``_3``... if taken): never an existing one.

    ``mkdir`` without ``exist_ok`` makes the claim atomic: two campaigns started in the same second
    get two folders.
    """
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    for candidate in _candidates(name):
        path = parent / candidate
        try:
            path.mkdir()
        except FileExistsError:
            continue
        return path
    raise AssertionError("unreachable")  # pragma: no cover


def free_file_path(parent: Path, name: str, suffix: str = ".mcap") -> Path:
    """``parent/<name><suffix>`` or the first ``parent/<name>_<n><suffix>`` for which no file exists.

    A name is taken if the file or any of its numbered segments (``<name>.001<suffix>``...) exists. The
    recorder opens the file exclusively, so a race with another recorder fails loudly instead of
    overwriting.
    """
    parent = Path(parent)
    for candidate in _candidates(name):
        path = parent / f"{candidate}{suffix}"
        if not path.exists() and not any(parent.glob(f"{_glob_escape(candidate)}.[0-9][0-9][0-9]{suffix}")):
            return path
    raise AssertionError("unreachable")  # pragma: no cover


def _glob_escape(text: str) -> str:
    """``text`` with the glob metacharacters ``*?[`` escaped."""
    return re.sub(r"([*?\[])", r"[\1]", text)
