"""The campaign's processes: one tunnel node per rig and one DAQ node, started, followed and stopped.

An orchestration shell (processes, log files, Zenoh): the nodes are ``tunnel-sim run --fast --script`` on a
free loopback port (or the endpoints given) and ``daq record`` connected to them; the run is followed on the
tunnel-state channel (progress bar in simulation time); a node that exits with an error is reported with
the tail of its log; Ctrl-C ends the run cleanly (``end_run`` to the nodes, the recorder finalises its file).
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Sequence

from tunnel_sim.campaign.options import CampaignError, CampaignOptions

__all__ = [
    "free_tcp_endpoint",
    "run_id_of",
    "python_module_command",
    "run_checked",
    "Processes",
    "check_processes",
    "follow_run",
    "stop_processes",
]


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A ``tcp/host:port`` endpoint on a port that is free now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


def run_id_of(rig: str, seed: int) -> str:
    """The campaign's run id of a rig (fixed, so that a campaign is reproducible byte for byte)."""
    return f"campaign-{rig}-seed{seed}"


def python_module_command(module: str) -> list[str]:
    return [sys.executable, "-m", module]


def _tail(path: Path, n: int = 15) -> str:
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return "(no log)"
    return "\n".join("    " + line for line in lines[-n:])


class _Progress:
    """Follows the rigs' tunnel-state channel over Zenoh (simulation time, angle, speed) for the progress bar."""

    def __init__(self, endpoints: Sequence[str], rigs: Sequence[str]) -> None:
        from daq import wire
        from daq.wire.session import open_session, zenoh_config

        self._wire = wire
        self.latest: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.session = open_session(zenoh_config(connect=list(endpoints)))
        self._subs = [self.session.declare_subscriber(wire.state_key(r), self._on_state) for r in rigs]
        self.rigs = list(rigs)

    def _on_state(self, sample) -> None:
        try:
            msg = self._wire.decode(self._wire.TunnelState, bytes(sample.payload))
        except Exception:
            return
        with self._lock:
            self.latest[msg.rig] = msg

    def sim_time_s(self) -> float:
        with self._lock:
            times = [m.t_s for m in self.latest.values()]
        return min(times) if times and len(times) == len(self.rigs) else (min(times) if times else 0.0)

    def describe(self) -> str:
        with self._lock:
            m = next(iter(self.latest.values()), None)
        if m is None:
            return "waiting for the node"
        state = self._wire.RunState.name(m.run_state)
        return f"alpha {m.alpha_deg:g} deg, {m.speed_mps:5.1f} m/s, {state}"

    def end_runs(self, timeout_s: float = 5.0) -> None:
        """Ask every node to end its run (Ctrl-C)."""
        for rig in self.rigs:
            try:
                replies = self.session.get(self._wire.cmd_key(rig), payload=self._wire.encode_command("end_run"),
                                           timeout=timeout_s)
                for _ in replies:
                    pass
            except Exception:
                pass

    def close(self) -> None:
        try:
            self.session.close()
        except Exception:
            pass


def run_checked(cmd: list[str], log: Path, what: str, timeout_s: float = 1800.0,
                stdin_line: Callable[[], str] | None = None,
                started: Callable[[subprocess.Popen], None] | None = None) -> int:
    """Run an analysis (or replay) process to its end, its standard error in ``log``; its exit status.

    ``stdin_line()``, when given, is called once the process has started (it may block until the line is
    ready) and its result written to the process's standard input as one line (``analysis report
    --theory-on-stdin``). ``started(proc)`` is called with the process (so that the caller can kill it).

    Raises
    ------
    CampaignError
        A non-zero exit status: the last lines of the log.
    """
    with log.open("w", encoding="utf-8") as fh:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=fh, text=True,
                                stdin=subprocess.PIPE if stdin_line is not None else subprocess.DEVNULL)
        try:
            if started is not None:
                started(proc)
            if stdin_line is not None and proc.stdin is not None:
                line = stdin_line()
                try:
                    proc.stdin.write(line.replace("\n", " ") + "\n")
                    proc.stdin.close()
                except (BrokenPipeError, OSError):  # it ended before it needed the line: its status says why
                    pass
            code = proc.wait(timeout=timeout_s)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
    if code != 0:
        last = [line.strip() for line in _tail(log, 5).splitlines() if line.strip()]
        reason = f": {last[-1]}" if last and last[-1] != "(no log)" else ""
        raise CampaignError(f"{what} failed (exit {code}){reason}\n{log}:\n{_tail(log)}")
    return code


class Processes:
    """The campaign's processes: one tunnel node per rig and one DAQ node, with their log files."""

    def __init__(self, opts: CampaignOptions, out: Path, recording: Path) -> None:
        self.opts = opts
        self.out = out
        self.recording = recording
        self.endpoints = {rig: (list(opts.node_listen) if opts.node_listen else [free_tcp_endpoint()])
                          for rig in opts.rigs}
        self.nodes: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.daq: subprocess.Popen | None = None
        self.daq_log = out / "daq.log"
        self._handles: list[Any] = []

    def all_endpoints(self) -> list[str]:
        return [e for eps in self.endpoints.values() for e in eps]

    def _node_command(self, i: int, rig: str, script_path: Path) -> list[str]:
        opts = self.opts
        cmd = python_module_command("tunnel_sim.cli") + ["run", "--rig", rig, "--script", str(script_path),
                                       "--seed", str(opts.seed + i), "--model", opts.model, "--wait-subscriber", "60",
                                       "--run-id", run_id_of(rig, opts.seed + i)]
        if opts.fast:
            cmd.append("--fast")
        if opts.lockstep:
            cmd.append("--lockstep")
        if opts.config:
            cmd += ["--config", str(opts.config)]
        for ep in self.endpoints[rig]:
            cmd += ["--listen", ep]
        return cmd

    def _daq_command(self) -> list[str]:
        rigs = self.opts.rigs
        cmd = python_module_command("daq.cli") + ["record", "--out", str(self.recording), "--force"]
        cmd += ["--all-rigs", "--keep-going"] if len(rigs) > 1 else ["--rig", rigs[0]]
        for ep in self.all_endpoints():
            cmd += ["--connect", ep]
        return cmd

    def start(self, script_path: Path, log: Callable[[str], None]) -> None:
        """Start the nodes (each waits for a subscriber), then the DAQ node connected to all of them."""
        for i, rig in enumerate(self.opts.rigs):
            self.logs[rig] = self.out / f"node-{rig}.log"
            fh = self.logs[rig].open("w", encoding="utf-8")
            self._handles.append(fh)
            self.nodes[rig] = subprocess.Popen(self._node_command(i, rig, script_path), stdout=fh,
                                               stderr=subprocess.STDOUT)
        log(f"campaign: {len(self.nodes)} tunnel node(s) on {', '.join(self.all_endpoints())}")
        fh = self.daq_log.open("w", encoding="utf-8")
        self._handles.append(fh)
        self.daq = subprocess.Popen(self._daq_command(), stdout=fh, stderr=subprocess.STDOUT)
        log(f"campaign: DAQ recording to {self.recording}")

    def close(self) -> None:
        """Kill whatever still runs and close the log files."""
        for p in list(self.nodes.values()):
            if p.poll() is None:
                p.kill()
        for fh in self._handles:
            fh.close()


def check_processes(procs: Processes, deadline: float) -> tuple[str | None, bool]:
    """One look at the processes: ``(failure message or None, finished)``."""
    opts = procs.opts
    daq = procs.daq
    codes = {rig: p.poll() for rig, p in procs.nodes.items()}
    bad = {rig: c for rig, c in codes.items() if c not in (None, 0)}
    if bad:
        rig, code = next(iter(bad.items()))
        return f"tunnel node {rig!r} failed (exit {code}); {procs.logs[rig]}:\n{_tail(procs.logs[rig])}", True
    if daq is not None and daq.poll() is not None and any(c is None for c in codes.values()):
        # the recorder ends when the run ends; the node process exits a moment later
        grace = time.monotonic() + (10.0 if daq.returncode == 0 else 0.0)
        while time.monotonic() < grace and any(p.poll() is None for p in procs.nodes.values()):
            time.sleep(0.1)
        if any(p.poll() is None for p in procs.nodes.values()) or daq.returncode != 0:
            return (f"the DAQ node stopped early (exit {daq.returncode}); {procs.daq_log}:\n"
                    f"{_tail(procs.daq_log)}"), True
        return None, False
    if all(c == 0 for c in codes.values()):
        return None, True
    if time.monotonic() > deadline:
        return f"the tunnel node(s) did not finish within {opts.node_timeout_s:g} s of wall time", True
    return None, False


def follow_run(procs: Processes, opts: CampaignOptions,
            log: Callable[[str], None]) -> tuple[str | None, bool, float]:
    """Follow the run on the tunnel-state channel until it ends: ``(failure, interrupted, sim time reached)``."""
    from tqdm import tqdm

    progress = _Progress(procs.all_endpoints(), opts.rigs)
    interrupted = False
    failure = None
    bar = tqdm(total=round(opts.plan.duration_s), desc="campaign", unit="sim s", file=sys.stderr,
               mininterval=0.5 if sys.stderr.isatty() else 15.0)
    deadline = time.monotonic() + opts.node_timeout_s
    try:
        while True:
            n_now = min(round(progress.sim_time_s()), bar.total)
            if n_now != bar.n:
                bar.set_postfix_str(progress.describe(), refresh=False)
                bar.update(n_now - bar.n)
            failure, finished = check_processes(procs, deadline)
            if finished:
                break
            time.sleep(0.2)
    except KeyboardInterrupt:
        interrupted = True
        log("\ncampaign: interrupted: ending the run (tunnel stopped, recording closed) ...")
        progress.end_runs()
    finally:
        bar.close()
    t_reached = progress.sim_time_s()
    progress.close()
    return failure, interrupted, t_reached


def stop_processes(procs: Processes, opts: CampaignOptions, failure: str | None, interrupted: bool) -> str | None:
    """Stop what still runs: the nodes first (their run ends), then the recorder finalises its file."""
    for p in procs.nodes.values():
        if p.poll() is None:
            p.send_signal(signal.SIGINT if not failure else signal.SIGTERM)
    for p in procs.nodes.values():
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
    daq = procs.daq
    if daq is None:
        return failure
    if len(opts.rigs) > 1 or failure or interrupted:
        time.sleep(1.0)  # let the last messages reach the recorder
        if daq.poll() is None:
            daq.send_signal(signal.SIGINT)
    try:
        daq.wait(timeout=60)
    except subprocess.TimeoutExpired:
        daq.kill()
        failure = failure or f"the DAQ node did not finish its file; {procs.daq_log}:\n{_tail(procs.daq_log)}"
    if daq.returncode not in (0, None) and not failure and not interrupted:
        failure = f"the DAQ node failed (exit {daq.returncode}); {procs.daq_log}:\n{_tail(procs.daq_log)}"
    return failure
