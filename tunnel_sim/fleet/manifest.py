"""A completed member's manifest: the sha256 of each of its files, written last, so that ``--resume`` trusts a
member folder only when it is exactly what the member left (a file edited, added or removed by hand: re-run).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from daq.wire import strict_json

__all__ = ["MANIFEST", "write_manifest", "verify_manifest", "write_json_atomic", "sha256_of"]

MANIFEST = "manifest.json"


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_json_atomic(path: Path, doc: Any) -> None:
    """Write ``doc`` as strict JSON to ``path`` through a temporary file and a rename (never half a file)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", encoding="utf-8") as fh:
        fh.write(strict_json.dumps(doc, indent=1))
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*") if p.is_file() and not p.is_symlink() and p.name != MANIFEST)


def write_manifest(folder: Path, identity: dict[str, Any]) -> Path:
    """Hash every file under ``folder`` into ``folder/manifest.json`` with the member's ``identity``."""
    files = {p.relative_to(folder).as_posix(): sha256_of(p) for p in _files(folder)}
    path = folder / MANIFEST
    write_json_atomic(path, {"identity": identity, "files": files})
    return path


def verify_manifest(folder: Path, identity: dict[str, Any]) -> str | None:
    """None if ``folder`` is a completed member of this ``identity``, untouched; else why not (one line)."""
    path = folder / MANIFEST
    try:
        doc = strict_json.load_file(path, "member manifest")
    except FileNotFoundError:
        return "no manifest (never completed)"
    except (OSError, ValueError) as exc:
        return f"unreadable manifest: {exc}"
    if not isinstance(doc, dict) or not isinstance(doc.get("files"), dict):
        return "malformed manifest"
    if doc.get("identity") != json.loads(strict_json.dumps(identity)):
        return "the manifest is of another member (seed, overrides, configuration or plan differ)"
    listed = doc["files"]
    present = {p.relative_to(folder).as_posix(): p for p in _files(folder)}
    for name in sorted(set(listed) | set(present)):
        if name not in present:
            return f"{name} is missing"
        if name not in listed:
            return f"{name} is not in the manifest (added after completion)"
        if sha256_of(present[name]) != listed[name]:
            return f"{name} changed since completion (sha256 differs)"
    return None
