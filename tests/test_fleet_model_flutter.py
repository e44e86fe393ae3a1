"""The model's flutter speed beside a member, and the members' private socket folders owned by their guards.

The fleet no longer gives the model's flutter speed a worker slot of its own after the members (on one worker
that was half a second of every fleet's wall time, ROM): the first member to run with a configuration computes
it while its campaign flies (:class:`tunnel_sim.fleet.model_flutter.ModelFlutterRun`), and a task of its own is
left for what no member computed. Checked here: who is given what, that the number is the one
``tunnel-sim flutter`` gives, that a member whose worker dies still leaves the fleet its flutter speed, and that
nothing of a killed search is left running.

A member's Zenoh socket folder is named by the member and created and removed by its guard
(``--private-dir``), so that a worker killed before the guard started leaves no folder behind.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from tunnel_sim.campaign.plan import CampaignPlan
from tunnel_sim.config_toml import dump_toml, load_config
from tunnel_sim.fleet import FleetOptions, FleetSpec, members_of, parse_vary, run_fleet
from tunnel_sim.fleet.member import free_endpoint, run_member
from tunnel_sim.fleet.model_flutter import ModelFlutterRun, model_flutter
from tunnel_sim.fleet.runner import assign_model_flutter
from support.dask_cluster import fleet_processes, guards, process_alive
from support.waiting import wait_until

PLAN = CampaignPlan(alphas_deg=(0.0,), speeds_mps=(44.0, 46.0, 48.0, 50.0), dwell_s=12.0)


def _spec(seeds=(1, 2), vary=None, plan=PLAN) -> FleetSpec:
    return FleetSpec(seeds=tuple(seeds), vary=vary or {}, plan=plan, model="rom",
                     base_config_toml=dump_toml(load_config(None)), theory=False, replay=False)


def _flutter_searches(where: Path) -> list[str]:
    """The command lines of the flutter searches (and their guards) whose configuration is under ``where``."""
    found = []
    for p in psutil.process_iter(["cmdline"]):
        words = " ".join(p.info["cmdline"] or [])
        if "tunnel_sim.cli flutter" in words and str(where) in words:
            found.append(words)
    return found


# ------------------------------------------------------------------------------------------------ who computes


def test_the_first_member_of_each_configuration_computes_its_flutter_speeds():
    spec = _spec(seeds=(1, 2, 3), vary=parse_vary(["structure.modal_damping=0.02,0.04"]),
                 plan=CampaignPlan(alphas_deg=(0.0, 2.0), speeds_mps=(44.0,), dwell_s=12.0))
    members = members_of(spec, load_config(None))
    tasks = {m.name: {} for m in members}
    doc = {"model_flutter": []}
    standalone = assign_model_flutter(spec, FleetOptions(out_dir=Path("x")), members, members, tasks, doc)
    owners = {name: t["model_flutter"] for name, t in tasks.items() if "model_flutter" in t}
    assert standalone == {}
    # one owner per configuration (two damping values), each for both angles, and it is the first to run
    assert len(owners) == 2 and all(o == {"model": "rom", "alphas_deg": [0.0, 2.0]} for o in owners.values())
    by_config: dict[str, list[str]] = {}
    for m in members:
        by_config.setdefault(m.config_sha256, []).append(m.name)
    assert set(owners) == {names[0] for names in by_config.values()}


def test_what_is_known_is_not_asked_for_and_what_no_member_runs_is_a_task():
    spec = _spec(seeds=(1, 2), vary=parse_vary(["structure.modal_damping=0.02,0.04"]))
    members = members_of(spec, load_config(None))
    sha = {m.overrides["structure.modal_damping"]: m.config_sha256 for m in members}
    # a resumed fleet: the 0.02 members are verified and kept; 0.04's speed is known from the earlier run
    doc = {"model_flutter": [{"config_sha256": sha[0.04], "model": "rom", "alpha_deg": 0.0, "flutter_speed_mps": 44.0}]}
    to_run = [m for m in members if m.overrides["structure.modal_damping"] == 0.04]
    tasks = {m.name: {} for m in members}
    standalone = assign_model_flutter(spec, FleetOptions(out_dir=Path("x")), members, to_run, tasks, doc)
    assert not any("model_flutter" in t for t in tasks.values())
    assert list(standalone) == [(sha[0.02], 0.0)]
    # and with the model's flutter speed turned off, nothing at all
    tasks = {m.name: {} for m in members}
    assert assign_model_flutter(spec, FleetOptions(out_dir=Path("x"), model_flutter=False), members, members,
                                 tasks, {"model_flutter": []}) == {}
    assert not any(tasks.values())


# ------------------------------------------------------------------------------------------------ the search


@pytest.mark.e2e
def test_a_member_computes_the_same_flutter_speed_as_tunnel_sim_flutter(tmp_path):
    spec = _spec(seeds=(1,))
    (m,) = members_of(spec, load_config(None))
    task = {"name": m.name, "seed": 1, "overrides": {}, "config_toml": m.config_toml, "config_sha256": m.config_sha256,
            "campaign_args": spec.campaign_arguments(0.0), "directory": str(tmp_path / "members" / m.name),
            "fleet_dir": str(tmp_path), "endpoint": "unix", "timeout_s": 300.0, "token": "t",
            "cancel_event": None, "heartbeat": None, "model_flutter": {"model": "rom", "alphas_deg": [0.0]}}
    out = run_member(task)
    assert out["status"] == "complete", out
    (rec,) = out["model_flutter"]
    standalone = model_flutter(m.config_toml, "rom", 0.0)
    assert rec == {"config_sha256": m.config_sha256, "model": "rom", "alpha_deg": 0.0, **standalone}
    assert rec["status"] == "found" and 40.0 < rec["flutter_speed_mps"] < 50.0
    proc = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "flutter", "--json", "--model", "rom",
                           "--alpha", "0"], capture_output=True, text=True, check=True)
    assert rec["flutter_speed_mps"] == json.loads(proc.stdout)["flutter_speed_mps"]
    assert not (tmp_path / ".model-flutter").exists() or not any((tmp_path / ".model-flutter").iterdir())


@pytest.mark.e2e
def test_a_killed_search_leaves_no_process(tmp_path):
    run = ModelFlutterRun(dump_toml(load_config(None)), "full", [0.0, 1.0, 2.0], work_dir=tmp_path / "search")
    wait_until(lambda: _flutter_searches(tmp_path), timeout_s=20, describe="the search started")
    run.kill()
    assert run.done()
    wait_until(lambda: not _flutter_searches(tmp_path), timeout_s=10, describe="no search left")
    assert len(run.records()) < 3


@pytest.mark.e2e
def test_a_member_whose_worker_dies_twice_still_leaves_the_fleet_its_flutter_speed(tmp_path):
    """The member that was to compute it never returns (its worker is killed at each start): the fleet computes
    it as a task of its own, and the result is the one ``tunnel-sim flutter`` gives."""
    out = tmp_path / "dies"
    kills: list[int] = []

    def kill_each_start(counts, eta) -> None:
        for g in guards(out):
            if g.pid not in kills and "campaign" in " ".join(g.cmdline()):
                kills.append(g.pid)
                os.kill(g.ppid(), signal.SIGKILL)

    spec = _spec(seeds=(1,))
    res = run_fleet(spec, load_config(None), FleetOptions(out_dir=out, workers=1), log=lambda m: None,
                    progress=kill_each_start)
    (m,) = res.members
    assert m["status"] == "failed" and "worker died" in m["reason"], m
    (rec,) = res.doc["model_flutter"]
    assert rec["status"] == "found"
    assert rec["flutter_speed_mps"] == model_flutter(spec.base_config_toml, "rom", 0.0)["flutter_speed_mps"]
    wait_until(lambda: not fleet_processes(out), timeout_s=10, describe="no member or search process left")


# --------------------------------------------------------------------------------------------- private folders


def test_a_unix_endpoint_is_named_but_not_created():
    endpoint, folder = free_endpoint("unix")
    assert folder is not None and not folder.exists() and folder.name.startswith("tsfleet-")
    assert endpoint == f"unixsock-stream/{folder / 'zenoh.sock'}" and len(endpoint) < 100
    assert free_endpoint("unix")[1] != folder


def _guard(folder: Path, *command: str, parent: int | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "tunnel_sim.fleet.guard", "--parent", str(parent or os.getpid()),
                             "--private-dir", str(folder), "--", *command], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def test_the_guard_creates_its_private_folder_and_removes_it_when_the_member_ends(tmp_path):
    folder = tmp_path / "private"
    probe = ("import os, stat, sys; m = os.stat(sys.argv[1]).st_mode; "
             "print(oct(stat.S_IMODE(m)), os.path.isdir(sys.argv[1])); sys.exit(7)")
    proc = _guard(folder, sys.executable, "-c", probe, str(folder))
    stdout, _ = proc.communicate(timeout=30)
    assert proc.returncode == 7  # the member's own exit status
    assert stdout.split() == ["0o700", "True"]
    assert not folder.exists()


def test_the_guard_refuses_a_private_folder_that_exists(tmp_path):
    folder = tmp_path / "taken"
    folder.mkdir()
    (folder / "someone-elses").write_text("x")
    proc = _guard(folder, sys.executable, "-c", "print('ran')")
    stdout, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "ran" not in stdout
    assert "--private-dir" in stderr and str(folder) in stderr and len(stderr.strip().splitlines()) == 1
    assert (folder / "someone-elses").exists()  # not its folder: left alone


def test_the_guard_removes_its_private_folder_when_its_parent_dies(tmp_path):
    folder = tmp_path / "orphaned"
    # a parent that starts the guard (over a long member) and is then killed
    parent = subprocess.Popen([sys.executable, "-c", (
        "import os, subprocess, sys, time\n"
        f"subprocess.Popen([sys.executable, '-m', 'tunnel_sim.fleet.guard', '--parent', str(os.getpid()), "
        f"'--private-dir', {str(folder)!r}, '--', sys.executable, '-c', 'import time; time.sleep(60)'], "
        "start_new_session=True)\n"
        "time.sleep(60)\n")])
    try:
        wait_until(folder.exists, timeout_s=20, describe="the guard created its folder")
        assert stat.S_IMODE(folder.stat().st_mode) == 0o700
        member = [p for p in psutil.process_iter(["cmdline"]) if str(folder) in " ".join(p.info["cmdline"] or [])]
        assert member
        parent.kill()
        parent.wait()
        wait_until(lambda: not folder.exists(), timeout_s=10, describe="the folder removed")
        wait_until(lambda: not any(process_alive(p) for p in member), timeout_s=10,
                   describe="the guarded member ended")
    finally:
        parent.kill()
        time.sleep(0.1)
