"""Processes of this machine that belong to a test's run, found by a path on their command line."""

from __future__ import annotations

from pathlib import Path

import psutil


def processes_naming(where: Path | str) -> list[psutil.Process]:
    """Every process whose command line names ``where`` (a fleet's members, their nodes and DAQs)."""
    found = []
    for p in psutil.process_iter(["cmdline"]):
        try:
            if any(str(where) in part for part in (p.info["cmdline"] or [])):
                found.append(p)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return found
