"""One member on a worker: a ``tunnel-sim campaign`` in a session of its own, on its own Zenoh endpoint.

:func:`run_member` is what the fleet submits to Dask (module-level, arguments and result plain dicts, so that
any worker that has the package can run it). It

1. empties the member's folder (whatever an earlier, unfinished or untrusted run left) and writes its
   configuration (``config.toml``);
2. starts ``tunnel-sim campaign --out FOLDER --seed N --config config.toml --listen EP ...`` behind the group
   guard (:mod:`tunnel_sim.fleet.guard`) with ``start_new_session=True``: the member and everything it starts
   (tunnel node, DAQ, analysis) is one process group, which the guard ends if the worker dies;
   EP is a Unix socket of its own (``unixsock-stream/...``) or a free loopback port; scouting is off in every
   session (:mod:`daq.wire.session`), so two members on one host never exchange a sample;
3. waits for it, watching (:mod:`tunnel_sim.fleet.heartbeat`) the fleet's cancel event (Ctrl-C of the fleet),
   its client's heartbeat (a fleet client killed with SIGKILL, whose scheduler would let a running member fly
   on: Dask cannot stop a running task) and the member's wall-clock limit: on any, the whole group is killed;
4. on success reads the results and writes ``member.json`` and then ``manifest.json`` (sha256 of every file),
   which ``--resume`` verifies.

When the fleet asks it to (``model_flutter`` in the task: the first member of each configuration), the member
also computes its configuration's flutter speeds (:class:`~tunnel_sim.fleet.model_flutter.ModelFlutterRun`,
under a guard of its own) while its campaign flies, and waits for both.

A run the worker's death interrupted is started again by the scheduler; the attempts are counted in
``<fleet>/.attempts/<member>.json`` (per fleet invocation), and a third start (the worker died twice) returns
a failure instead of running again, whatever the scheduler's ``allowed-failures``.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from daq.wire import strict_json
from tunnel_sim.fleet.heartbeat import TIMEOUT_S, HeartbeatWatch, worker_client_or_none
from tunnel_sim.fleet.manifest import write_json_atomic, write_manifest
from tunnel_sim.fleet.model_flutter import ModelFlutterRun
from tunnel_sim.fleet.results import first_failure, member_results

__all__ = ["run_member", "member_identity", "MAX_ATTEMPTS", "free_endpoint"]

MAX_ATTEMPTS = 2
"""Starts of a member in one fleet run: the first, and one more after its worker died."""

_OK_CODES = (0, 3)
"""``tunnel-sim campaign`` exit codes of a member that completed (3: only the optional .rrd failed)."""


def member_identity(task: dict[str, Any]) -> dict[str, Any]:
    """What a completed member folder must have been made from (checked by ``--resume``)."""
    return {"name": task["name"], "seed": task["seed"], "overrides": task["overrides"],
            "config_sha256": task["config_sha256"], "campaign_args": task["campaign_args"]}


def free_endpoint(kind: str) -> tuple[str, Path | None]:
    """A Zenoh endpoint of its own for one member: ``(endpoint, private folder or None)``.

    ``unix``: a socket in a private folder under the system's temporary directory, named here but *not
    created*: the member's guard creates it (mode 0700, refusing one that exists) and removes it however the
    member ends (:mod:`tunnel_sim.fleet.guard`), so that a worker killed before the guard started leaves
    nothing behind. The name is short (a socket path is limited to about 100 bytes, and a member's folder may
    be deep) and unguessable. ``tcp``: a loopback port free now.
    """
    if kind == "unix":
        folder = Path(tempfile.gettempdir()) / f"tsfleet-{secrets.token_hex(8)}"
        return f"unixsock-stream/{folder / 'zenoh.sock'}", folder
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}", None


def _kill_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _count_attempt(fleet_dir: Path, name: str, token: str) -> int:
    folder = fleet_dir / ".attempts"
    folder.mkdir(exist_ok=True)
    path = folder / f"{name}.json"
    try:
        doc = strict_json.load_file(path, "attempt count")
        n = int(doc["count"]) + 1 if doc.get("token") == token else 1
    except (OSError, ValueError, KeyError, TypeError):
        n = 1
    write_json_atomic(path, {"token": token, "count": n})
    return n


def _member_environment() -> dict[str, str]:
    """The environment a member runs in: this worker's, less what the Dask nanny set for its own worker process
    (``distributed.nanny.pre-spawn-environ``: ``MALLOC_TRIM_THRESHOLD_``, one BLAS/OpenMP thread), which is
    tuning for the worker's tasks, not for a campaign's processes."""
    env = dict(os.environ)
    try:
        import dask

        spawned = dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {}
    except Exception:
        spawned = {}
    for key, value in spawned.items():
        if env.get(key) == str(value):
            del env[key]
    return env


def _prepare(folder: Path) -> None:
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)


def run_member(task: dict[str, Any]) -> dict[str, Any]:
    """Run one member (see the module docstring); returns its outcome as a plain dict.

    Parameters
    ----------
    task : dict
        ``name``, ``seed``, ``overrides``, ``config_toml``, ``config_sha256``, ``campaign_args`` (list of str),
        ``directory`` (absolute member folder), ``fleet_dir``, ``endpoint`` (``unix`` or ``tcp``),
        ``timeout_s``, ``token`` (this fleet run), ``cancel_event`` (name of a Dask event, or None),
        ``heartbeat`` (name of the client's heartbeat variable, or None), ``heartbeat_timeout_s``,
        ``python`` (interpreter to use, or None for this one's), ``clearance_toml`` (optional: the clearance
        plan's ``[clearance]`` table, written to ``clearance.toml`` and passed as ``--clearance-config``),
        ``model_flutter`` (optional: ``{"model", "alphas_deg"}``, the model's flutter speeds of this member's
        configuration to compute beside its campaign, :class:`~tunnel_sim.fleet.model_flutter.ModelFlutterRun`).

    Returns
    -------
    dict
        ``status`` (``complete``, ``failed``, ``cancelled``), ``reason``, ``wall_time_s``, ``attempt``,
        ``host``, ``exit_code``, ``results`` (per angle, see :mod:`tunnel_sim.fleet.results`), and with
        ``model_flutter`` asked for (unless cancelled) ``model_flutter``: ``[{"config_sha256", "model",
        "alpha_deg", "flutter_speed_mps", "flutter_frequency_hz", "status"}]``.
    """
    t0 = time.perf_counter()
    folder = Path(task["directory"])
    out: dict[str, Any] = {"status": "failed", "reason": "", "wall_time_s": 0.0, "host": socket.gethostname(),
                           "exit_code": None, "results": []}
    attempt = _count_attempt(Path(task["fleet_dir"]), task["name"], task["token"])
    out["attempt"] = attempt
    if attempt > MAX_ATTEMPTS:
        out["reason"] = f"its worker died during each of {MAX_ATTEMPTS} attempts"
        return out
    _prepare(folder)
    (folder / "config.toml").write_text(task["config_toml"], encoding="utf-8")
    endpoint, sock_dir = free_endpoint(task.get("endpoint", "unix"))
    python = task.get("python") or sys.executable
    campaign = [python, "-m", "tunnel_sim.cli", "campaign", "--out", str(folder), "--seed", str(task["seed"]),
                "--config", str(folder / "config.toml"), "--listen", endpoint] + list(task["campaign_args"])
    if task.get("clearance_toml"):
        (folder / "clearance.toml").write_text(task["clearance_toml"], encoding="utf-8")
        campaign += ["--clearance-config", str(folder / "clearance.toml")]
    cmd = [python, "-m", "tunnel_sim.fleet.guard", "--parent", str(os.getpid())]
    if sock_dir is not None:
        cmd += ["--private-dir", str(sock_dir)]
    cmd += ["--"] + campaign
    log_path = folder / "member.log"
    deadline = time.monotonic() + float(task.get("timeout_s", 3600.0))
    watch = HeartbeatWatch(worker_client_or_none(), task.get("heartbeat"), task.get("cancel_event"),
                           timeout_s=float(task.get("heartbeat_timeout_s", TIMEOUT_S)))
    flutter: ModelFlutterRun | None = None
    try:
        with log_path.open("w", encoding="utf-8") as log:
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True, cwd=str(folder), env=_member_environment())
            wanted = task.get("model_flutter")
            if wanted:  # beside the campaign, which seldom keeps two cores busy
                flutter = ModelFlutterRun(task["config_toml"], wanted["model"], wanted["alphas_deg"], python=python,
                                          work_dir=Path(task["fleet_dir"]) / ".model-flutter" / task["name"],
                                          nice=19)
            try:
                code = None
                while True:  # the campaign, and the model's flutter speeds beside it
                    if code is None:
                        try:
                            code = proc.wait(timeout=0.25)
                        except subprocess.TimeoutExpired:
                            pass
                    elif flutter is not None:
                        flutter.wait(timeout_s=0.25)
                    if code is not None and (flutter is None or flutter.done()):
                        break
                    stop = None
                    if time.monotonic() > deadline:
                        stop = ("failed", f"did not finish within {float(task.get('timeout_s', 3600.0)):g} s of "
                                          "wall time")
                    elif watch.cancelled():
                        stop = ("cancelled", "the fleet was stopped")
                    elif watch.orphaned():
                        stop = ("failed", f"its fleet client is gone (no heartbeat for {watch.timeout_s:g} s)")
                    if stop is not None:
                        out["status"], out["reason"] = stop
                        _kill_group(proc.pid)
                        if flutter is not None:
                            flutter.kill()
                            flutter = None
                        proc.wait()
                        return out
            finally:
                watch.stop()
                _kill_group(proc.pid)  # whatever of the member still runs (normally nothing)
        if flutter is not None:  # the configuration's, whatever became of the campaign
            out["model_flutter"] = [{"config_sha256": task["config_sha256"], "model": task["model_flutter"]["model"],
                                     **rec} for rec in flutter.records()]
            flutter = None
        out["exit_code"] = code
        if code not in _OK_CODES:
            out["reason"] = f"tunnel-sim campaign exit {code}: {first_failure(log_path)}"
            return out
        out["results"] = member_results(folder)
        out["status"] = "complete"
        out["wall_time_s"] = time.perf_counter() - t0
        record = {"name": task["name"], "seed": task["seed"], "overrides": task["overrides"],
                  "endpoint": endpoint, "command": campaign, **{k: out[k] for k in ("wall_time_s", "exit_code",
                                                                                   "results", "host")}}
        (folder / "member.json").write_text(strict_json.dumps(record, indent=1), encoding="utf-8")
        write_manifest(folder, member_identity(task))
        return out
    finally:
        if flutter is not None:  # an exception on the way: nothing of the member outlives it
            flutter.kill()
        out["wall_time_s"] = time.perf_counter() - t0
        if sock_dir is not None:
            shutil.rmtree(sock_dir, ignore_errors=True)
