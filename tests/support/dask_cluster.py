"""An external Dask cluster for the fleet tests: ``dask scheduler`` and ``dask worker`` processes on loopback,
each in a session of its own, and the processes a fleet left on this machine.

:func:`start_external_cluster` returns once the scheduler sees every worker; :func:`stop_all` ends them (SIGTERM,
then SIGKILL) whatever state they are in. :func:`fleet_processes` finds every process whose command line names a
fleet's folder (its members' guards, campaigns, tunnel nodes, recorders and analyses).
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import psutil

from support.waiting import wait_until

__all__ = ["free_port", "fleet_processes", "guards", "start_external_cluster", "stop_all"]


def free_port() -> int:
    """A loopback TCP port free now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fleet_processes(where: Path) -> list[psutil.Process]:
    """Every process of this machine whose command line names ``where`` (members, their nodes and DAQs)."""
    found = []
    for p in psutil.process_iter(["cmdline"]):
        try:
            if any(str(where) in part for part in (p.info["cmdline"] or [])):
                found.append(p)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return found


def process_alive(p: psutil.Process) -> bool:
    """``p`` still runs (not a zombie). ``is_running()`` compares the start time: with pids wrapping at 32768
    under a full test run, a pid that was the member's may already belong to a new, unrelated process."""
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def guards(out: Path) -> list[psutil.Process]:
    """The process-group guards of the members of the fleet in ``out`` (one per running member)."""
    found = []
    for p in fleet_processes(out):
        try:
            if "tunnel_sim.fleet.guard" in " ".join(p.cmdline()):
                found.append(p)
        except psutil.NoSuchProcess:
            pass
    return found


def start_external_cluster(tmp_path: Path, n_workers: int) -> tuple[str, list[subprocess.Popen]]:
    """``dask scheduler`` and ``n_workers`` ``dask worker --nthreads 1`` on loopback; ``(address, processes)``."""
    port = free_port()
    env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1")
    bindir = Path(sys.executable).parent
    dask = str(bindir / "dask") if (bindir / "dask").exists() else shutil.which("dask")
    assert dask, "the dask command is not installed"
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=(logs / "scheduler.log").open("w"), env=env,
                              start_new_session=True)]
    address = f"tcp://127.0.0.1:{port}"
    try:
        for i in range(n_workers):
            procs.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}"],
                                          stdout=subprocess.DEVNULL, stderr=(logs / f"worker{i}.log").open("w"),
                                          env=env, start_new_session=True))
        from distributed import Client

        def ready() -> bool:
            try:
                with Client(address, timeout=2) as c:
                    return len(c.scheduler_info()["workers"]) == n_workers
            except OSError:
                return False

        wait_until(ready, timeout_s=60, interval_s=0.5, describe="the external scheduler and its workers")
    except BaseException:
        stop_all(procs)
        raise
    return address, procs


def stop_all(procs: list[subprocess.Popen]) -> None:
    """End each process's whole group: SIGTERM, then SIGKILL after 20 s."""
    for p in reversed(procs):
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    for p in reversed(procs):
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
