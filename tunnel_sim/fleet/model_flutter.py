"""The model's flutter speed for a member's configuration: ``tunnel-sim flutter --json``, once per distinct
configuration, aerodynamic model and angle.

The fleet computes it beside a member that flies that configuration (:class:`ModelFlutterRun`, started by
:func:`tunnel_sim.fleet.member.run_member` next to the member's campaign: the worker's thread only waits on
its subprocesses, and a member rarely keeps two cores busy), or as a task of its own (:func:`model_flutter`)
when no member that runs has the configuration. Either way ``tunnel-sim flutter`` runs behind the group guard
(:mod:`tunnel_sim.fleet.guard`) in a session of its own, so that it ends with its worker.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any, Sequence

__all__ = ["model_flutter", "ModelFlutterRun"]


def _failed(why: str) -> dict[str, Any]:
    return {"flutter_speed_mps": None, "flutter_frequency_hz": None, "status": f"failed: {why}"}


def _record(stdout: str, stderr: str, returncode: int) -> dict[str, Any]:
    """``{"flutter_speed_mps", "flutter_frequency_hz", "status"}`` from ``tunnel-sim flutter --json``'s output."""
    try:
        doc = json.loads(stdout)
        if not isinstance(doc, dict):
            raise ValueError("not an object")
    except ValueError:
        last = (stderr.strip().splitlines() or ["no output"])[-1]
        return _failed(f"exit {returncode}: {last[:200]}")
    speed = doc.get("flutter_speed_mps")
    found = doc.get("status") == "found" and isinstance(speed, (int, float)) and math.isfinite(speed)
    return {"flutter_speed_mps": float(speed) if found else None,
            "flutter_frequency_hz": doc.get("flutter_frequency_hz") if found else None,
            "status": str(doc.get("status"))}


class ModelFlutterRun:
    """The model's flutter speed of one configuration at some angles, computed on a thread of its own, one
    ``tunnel-sim flutter`` process (group) at a time, until :meth:`records` or :meth:`kill`.

    Parameters
    ----------
    config_toml : str
        The configuration, as TOML text.
    model : {"full", "rom"}
        Aerodynamic model of the search.
    alphas_deg : sequence of float
        Angles of attack, deg.
    timeout_s : float
        Wall-clock limit of each angle's search, s.
    python : str, optional
        Interpreter to use (default: this one).
    work_dir : Path, optional
        Folder for the configuration file, created and removed here (default: a new temporary folder). A
        fleet member gives one under the fleet's folder, so that the search is seen as one of the fleet's
        processes.
    nice : int
        Priority below this process's (``nice``) at which the search runs: beside a member, 19, so that it takes
        only the CPU the member leaves idle.
    """

    def __init__(self, config_toml: str, model: str, alphas_deg: Sequence[float], timeout_s: float = 1800.0,
                 python: str | None = None, work_dir: Path | None = None, nice: int = 0) -> None:
        self.work_dir = work_dir
        self.nice = int(nice)
        self.config_toml = config_toml
        self.model = model
        self.alphas_deg = [float(a) for a in alphas_deg]
        self.timeout_s = float(timeout_s)
        self.python = python or sys.executable
        self._lock = threading.Lock()
        self._proc: subprocess.Popen[str] | None = None
        self._killed = False
        self._records: list[dict[str, Any]] = []
        self._thread = threading.Thread(target=self._run, name="model-flutter", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            with contextlib.ExitStack() as stack:
                if self.work_dir is None:
                    folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="tsfleet-flutter-")))
                else:
                    folder = Path(self.work_dir)
                    shutil.rmtree(folder, ignore_errors=True)
                    folder.mkdir(parents=True)
                    stack.callback(shutil.rmtree, folder, ignore_errors=True)
                cfg = folder / "config.toml"
                cfg.write_text(self.config_toml, encoding="utf-8")
                for alpha in self.alphas_deg:
                    rec = self._one(cfg, alpha)
                    if rec is None:  # killed
                        return
                    self._records.append({"alpha_deg": alpha, **rec})
        except OSError as exc:  # no room for the configuration file, a process that cannot start
            done = {r["alpha_deg"] for r in self._records}
            self._records += [{"alpha_deg": a, **_failed(f"{type(exc).__name__}: {exc}")} for a in self.alphas_deg
                              if a not in done]

    def _one(self, cfg: Path, alpha: float) -> dict[str, Any] | None:
        cmd = [self.python, "-m", "tunnel_sim.fleet.guard", "--parent", str(os.getpid())]
        if self.nice:
            cmd += ["--nice", str(self.nice)]
        cmd += ["--",
               self.python, "-m", "tunnel_sim.cli", "flutter", "--json", "--model", self.model,
               "--alpha", repr(alpha), "--config", str(cfg)]
        with self._lock:
            if self._killed:
                return None
            self._proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                          stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            stdout, stderr = self._proc.communicate(timeout=self.timeout_s)
        except subprocess.TimeoutExpired:
            self._kill_group()
            self._proc.communicate()
            return _failed("timed out")
        if self._killed:
            return None
        return _record(stdout, stderr, self._proc.returncode)

    def _kill_group(self) -> None:
        proc = self._proc
        if proc is not None and proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    def kill(self) -> None:
        """End the search now (its process group); :meth:`records` then has the angles done before."""
        with self._lock:
            self._killed = True
            self._kill_group()
        self._thread.join(timeout=10.0)

    def done(self) -> bool:
        """Every angle is done (or the search was killed)."""
        return not self._thread.is_alive()

    def wait(self, timeout_s: float) -> None:
        """Wait at most ``timeout_s`` for :meth:`done`, s."""
        self._thread.join(timeout=timeout_s)

    def records(self) -> list[dict[str, Any]]:
        """Wait for every angle; ``[{"alpha_deg", "flutter_speed_mps", "flutter_frequency_hz", "status"}]``."""
        self._thread.join()
        return list(self._records)


def model_flutter(config_toml: str, model: str, alpha_deg: float, timeout_s: float = 1800.0,
                  python: str | None = None) -> dict[str, Any]:
    """``{"flutter_speed_mps", "flutter_frequency_hz", "status"}`` of the configuration at ``alpha_deg``.

    ``status`` is the search's (``found``, ``stable``...) or ``failed: <why>``; the speed is None unless found.
    """
    (rec,) = ModelFlutterRun(config_toml, model, (alpha_deg,), timeout_s=timeout_s, python=python).records()
    rec.pop("alpha_deg")
    return rec
