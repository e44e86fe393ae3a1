"""A member's process-group guard: ``python -m tunnel_sim.fleet.guard --parent PID [--private-dir DIR] [--nice N] -- COMMAND...``.

The member (``tunnel-sim campaign``, its tunnel node, its DAQ, its analysis processes) runs in a session of its
own, so that a signal to the fleet or its worker never reaches it half-way and so that it can be ended as one
process group. This guard is the group's leader: it starts COMMAND in its group and waits for it; when the
process that started it (the Dask worker, ``--parent``) is gone -- killed with SIGKILL, say, when nothing can
clean up after it -- or when the guard is sent SIGTERM, SIGINT or SIGHUP, it kills the whole group, itself
included. DIR (the member's private Zenoh socket folder) is the guard's: it creates it (mode 0700; a DIR that
exists already is refused, exit status 2) before COMMAND starts and removes it however it ends, so that a worker
killed at any moment leaves no folder behind (before the guard started there is none yet). Its exit status is
COMMAND's (or 128 + the signal that ended it). ``--nice N`` runs COMMAND N steps below the guard's priority
(the model's flutter search beside a member: work that should take only the cores the member leaves idle).

Kept to the standard library and quick to start: it is on every member's path.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

__all__ = ["main"]

_POLL_S = 0.25
"""How often the guard looks for its parent, s."""


_REMOVE: list[str] = []


def _remove_private() -> None:
    for folder in _REMOVE:
        shutil.rmtree(folder, ignore_errors=True)


def _kill_group() -> None:
    _remove_private()
    os.killpg(os.getpgrp(), signal.SIGKILL)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = "usage: python -m tunnel_sim.fleet.guard --parent PID [--private-dir DIR] [--nice N] -- COMMAND..."
    private_dir, nice = None, 0
    while len(argv) >= 4 and argv[2] in ("--private-dir", "--nice"):
        if argv[2] == "--private-dir":
            private_dir = argv[3]
        else:
            try:
                nice = int(argv[3])
            except ValueError:
                print(f"tunnel_sim.fleet.guard: --nice {argv[3]!r} is not an integer", file=sys.stderr)
                return 2
        del argv[2:4]
    if len(argv) < 4 or argv[0] != "--parent" or argv[2] != "--":
        print(usage, file=sys.stderr)
        return 2
    try:
        parent = int(argv[1])
    except ValueError:
        print(f"tunnel_sim.fleet.guard: --parent {argv[1]!r} is not a process id", file=sys.stderr)
        return 2
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, lambda *_: _kill_group())
    if private_dir is not None:
        try:
            os.mkdir(private_dir, 0o700)
        except OSError as exc:
            print(f"tunnel_sim.fleet.guard: --private-dir {private_dir!r}: {exc.strerror or exc}", file=sys.stderr)
            return 2
        _REMOVE.append(private_dir)
    try:
        if nice > 0:
            os.nice(nice)  # the guard's own priority too: it only waits
        child = subprocess.Popen(argv[3:])
    except OSError as exc:
        print(f"tunnel_sim.fleet.guard: cannot start {argv[3]!r}: {exc.strerror or exc}", file=sys.stderr)
        _remove_private()
        return 127
    while True:
        try:
            code = child.wait(timeout=_POLL_S)
            _remove_private()
            return code if code >= 0 else 128 - code
        except subprocess.TimeoutExpired:
            pass
        if os.getppid() != parent:  # the worker is gone: nobody will end this member but us
            print("tunnel_sim.fleet.guard: the worker that started this member is gone; ending the member",
                  file=sys.stderr, flush=True)
            _kill_group()
            time.sleep(1.0)


if __name__ == "__main__":
    sys.exit(main())
