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

__all__ = ["ProcessCpu", "TreeCpu", "TreeSampler", "print_tree", "role_of", "run_sampled"]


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
    if "tunnel_sim.cli flutter" in words:
        return "model flutter"
    if "tunnel_sim.cli fleet" in words:
        return "fleet client"
    if "multiprocessing" in words or "distributed" in words or "dask" in words:
        return "dask worker"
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
    settled: bool = False
    """Its command line has been read long enough after it started to be its own (not its parent's)."""
    runqueue_wait_s: float = 0.0
    """Time its threads were ready to run but waited for a core (``/proc/PID/task/*/schedstat``), s: the
    machine's other load (or the member's own processes) taking the cores."""

    @property
    def alive_s(self) -> float:
        return self.last_s - self.first_s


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
    def runqueue_wait_s(self) -> float:
        return sum(p.runqueue_wait_s for p in self.processes)

    @property
    def cores(self) -> float:
        """Mean number of cores the command kept busy: CPU seconds / wall seconds."""
        return self.cpu_s / self.wall_s if self.wall_s > 0 else float("nan")


class TreeSampler:
    """Sample the CPU time of every descendant of ``root_pid`` (and of the root itself when ``include_root``)
    from a thread of this process, every ``interval_s``, until :meth:`stop`.

    ``own_cpu_s`` (after :meth:`stop`) is the sampling thread's own CPU time, s: on a machine of two cores the
    measurement takes its share too, and it is printed beside the figures.
    """

    def __init__(self, root_pid: int, interval_s: float = 0.1, include_root: bool = True) -> None:
        import threading

        self.root = psutil.Process(root_pid)
        self.interval_s = float(interval_s)
        self.include_root = include_root
        self.seen: dict[int, ProcessCpu] = {}
        self._handles: dict[int, psutil.Process] = {root_pid: self.root} if include_root else {}
        self._t0 = time.perf_counter()
        self._stop = threading.Event()
        self.own_cpu_s = 0.0
        self._children0 = _children_cpu_s()
        self._thread = threading.Thread(target=self._run, name="tree-sampler", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        c0 = time.thread_time()
        while not self._stop.is_set():
            self.look()
            self._stop.wait(self.interval_s)
        self.own_cpu_s = time.thread_time() - c0

    def look(self) -> None:
        """One reading of every process of the tree."""
        now = time.perf_counter() - self._t0
        try:
            for c in self.root.children(recursive=True):
                self._handles.setdefault(c.pid, c)
        except psutil.NoSuchProcess:
            pass
        for pid, h in list(self._handles.items()):
            try:
                with h.oneshot():
                    t = h.cpu_times()
                    rec = self.seen.get(pid)
                    if rec is None:
                        rec = self.seen[pid] = ProcessCpu(pid, "other", [], first_s=now)
                    if not rec.settled:  # a child shows its parent's command line until its exec
                        rec.cmdline = h.cmdline()
                        rec.role = role_of(rec.cmdline)
                        rec.settled = now - rec.first_s > 1.0
                    rec.cpu_s = max(rec.cpu_s, t.user + t.system)
                    rec.threads = max(rec.threads, h.num_threads())
                    rec.runqueue_wait_s = max(rec.runqueue_wait_s, _runqueue_wait_s(pid))
                    rec.last_s = now
            except (psutil.NoSuchProcess, psutil.ZombieProcess, psutil.AccessDenied):
                self._handles.pop(pid, None)

    def stop(self, exit_code: int = 0) -> TreeCpu:
        """Stop sampling; the tree's figures (``wall_s`` from the sampler's start)."""
        self._stop.set()
        self._thread.join()
        return TreeCpu(wall_s=time.perf_counter() - self._t0, exit_code=exit_code, processes=list(self.seen.values()),
                       reaped_children_cpu_s=_children_cpu_s() - self._children0)


def run_sampled(cmd: list[str], interval_s: float = 0.05, cwd: Path | None = None,
                env: dict[str, str] | None = None) -> TreeCpu:
    """Run ``cmd`` to its end, sampling the CPU time of every process of its tree (see the module docstring)."""
    children0 = _children_cpu_s()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd, env=env)
    sampler = TreeSampler(proc.pid, interval_s)  # started after the child: it counts what that one reaps
    proc.wait()
    tree = sampler.stop(proc.returncode)
    tree.reaped_children_cpu_s = _children_cpu_s() - children0
    return tree


def _runqueue_wait_s(pid: int) -> float:
    """Summed run-queue wait of the process's live threads (second field of ``schedstat``, ns), s."""
    total = 0
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{task}/schedstat", encoding="ascii") as fh:
                    total += int(fh.read().split()[1])
            except (OSError, IndexError, ValueError):
                pass
    except OSError:
        pass
    return total * 1e-9


def _children_cpu_s() -> float:
    """CPU seconds of this process's reaped descendants so far (``resource.RUSAGE_CHILDREN``: a child's own
    reaped children count once it is reaped itself)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def print_tree(tree: TreeCpu, label: str, file=sys.stdout) -> None:
    """The per-role CPU seconds of one run, the cores it used, and the kernel's check."""
    roles = tree.by_role()
    parts = ", ".join(f"{r} {s:.1f} s" for r, s in sorted(roles.items(), key=lambda kv: -kv[1]))
    print(f"  {label}: wall {tree.wall_s:.1f} s, CPU {tree.cpu_s:.1f} s = {tree.cores:.2f} core(s) "
          f"[{parts}], waited {tree.runqueue_wait_s:.1f} s for a core (kernel's count of the reaped tree: "
          f"{tree.reaped_children_cpu_s:.1f} s CPU)", file=file)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if not argv:
        print("usage: python -m benchmarks.process_cpu -- COMMAND...", file=sys.stderr)
        return 2
    tree = run_sampled(argv, env=dict(os.environ))
    print_tree(tree, " ".join(argv[:4]))
    for p in sorted(tree.processes, key=lambda p: -p.cpu_s):
        print(f"    {p.role:<9} pid {p.pid:<7} {p.cpu_s:6.2f} s CPU, {p.runqueue_wait_s:5.2f} s waiting for a core, "
              f"alive {p.alive_s:5.1f} s (from {p.first_s:5.1f} s), "
              f"{p.threads} thread(s): {' '.join(p.cmdline[1:6])}")
    return tree.exit_code


if __name__ == "__main__":
    sys.exit(main())
