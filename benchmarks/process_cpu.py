"""Where a campaign's CPU goes: run one command and sample its whole process tree, per role.

:func:`run_sampled` starts a command (a ``tunnel-sim campaign``, a fleet member) and reads every descendant's
CPU time (user + system, ``psutil``, i.e. ``/proc/PID/stat``) every ``interval_s`` until it ends; a process's
last reading is its CPU time (a process that ends between two readings loses at most ``interval_s`` of it, and
the parent's own accounting of its reaped children, ``children_user/system``, is printed beside the sum as the
check). Each process is put in a role from its command line: the tunnel node (``tunnel-sim run``), the recorder
(``daq record``), the analysis (``analysis ...``), the replay (``daq replay``), the campaign itself, other.

Used by ``benchmarks/bench_fleet.py``; also ``python -m benchmarks.process_cpu -- COMMAND...``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil

__all__ = ["ProcessCpu", "TreeCpu", "role_of", "run_sampled"]


def role_of(cmdline: list[str]) -> str:
    """The campaign role of a process from its command line (``node``, ``recorder``, ``analysis``, ...)."""
    words = " ".join(cmdline)
    if "tunnel_sim.fleet.guard" in words:
        return "guard"
    if "tunnel_sim.cli run" in words or " run --rig " in words:
        return "node"
    if "daq.cli record" in words:
        return "recorder"
    if "daq.cli replay" in words:
        return "replay"
    if "analysis.cli" in words:
        return "analysis"
    if "tunnel_sim.cli campaign" in words:
        return "campaign"
    return "other"


@dataclass
class ProcessCpu:
    """One process of the tree: its role, CPU seconds (user + system), and seconds alive (first to last look)."""

    pid: int
    role: str
    cmdline: list[str]
    cpu_s: float = 0.0
    first_s: float = 0.0
    last_s: float = 0.0
    threads: int = 1


@dataclass
class TreeCpu:
    """The sampled tree of one command."""

    wall_s: float
    exit_code: int
    processes: list[ProcessCpu] = field(default_factory=list)
    reaped_children_cpu_s: float = 0.0
    """The root's own accounting of its reaped descendants' CPU (user + system), s; the sum's check."""

    def by_role(self) -> dict[str, float]:
        """CPU seconds per role."""
        out: dict[str, float] = {}
        for p in self.processes:
            out[p.role] = out.get(p.role, 0.0) + p.cpu_s
        return out

    @property
    def cpu_s(self) -> float:
        return sum(p.cpu_s for p in self.processes)

    @property
    def cores(self) -> float:
        """Mean number of cores the command kept busy: CPU seconds / wall seconds."""
        return self.cpu_s / self.wall_s if self.wall_s > 0 else float("nan")


def run_sampled(cmd: list[str], interval_s: float = 0.05, cwd: Path | None = None,
                env: dict[str, str] | None = None) -> TreeCpu:
    """Run ``cmd`` to its end, sampling the CPU time of every process of its tree (see the module docstring)."""
    seen: dict[int, ProcessCpu] = {}
    handles: dict[int, psutil.Process] = {}
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd, env=env)
    root = psutil.Process(proc.pid)
    handles[proc.pid] = root

    def look() -> None:
        now = time.perf_counter() - t0
        try:
            for c in root.children(recursive=True):
                handles.setdefault(c.pid, c)
        except psutil.NoSuchProcess:
            pass
        for pid, h in list(handles.items()):
            try:
                with h.oneshot():
                    t = h.cpu_times()
                    rec = seen.get(pid)
                    if rec is None:
                        rec = seen[pid] = ProcessCpu(pid, "other", [], first_s=now)
                    if not rec.cmdline:
                        rec.cmdline = h.cmdline()
                        rec.role = role_of(rec.cmdline)
                    rec.cpu_s = max(rec.cpu_s, t.user + t.system)
                    rec.threads = max(rec.threads, h.num_threads())
                    rec.last_s = now
            except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
                handles.pop(pid, None)

    while proc.poll() is None:
        look()
        time.sleep(interval_s)
    wall = time.perf_counter() - t0
    return TreeCpu(wall_s=wall, exit_code=proc.returncode, processes=list(seen.values()),
                   reaped_children_cpu_s=_children_rusage())


_RUSAGE_BEFORE: list[float] = []


def _children_rusage() -> float:
    """CPU seconds of this process's reaped descendants since the previous call (resource.RUSAGE_CHILDREN)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    total = ru.ru_utime + ru.ru_stime
    before = _RUSAGE_BEFORE[-1] if _RUSAGE_BEFORE else 0.0
    _RUSAGE_BEFORE.append(total)
    return total - before


def print_tree(tree: TreeCpu, label: str, file=sys.stdout) -> None:
    """The per-role CPU seconds of one run, the cores it used, and the kernel's check."""
    roles = tree.by_role()
    parts = ", ".join(f"{r} {s:.1f} s" for r, s in sorted(roles.items(), key=lambda kv: -kv[1]))
    print(f"  {label}: wall {tree.wall_s:.1f} s, CPU {tree.cpu_s:.1f} s = {tree.cores:.2f} core(s) "
          f"[{parts}] (kernel's count of the reaped tree: {tree.reaped_children_cpu_s:.1f} s)", file=file)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if not argv:
        print("usage: python -m benchmarks.process_cpu -- COMMAND...", file=sys.stderr)
        return 2
    _children_rusage()
    tree = run_sampled(argv, env=dict(os.environ))
    print_tree(tree, " ".join(argv[:4]))
    for p in sorted(tree.processes, key=lambda p: -p.cpu_s):
        print(f"    {p.role:<9} pid {p.pid:<7} {p.cpu_s:6.2f} s CPU, alive {p.last_s - p.first_s:5.1f} s, "
              f"{p.threads} thread(s): {' '.join(p.cmdline[1:6])}")
    return tree.exit_code


if __name__ == "__main__":
    sys.exit(main())
