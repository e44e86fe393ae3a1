"""Carry out a fleet on Dask: a ``LocalCluster`` of processes (one thread each) or an existing scheduler.

An orchestration shell (cluster, files, subprocesses on the workers). :func:`run_fleet`

1. checks the output folder (:func:`check_out_dir`: a folder holding another fleet, or this one without
   ``--resume``, or anything else that is not a fleet, is refused);
2. with ``--resume``, keeps every member whose folder verifies against its manifest
   (:func:`tunnel_sim.fleet.manifest.verify_manifest`) and re-runs the others;
3. connects to the scheduler (an unreachable one is a :class:`FleetError` within ``connect_timeout_s``) or
   starts a ``LocalCluster`` whose scheduler gives a task up after its worker died twice
   (``distributed.scheduler.allowed-failures`` 1: the member is retried once elsewhere, then marked failed);
4. submits one :func:`tunnel_sim.fleet.member.run_member` per member; the model's flutter speed of each distinct
   configuration and angle is computed beside the first member that flies it (on its worker, while its campaign
   runs: no slot of its own), or as a :func:`tunnel_sim.fleet.model_flutter.model_flutter` task when no member
   to run has it (a resumed fleet) or that member did not compute it (its worker died);
5. keeps a heartbeat (:mod:`tunnel_sim.fleet.heartbeat`) by which a member ends itself once this client is
   gone, and follows them, writing ``fleet.json`` (atomically) as each finishes, with a progress line: members done,
   running, failed, and an estimate of the time left;
6. on Ctrl-C sets the fleet's cancel event (every running member kills its process group), cancels what has not
   started, closes the client and the cluster (a worker that goes takes its members' groups with it: the guard).
"""

from __future__ import annotations

import datetime
import json
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from daq.wire import strict_json
from tunnel_sim.config import SimConfig
from tunnel_sim.fleet.heartbeat import TIMEOUT_S, Heartbeat
from tunnel_sim.fleet.manifest import verify_manifest, write_json_atomic
from tunnel_sim.fleet.member import member_identity, run_member
from tunnel_sim.fleet.model_flutter import model_flutter
from tunnel_sim.fleet.progress import ProgressLine, format_duration, time_left_s
from tunnel_sim.fleet.spec import FleetError, FleetSpec, Member, members_of

__all__ = [
    "FleetOptions",
    "FleetResult",
    "run_fleet",
    "check_out_dir",
    "FLEET_FILE",
    "FLEET_FORMAT",
    "FleetCluster",
    "describe_error",
    "LOCAL_CLUSTER_QUIET",
    "assign_model_flutter",
]

FLEET_FILE = "fleet.json"
FLEET_FORMAT = "tunnel-sim-fleet/1"

LOCAL_CLUSTER_QUIET = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""The fleet's LocalCluster without the bookkeeping it does not use, which takes the members' cores on a small
machine: the workers' statistical profiler (a stack sample of every thread each 10 ms, for the dashboard, which
the fleet does not start), the event loops' 20 ms tick watch, the 0.5 s system monitor, the nannies' 0.1 s
memory poll (the members are subprocesses: their memory is not the worker's). Measured idle, a LocalCluster of
two workers for 20 s: the workers 0.3 s of CPU each with Dask's defaults, 0.05 s with these; the process that
holds the scheduler 0.46 s, 0.13 s. An external cluster keeps its own configuration."""


@dataclass
class FleetOptions:
    """How to carry a fleet out.

    Attributes
    ----------
    out_dir : Path
        ``fleet.json`` and ``members/<name>/`` (one campaign folder each). On a cluster of several machines it
        must be on a file system every worker sees at the same path.
    workers : int or None
        Worker processes of the ``LocalCluster`` (one thread each); None: the machine's cores.
    scheduler : str or None
        Address of an existing scheduler (``tcp://HOST:8786``): nothing is started locally.
    resume : bool
        Continue the fleet in ``out_dir``: verified members are kept, the others run.
    member_timeout_s : float
        Wall-clock limit of one member; past it its process group is killed and it is marked failed.
    connect_timeout_s : float
        How long to try to reach ``scheduler``.
    model_flutter : bool
        Compute the model's flutter speed per distinct configuration and angle.
    heartbeat_timeout_s : float
        See :mod:`tunnel_sim.fleet.heartbeat`.
    """

    out_dir: Path
    workers: int | None = None
    scheduler: str | None = None
    resume: bool = False
    member_timeout_s: float = 3600.0
    connect_timeout_s: float = 5.0
    model_flutter: bool = True
    heartbeat_timeout_s: float = TIMEOUT_S
    """A member whose fleet client's heartbeat has not changed for this long ends its process group, s."""


@dataclass
class FleetResult:
    """What a fleet produced."""

    out_dir: Path
    doc: dict[str, Any]
    interrupted: bool = False
    timings_s: dict[str, float] = field(default_factory=dict)
    side_results: dict[str, tuple[str, Any]] = field(default_factory=dict)
    """Each side task's ``("ok", value)`` or ``("error", one-line message)``."""

    @property
    def members(self) -> list[dict[str, Any]]:
        return self.doc["members"]

    def count(self, status: str) -> int:
        return sum(1 for m in self.members if m["status"] == status)


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def check_out_dir(out: Path, identity: dict[str, Any], resume: bool) -> dict[str, Any] | None:
    """The fleet document already in ``out`` (with ``resume``), or None for a new fleet.

    Raises
    ------
    FleetError
        ``out`` holds another fleet; holds this one without ``resume``; is not a fleet folder (not empty, no
        fleet.json); its fleet.json is unreadable; ``resume`` without a fleet there.
    """
    path = out / FLEET_FILE
    if out.exists() and not out.is_dir():
        raise FleetError(f"--out {str(out)!r} is a file, not a folder")
    if not path.exists():
        if resume:
            raise FleetError(f"--resume: {str(out)!r} holds no {FLEET_FILE}; nothing to resume")
        if out.exists() and any(out.iterdir()):
            raise FleetError(f"--out {str(out)!r} is not empty and holds no fleet; choose a new or empty folder")
        return None
    try:
        doc = strict_json.load_file(path, "fleet document")
        if not isinstance(doc, dict) or doc.get("format") != FLEET_FORMAT or not isinstance(doc.get("members"), list):
            raise ValueError(f"not a {FLEET_FORMAT} document")
    except (OSError, ValueError) as exc:
        raise FleetError(f"--out {str(out)!r}: its {FLEET_FILE} cannot be read as a fleet ({exc})") from None
    if doc.get("identity") != json.loads(strict_json.dumps(identity)):
        raise FleetError(f"--out {str(out)!r} holds another fleet (its {FLEET_FILE} names other seeds, --vary values, "
                         "plan, model or configuration); choose another --out")
    if not resume:
        raise FleetError(f"--out {str(out)!r} already holds this fleet; --resume continues it")
    return doc


def _task(spec: FleetSpec, m: Member, out: Path, opts: FleetOptions, token: str, event: str) -> dict[str, Any]:
    return {"name": m.name, "seed": m.seed, "overrides": m.overrides, "config_toml": m.config_toml,
            "config_sha256": m.config_sha256, "campaign_args": spec.campaign_arguments(m.alpha_deg),
            "directory": str((out / "members" / m.name).resolve()), "fleet_dir": str(out.resolve()),
            "endpoint": spec.endpoint, "timeout_s": opts.member_timeout_s, "token": token, "cancel_event": event,
            "heartbeat": f"{event}-heartbeat", "heartbeat_timeout_s": opts.heartbeat_timeout_s, "python": None,
            "clearance_toml": spec.clearance_toml}


def _entry(m: Member) -> dict[str, Any]:
    return {"index": m.index, "name": m.name, "seed": m.seed, "overrides": m.overrides, "alpha_deg": m.alpha_deg,
            "config_sha256": m.config_sha256, "directory": f"members/{m.name}", "status": "pending",
            "reason": None, "wall_time_s": None, "attempts": 0, "host": None, "results": [], "resumed": False}


class FleetCluster:
    """The Dask client, and the LocalCluster when the fleet started one."""

    def __init__(self, opts: FleetOptions) -> None:
        import logging

        import dask
        from distributed import Client, LocalCluster

        self.cluster = None
        if opts.scheduler:
            try:
                self.client = Client(opts.scheduler, timeout=opts.connect_timeout_s)
            except (OSError, TimeoutError) as exc:
                first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
                raise FleetError(f"--scheduler {opts.scheduler!r} cannot be reached within "
                                 f"{opts.connect_timeout_s:g} s ({first[:160]})") from None
            except ValueError as exc:
                raise FleetError(f"--scheduler {opts.scheduler!r}: {exc}") from None
            self.description: dict[str, Any] = {"scheduler": opts.scheduler}
        else:
            import os

            n = opts.workers or os.cpu_count() or 1
            with dask.config.set({"distributed.scheduler.allowed-failures": 1, **LOCAL_CLUSTER_QUIET}):
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                                            dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            self.description = {"local_workers": n}

    def slots(self) -> int:
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception:
            return 1

    def running_keys(self) -> set[str]:
        try:
            return {str(k) for keys in self.client.processing().values() for k in keys}
        except Exception:
            return set()

    def close(self) -> None:
        try:
            self.client.close(timeout=10)
        except Exception:
            pass
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=20)
            except Exception:
                pass


def describe_error(exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return "its worker died during each of 2 attempts (the scheduler gave the member up)"
    text = (str(exc).strip().splitlines() or [""])[0]
    return f"{name}: {text[:200]}" if text else name


def run_fleet(spec: FleetSpec, base: SimConfig, opts: FleetOptions,
              log: Callable[[str], None] | None = None,
              progress: Callable[[dict[str, int], float], None] | None = None,
              side_tasks: dict[str, tuple[Callable[..., Any], tuple[Any, ...]]] | None = None,
              status: ProgressLine | None = None,
              on_members_done: Callable[[dict[str, Any]], None] | None = None) -> FleetResult:
    """Carry out the fleet (see the module docstring).

    Parameters
    ----------
    spec : FleetSpec
    base : SimConfig
        The base configuration the ``--vary`` overrides apply to.
    opts : FleetOptions
    log : callable, optional
        Receives the fleet's messages (one line each), and the status lines when there is no ``status``. None:
        both go to a :class:`~tunnel_sim.fleet.progress.ProgressLine` on stderr (one line updated in place
        on a terminal, plain lines otherwise).
    progress : callable, optional
        ``progress(counts, eta_s)`` after every look at the members (counts of ``complete``, ``failed``,
        ``running``, ``pending``, ``total``); for tests and front ends.
    side_tasks : dict, optional
        ``{name: (fn, args)}``: further module-level functions to run on the same cluster beside the members
        (the campaign's theory per angle); their outcomes are in ``FleetResult.side_results``.
    status : ProgressLine, optional
        Where the status line (members done / running / failed, time left) goes; messages too when ``log`` is
        None.
    on_members_done : callable, optional
        ``on_members_done(doc)`` once every member has finished (the fleet document, its members' outcomes in),
        while the side tasks may still run: the split campaign starts its analysis then. An exception of it is
        logged, not raised.

    Raises
    ------
    FleetError
        The output folder is refused or the scheduler cannot be reached (nothing has started then).
    ConfigError
        A ``--vary`` key or value the configuration refuses.
    """
    t_start = time.perf_counter()
    if log is None:
        status = status or ProgressLine(sys.stderr)
        log = status.message
    members = members_of(spec, base)
    out = Path(opts.out_dir)
    old = check_out_dir(out, spec.identity(), opts.resume)
    out.mkdir(parents=True, exist_ok=True)
    token = uuid.uuid4().hex
    event = f"tunnel-sim-fleet-{token}"
    tasks = {m.name: _task(spec, m, out, opts, token, event) for m in members}
    entries = {m.name: _entry(m) for m in members}
    old_entries = {e.get("name"): e for e in (old or {}).get("members", []) if isinstance(e, dict)}
    to_run = []
    for m in members:
        if old is not None:
            why = verify_manifest(out / "members" / m.name, member_identity(tasks[m.name]))
            prev = old_entries.get(m.name)
            if why is None and prev is not None and prev.get("status") == "complete":
                entries[m.name].update({k: prev.get(k) for k in ("wall_time_s", "attempts", "host", "results")},
                                       status="complete", resumed=True)
                continue
            if (out / "members" / m.name).exists():
                log(f"fleet: {m.name}: re-run ({why})")
        to_run.append(m)
    doc = {"format": FLEET_FORMAT, "identity": spec.identity(), "created": (old or {}).get("created", _now()),
           "updated": _now(), "cluster": None, "status": "running", "members": list(entries.values()),
           "model_flutter": [r for r in (old or {}).get("model_flutter", []) if isinstance(r, dict)
                             and {"config_sha256", "model", "alpha_deg", "flutter_speed_mps"} <= set(r)],
           "timings_s": {}}
    fleet_path = out / FLEET_FILE
    write_json_atomic(fleet_path, doc)
    if old is not None:
        log(f"fleet: resuming: {len(members) - len(to_run)} of {len(members)} member(s) verified and kept")
    result = FleetResult(out, doc)
    if not to_run and not side_tasks:
        _merge_model_flutter(doc, [])
        doc["status"] = "complete" if result.count("failed") == 0 else "failed"
        write_json_atomic(fleet_path, doc)
        return result
    t_cluster = time.perf_counter()
    cluster = FleetCluster(opts)
    doc["cluster"] = cluster.description
    result.timings_s["cluster_start"] = time.perf_counter() - t_cluster
    if opts.scheduler and not cluster.client.nthreads():
        log(f"fleet: the scheduler {opts.scheduler} has no workers yet; the members wait for them "
            f"(start some with: dask worker {opts.scheduler} --nthreads 1)")
    log(f"fleet: {len(to_run)} member(s) to run on {sum(cluster.client.nthreads().values())} worker thread(s) "
        f"({'scheduler ' + opts.scheduler if opts.scheduler else 'a local cluster'}); {out}")
    heartbeat = None
    try:
        heartbeat = Heartbeat(cluster.client, f"{event}-heartbeat")  # members end themselves once it stops
        _follow(spec, opts, members, to_run, tasks, entries, doc, fleet_path, cluster, event, log, progress, result,
                side_tasks or {}, token, status, on_members_done)
    finally:
        if status is not None:
            status.close()
        t_close = time.perf_counter()
        if heartbeat is not None:
            heartbeat.stop()
        cluster.close()
        result.timings_s["cluster_close"] = time.perf_counter() - t_close
        result.timings_s["total"] = time.perf_counter() - t_start
        doc["timings_s"] = {k: round(v, 3) for k, v in result.timings_s.items()}
        doc["updated"] = _now()
        write_json_atomic(fleet_path, doc)
    return result


def _merge_model_flutter(doc: dict[str, Any], records: list[dict[str, Any]]) -> None:
    """Put each model flutter record into the fleet document and beside each member result it belongs to."""
    known = {(r["config_sha256"], r["model"], r["alpha_deg"]): r for r in doc["model_flutter"]}
    for r in records:
        known[(r["config_sha256"], r["model"], r["alpha_deg"])] = r
    doc["model_flutter"] = sorted(known.values(), key=lambda r: (r["config_sha256"], r["alpha_deg"]))
    model = doc["identity"]["model"]
    for m in doc["members"]:
        for res in m.get("results") or []:
            r = known.get((m["config_sha256"], model, res.get("alpha_deg")))
            if r is not None:
                res["model_flutter_speed_mps"] = r["flutter_speed_mps"]


def _follow(spec, opts, members, to_run, tasks, entries, doc, fleet_path, cluster, event, log, progress,
            result, side_tasks, token, status, on_members_done=None) -> None:
    client = cluster.client
    t0 = time.perf_counter()
    standalone = assign_model_flutter(spec, opts, members, to_run, tasks, doc)
    futures = {}
    for m in to_run:
        futures[client.submit(run_member, tasks[m.name], key=f"fleet-member-{m.name}-{tasks[m.name]['token']}",
                              pure=False, retries=0)] = m.name
        entries[m.name]["status"] = "queued"
    flutter_futures: dict[Any, tuple[str, float]] = {}

    def submit_flutter(keys: dict[tuple[str, float], str]) -> None:
        for (sha, alpha), toml_text in keys.items():
            f = client.submit(model_flutter, toml_text, spec.model, alpha, key=f"fleet-flutter-{sha[:16]}-{alpha:g}-"
                              f"{token}", pure=False, priority=-1)
            flutter_futures[f] = (sha, alpha)

    submit_flutter(standalone)
    # after the members: they fill the workers first, the side tasks the slots the last round leaves idle. A
    # lower priority alone does not hold them back: a scheduler assigns tasks without dependencies to workers
    # as they are submitted and may steal queued ones, and a member was seen to start behind two side tasks
    # (16 s late). So they are submitted once every member has started.
    side: dict[Any, str] = {}
    pending_side = dict(side_tasks)
    walls: list[float] = []
    started_at: dict[str, float] = {}  # when each running member was first seen started (this clock), s
    last_line, last_print = "", 0.0
    try:
        while futures or flutter_futures or side or pending_side:
            for f in [f for f in side if f.done()]:
                name = side.pop(f)
                try:
                    result.side_results[name] = ("ok", f.result())
                except Exception as exc:
                    result.side_results[name] = ("error", describe_error(exc))
            changed = _collect_members(futures, entries, walls, log, doc, submit_flutter, tasks)
            changed = _collect_flutter(flutter_futures, doc, spec.model) or changed
            running_keys = cluster.running_keys()
            now = time.perf_counter()
            for f, name in futures.items():
                # processing on a worker, and started there (a worker may hold a task it has not begun)
                started = f.key in running_keys and _started(Path(tasks[name]["fleet_dir"]), name, tasks[name]["token"])
                entries[name]["status"] = "running" if started else "queued"
                if started:
                    started_at.setdefault(name, now)
            if changed:
                _merge_model_flutter(doc, [])
                doc["updated"] = _now()
                write_json_atomic(fleet_path, doc)
            if on_members_done is not None and not futures:
                hook, on_members_done = on_members_done, None
                try:
                    hook(doc)
                except Exception as exc:  # noqa: BLE001 - the caller's business; the fleet goes on
                    log(f"fleet: after the members: {describe_error(exc)}")
            counts = _counts(doc)
            if pending_side and counts["queued"] == 0:
                side.update({client.submit(fn, *args, key=f"fleet-side-{name}-{token}", pure=False, priority=-1):
                             name for name, (fn, args) in pending_side.items()})
                pending_side = {}
            left = counts["running"] + counts["queued"]
            running = [now - started_at[n] for n in futures.values() if entries[n]["status"] == "running"]
            eta = time_left_s(sum(walls) / len(walls) if walls else None, running, counts["queued"], cluster.slots())
            line = (f"fleet: {counts['complete']}/{counts['total']} done, {counts['running']} running, "
                    f"{counts['failed']} failed, about {format_duration(eta) if left else '0 s'} left")
            if status is not None:
                status.update(line, urgent=changed)
            elif line != last_line and (now - last_print > 5.0 or changed):
                log(line)
                last_line, last_print = line, now
            if progress is not None:
                progress(counts, eta)
            _wait_any(list(futures) + list(flutter_futures) + list(side), 0.5)
    except KeyboardInterrupt:
        result.interrupted = True
        _interrupt(client, cluster, event, futures, {**flutter_futures, **side}, entries, log)
        doc["status"] = "interrupted"
        raise
    finally:
        result.timings_s["members"] = time.perf_counter() - t0
        result.timings_s["members_sum"] = sum(float(m.get("wall_time_s") or 0.0) for m in doc["members"]
                                              if not m.get("resumed"))
    doc["status"] = "complete" if _counts(doc)["failed"] == 0 else "failed"


def assign_model_flutter(spec: FleetSpec, opts: FleetOptions, members: list[Member], to_run: list[Member],
                          tasks: dict[str, dict[str, Any]], doc: dict[str, Any]) -> dict[tuple[str, float], str]:
    """Who computes each model flutter speed the fleet does not know yet: the first member to run with that
    configuration (``model_flutter`` in its task: beside its campaign, on its worker), else a task of its own.
    Returns the latter, ``{(config_sha256, alpha_deg): config_toml}``."""
    if not opts.model_flutter:
        return {}
    known = {(r["config_sha256"], r["alpha_deg"]) for r in doc["model_flutter"]}
    wanted = {(m.config_sha256, a): m.config_toml for m in members
              for a in (spec.plan.alphas_deg if m.alpha_deg is None else (m.alpha_deg,))
              if (m.config_sha256, a) not in known}
    for m in to_run:
        alphas = [a for a in (spec.plan.alphas_deg if m.alpha_deg is None else (m.alpha_deg,))
                  if wanted.pop((m.config_sha256, a), None) is not None]
        if alphas:
            tasks[m.name]["model_flutter"] = {"model": spec.model, "alphas_deg": alphas}
    return wanted


def _collect_members(futures: dict, entries: dict, walls: list[float], log: Callable[[str], None],
                     doc: dict[str, Any], submit_flutter: Callable[[dict[tuple[str, float], str]], None],
                     tasks: dict[str, dict[str, Any]]) -> bool:
    """Record the members that finished (and drop their futures), and the model flutter speeds they computed
    (those a member was to compute and did not, the fleet then computes as tasks of their own); True if any
    member finished."""
    changed = False
    for f in [f for f in futures if f.done()]:
        name = futures.pop(f)
        entry = entries[name]
        try:
            outcome = f.result()
        except Exception as exc:  # KilledWorker, a lost scheduler...
            outcome = {"status": "failed", "reason": describe_error(exc), "attempt": 2}
        wanted = tasks[name].get("model_flutter")
        if wanted:
            records = [r for r in outcome.get("model_flutter") or [] if isinstance(r, dict)]
            _merge_model_flutter(doc, records)
            done = {r.get("alpha_deg") for r in records}
            missing = {(tasks[name]["config_sha256"], a): tasks[name]["config_toml"] for a in wanted["alphas_deg"]
                       if a not in done}
            if missing and outcome["status"] != "cancelled":
                submit_flutter(missing)
        entry.update(status=outcome["status"], reason=outcome.get("reason") or None,
                     wall_time_s=outcome.get("wall_time_s"), attempts=outcome.get("attempt"),
                     host=outcome.get("host"), results=outcome.get("results") or [])
        if outcome["status"] == "complete":
            walls.append(float(outcome.get("wall_time_s") or 0.0))
        else:
            log(f"fleet: {name} {outcome['status']}: {entry['reason']}")
        changed = True
    return changed


def _collect_flutter(flutter_futures: dict, doc: dict[str, Any], model: str) -> bool:
    """Record the model flutter speeds that are ready (and drop their futures); True if any were."""
    changed = False
    for f in [f for f in flutter_futures if f.done()]:
        sha, alpha = flutter_futures.pop(f)
        try:
            rec = f.result()
        except Exception as exc:
            rec = {"flutter_speed_mps": None, "flutter_frequency_hz": None, "status": f"failed: {describe_error(exc)}"}
        _merge_model_flutter(doc, [{"config_sha256": sha, "model": model, "alpha_deg": alpha, **rec}])
        changed = True
    return changed


def _interrupt(client, cluster: FleetCluster, event: str, futures: dict, flutter_futures: dict, entries: dict,
               log: Callable[[str], None]) -> None:
    """Ctrl-C: every running member kills its process group (the cancel event), the rest is cancelled."""
    from distributed import Event

    log("fleet: interrupted: stopping every member (their process groups are killed) ...")
    try:
        Event(event, client=client).set()
    except Exception:
        pass
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and any(f.key in cluster.running_keys() for f in futures):
        time.sleep(0.3)
    try:
        client.cancel(list(futures) + list(flutter_futures), force=True)
    except Exception:
        pass
    for name in futures.values():
        entries[name].update(status="cancelled", reason="the fleet was stopped")


def _wait_any(futures: list, timeout_s: float) -> None:
    """Return as soon as one of ``futures`` is done, or after ``timeout_s``."""
    if not futures:
        return
    from distributed import wait

    try:
        wait(futures, timeout=timeout_s, return_when="FIRST_COMPLETED")
    except TimeoutError:
        pass
    except Exception:  # a cancelled future (its outcome is read by the caller): do not spin
        time.sleep(timeout_s)


def _started(fleet_dir: Path, name: str, token: str) -> bool:
    """The member has been started in this fleet run (its attempt is counted under this run's token)."""
    try:
        return strict_json.load_file(fleet_dir / ".attempts" / f"{name}.json", "attempt count").get("token") == token
    except (OSError, ValueError, AttributeError):
        return False


def _counts(doc: dict[str, Any]) -> dict[str, int]:
    counts = {"complete": 0, "failed": 0, "running": 0, "queued": 0, "cancelled": 0, "pending": 0,
              "total": len(doc["members"])}
    for m in doc["members"]:
        counts[m["status"]] = counts.get(m["status"], 0) + 1
    return counts
