"""Fleets of campaigns on Dask: the member specification and its bad input (pure), and real fleets of short ROM
members on a LocalCluster and on an external ``dask scheduler`` + ``dask worker`` on loopback: fleet.json, the
same recorded bytes whatever the cluster, --resume against the manifests, a worker killed mid-member, Ctrl-C.

The members are short ROM campaigns (one angle, 44 to 50 m/s, 12 s dwells: about 5 s each on an idle machine).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import psutil
import pytest

from daq import wire
from daq.recording.message_stream import iter_raw_messages
from tunnel_sim.campaign.plan import CampaignPlan
from tunnel_sim.cli import main as tunnel_sim_main
from tunnel_sim.config import ConfigError
from tunnel_sim.config_toml import config_from_dict, dump_toml, load_config
from tunnel_sim.fleet import FleetError, FleetOptions, FleetSpec, members_of, parse_seeds, parse_vary, run_fleet
from tunnel_sim.fleet.manifest import verify_manifest
from tunnel_sim.fleet.member import member_identity
from tunnel_sim.fleet.progress import ProgressLine
from support.terminal import Terminal
from support.dask_cluster import fleet_processes, free_port, guards, process_alive, start_external_cluster, stop_all
from support.waiting import wait_until

SHORT = ["--model", "rom", "--alphas", "0", "--speeds", "44:50:2", "--dwell", "12", "--no-theory", "--no-replay"]
PLAN = CampaignPlan(alphas_deg=(0.0,), speeds_mps=(44.0, 46.0, 48.0, 50.0), dwell_s=12.0)


def _spec(seeds=(1, 2), vary=None, **kw) -> FleetSpec:
    base = load_config(None)
    return FleetSpec(seeds=tuple(seeds), vary=vary or {}, plan=kw.pop("plan", PLAN), model="rom",
                     base_config_toml=dump_toml(base), theory=False, replay=False, **kw)


_free_port, _fleet_processes = free_port, fleet_processes


def _data(recording: Path) -> dict[str, list[bytes]]:
    """The recording's data per topic: the messages' payloads (RunInfo without its wall-clock start)."""
    out: dict[str, list[bytes]] = {}
    for topic, data, *_ in iter_raw_messages([recording]):
        if topic.endswith("/run"):
            info = wire.RunInfo.FromString(data)
            info.start_wall_time_ns = 0
            data = info.SerializeToString()
        out.setdefault(topic, []).append(data)
    return out


# ------------------------------------------------------------------------------------------------- the members


def test_seeds_parse_and_refuse_empty_or_inverted_ranges():
    assert parse_seeds("1:4") == (1, 2, 3, 4)
    assert parse_seeds("5,2,5") == (5, 2)
    for bad, says in (("", "names no seed"), ("5:1", "inverted"), ("a:b", "not integers"), ("1:2:3", "FIRST:LAST"),
                      ("-1", "[0, 2**32)"), ("0:99999999", "at most")):
        with pytest.raises(FleetError, match=re.escape(says)):
            parse_seeds(bad)


def test_members_are_the_product_of_seeds_and_vary_values():
    spec = _spec(seeds=(1, 2, 3), vary=parse_vary(["structure.modal_damping=0.02,0.04",
                                                   "planform.clamp_fraction=0.5,0.6"]))
    members = members_of(spec, load_config(None))
    assert len(members) == 3 * 2 * 2
    assert len({m.name for m in members}) == 12
    # each member's configuration carries its overrides, and only those
    cfg = load_config(None)
    for m in members:
        got = config_from_dict(tomllib.loads(m.config_toml))
        assert got.structure.modal_damping == m.overrides["structure.modal_damping"]
        assert got.planform.clamp_fraction == m.overrides["planform.clamp_fraction"]
        assert got.material == cfg.material
    assert len({m.config_sha256 for m in members}) == 4


def _config_message(tmp_path: Path, toml_text: str, capsys) -> str:
    path = tmp_path / "c.toml"
    path.write_text(toml_text)
    assert tunnel_sim_main(["config", "--config", str(path)]) == 2
    return capsys.readouterr().err.strip()


@pytest.mark.parametrize("vary, toml_text", [
    ("structure.no_such_key=1,2", "[structure]\nno_such_key = 1\n"),
    ("no_such_section.x=1", "[no_such_section]\nx = 1\n"),
    ("structure.modal_damping=0.04,-0.5", "[structure]\nmodal_damping = -0.5\n"),
    ("structure.modal_damping=0.04,lots", "[structure]\nmodal_damping = \"lots\"\n"),
    ("planform.clamp_fraction=0.5,7", "[planform]\nclamp_fraction = 7\n"),
])
def test_bad_vary_keys_and_values_fail_with_the_config_commands_message(tmp_path, capsys, vary, toml_text):
    expected = _config_message(tmp_path, toml_text, capsys)
    assert expected.startswith("tunnel-sim: configuration error:")
    t0 = time.perf_counter()
    code = tunnel_sim_main(["fleet", "--seeds", "1:2", "--vary", vary, "--out", str(tmp_path / "f")] + SHORT)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[-1] == expected
    assert not (tmp_path / "f").exists(), "nothing may start before every member is checked"
    assert time.perf_counter() - t0 < 10.0


@pytest.mark.parametrize("args, says", [
    (["--seeds", "", "--out", "F"], "names no seed"),
    (["--seeds", "9:3", "--out", "F"], "inverted"),
    (["--seeds", "1:2", "--vary", "structure.modal_damping", "--out", "F"], "KEY=V1,V2"),
    (["--seeds", "1:2", "--vary", "structure.modal_damping=0.02,,0.04", "--out", "F"], "a value is empty"),
    (["--seeds", "1:2", "--vary", "structure.modal_damping=0.02,0.02", "--out", "F"], "repeated"),
    (["--seeds", "1:2", "--vary", "structure=1", "--out", "F"], "is a table"),
    (["--seeds", "1", "--workers", "0", "--out", "F"], "--workers"),
    (["--seeds", "1", "--scheduler", "localhost:8786", "--out", "F"], "tcp://HOST:8786"),
])
def test_bad_fleet_input_is_one_line_exit_2(tmp_path, capsys, args, says):
    args = [str(tmp_path / "f") if a == "F" else a for a in args]
    assert tunnel_sim_main(["fleet"] + args + SHORT) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1] and "Traceback" not in "\n".join(err)
    assert not (tmp_path / "f").exists()


def test_an_unreachable_scheduler_is_one_line_within_seconds(tmp_path):
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "fleet", "--seeds", "1",
                           "--scheduler", f"tcp://127.0.0.1:{_free_port()}", "--out", str(tmp_path / "f")] + SHORT,
                          capture_output=True, text=True, timeout=60)
    elapsed = time.perf_counter() - t0
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "cannot be reached" in last and "Traceback" not in proc.stderr
    assert elapsed < 15.0, elapsed  # 5 s to connect, the rest the interpreter and imports


def test_an_out_holding_another_fleet_or_anything_else_is_refused(tmp_path, capsys):
    out = tmp_path / "f"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert tunnel_sim_main(["fleet", "--seeds", "1", "--out", str(out)] + SHORT) == 2
    assert "not empty and holds no fleet" in capsys.readouterr().err
    (out / "notes.txt").unlink()
    # a fleet.json of another fleet (other seeds): refused, with --resume too
    doc = {"format": "tunnel-sim-fleet/1", "identity": _spec(seeds=(7,)).identity(), "members": []}
    (out / "fleet.json").write_text(json.dumps(doc))
    for extra in ([], ["--resume"]):
        assert tunnel_sim_main(["fleet", "--seeds", "1:2", "--out", str(out)] + SHORT + extra) == 2
        assert "holds another fleet" in capsys.readouterr().err
    (out / "fleet.json").write_text("{ not json")
    assert tunnel_sim_main(["fleet", "--seeds", "1:2", "--out", str(out), "--resume"] + SHORT) == 2
    assert "cannot be read as a fleet" in capsys.readouterr().err
    assert tunnel_sim_main(["fleet", "--seeds", "1:2", "--out", str(tmp_path / "new"), "--resume"] + SHORT) == 2
    assert "nothing to resume" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------ real fleets


@pytest.fixture(scope="module")
def local_fleet(tmp_path_factory):
    """Two seeds on a LocalCluster of two workers; its status line, as a terminal received it, in
    ``status-line.txt`` beside the fleet's folder."""
    out = tmp_path_factory.mktemp("fleet") / "two-workers"
    screen = Terminal()
    result = run_fleet(_spec(), load_config(None), FleetOptions(out_dir=out, workers=2), log=lambda m: None,
                       status=ProgressLine(screen))
    (out.parent / "status-line.txt").write_bytes(screen.getvalue().encode())  # bytes: \r kept as is
    return out, result


@pytest.mark.e2e
def test_a_fleet_on_a_terminal_keeps_one_updating_status_line(local_fleet):
    out, _ = local_fleet
    text = (out.parent / "status-line.txt").read_bytes().decode()
    assert text.endswith("\n") and text.count("\n") == 1, text  # one line, ended once the fleet is over
    states = [s.rstrip() for s in text.rstrip("\n").split("\r") if s.strip()]
    assert len(states) >= 2, states  # redrawn in place as members started and finished
    assert all(s.startswith("fleet: ") and " running, " in s and " left" in s for s in states), states
    assert states[-1].startswith("fleet: 2/2 done, 0 running, 0 failed"), states
    assert any(" 1 running" in s or " 2 running" in s for s in states), states


@pytest.mark.e2e
def test_a_local_fleet_writes_every_member_and_its_results(local_fleet):
    out, result = local_fleet
    doc = json.loads((out / "fleet.json").read_text())
    assert doc["status"] == "complete" and doc["cluster"] == {"local_workers": 2}
    assert [m["seed"] for m in doc["members"]] == [1, 2]
    # the model's flutter speed, computed once for the one configuration, independently of the fleet
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record

    cfg = load_config(None)
    truth = flutter_record(build_setup(cfg), 0.0, cfg.structure.inplane_bc, cfg.structure.modal_damping, "rom",
                           (5.0, 150.0), max_frequency_hz=60.0).flutter_speed_mps
    assert len(doc["model_flutter"]) == 1
    for m in doc["members"]:
        assert m["status"] == "complete" and m["reason"] is None and m["attempts"] == 1
        assert m["wall_time_s"] > 0
        (res,) = m["results"]
        summary = json.loads((out / m["directory"] / "summary.json").read_text())
        assert res["onset_speed_mps"] == summary["summary"][0]["onset_speed_mps"]
        assert res["onset_frequency_hz"] == summary["summary"][0]["onset_frequency_hz"]
        assert res["model_flutter_speed_mps"] == pytest.approx(truth, abs=1e-6)
        assert verify_manifest(out / m["directory"], json.loads((out / m["directory"] / "manifest.json").read_text())
                               ["identity"]) is None
    # two seeds, two different flights; each on its own endpoint
    a, b = (_data(out / m["directory"] / "recording.mcap") for m in doc["members"])
    key = wire.sensor_key("default", "accelerometer")
    assert a[key] != b[key]
    eps = {json.loads((out / m["directory"] / "member.json").read_text())["endpoint"] for m in doc["members"]}
    assert len(eps) == 2 and all(e.startswith("unixsock-stream/") for e in eps)
    assert not _fleet_processes(out)


@pytest.mark.e2e
def test_one_worker_records_the_same_bytes_as_two(local_fleet, tmp_path):
    out2, _ = local_fleet
    out1 = tmp_path / "one-worker"
    run_fleet(_spec(), load_config(None), FleetOptions(out_dir=out1, workers=1, model_flutter=False), log=lambda m: None)
    for name in ("seed1", "seed2"):
        a, b = _data(out1 / "members" / name / "recording.mcap"), _data(out2 / "members" / name / "recording.mcap")
        assert a.keys() == b.keys() and len(a) >= 5
        for topic in a:
            assert a[topic] == b[topic], topic
    r1 = {m["name"]: m["results"][0]["onset_speed_mps"] for m in json.loads((out1 / "fleet.json").read_text())["members"]}
    r2 = {m["name"]: m["results"][0]["onset_speed_mps"] for m in json.loads((out2 / "fleet.json").read_text())["members"]}
    assert r1 == r2


@pytest.mark.e2e
def test_resume_keeps_verified_members_and_reruns_an_edited_one(local_fleet, tmp_path, capsys):
    src, _ = local_fleet
    out = tmp_path / "resumed"
    shutil.copytree(src, out)
    spec, base = _spec(), load_config(None)
    # nothing to do: both verified, no cluster started
    res = run_fleet(spec, base, FleetOptions(out_dir=out, resume=True, workers=1), log=lambda m: None)
    assert [m["resumed"] for m in res.members] == [True, True]
    assert "cluster_start" not in res.timings_s
    # a member edited by hand (a forged onset in its summary) is not trusted: it is run again
    forged = out / "members" / "seed2" / "summary.json"
    doc = json.loads(forged.read_text())
    doc["summary"][0]["onset_speed_mps"] = 12.0
    forged.write_text(json.dumps(doc))
    task = {"name": "seed2", "seed": 2, "overrides": {}, "config_sha256": res.members[1]["config_sha256"],
            "campaign_args": spec.campaign_arguments()}
    assert "summary.json changed" in verify_manifest(out / "members" / "seed2", member_identity(task))
    messages: list[str] = []
    res = run_fleet(spec, base, FleetOptions(out_dir=out, resume=True, workers=1), log=messages.append)
    assert [m["resumed"] for m in res.members] == [True, False]
    assert any("seed2: re-run (summary.json changed" in m for m in messages)
    seed2 = res.members[1]
    assert seed2["status"] == "complete"
    assert seed2["results"][0]["onset_speed_mps"] == json.loads((src / "fleet.json").read_text())["members"][1][
        "results"][0]["onset_speed_mps"] != 12.0
    # a file added by hand, one removed, a member never completed (no manifest), one of another member: untrusted
    task1 = dict(task, name="seed1", seed=1)
    member1 = out / "members" / "seed1"
    assert verify_manifest(member1, member_identity(task1)) is None
    (member1 / "extra.txt").write_text("x")
    assert "extra.txt is not in the manifest" in verify_manifest(member1, member_identity(task1))
    (member1 / "extra.txt").unlink()
    assert "the manifest is of another member" in verify_manifest(member1, member_identity(dict(task1, seed=3)))
    (member1 / "calibration.json").unlink()
    assert "calibration.json is missing" in verify_manifest(member1, member_identity(task1))
    (member1 / "manifest.json").unlink()
    assert "no manifest" in verify_manifest(member1, member_identity(task1))


# ---------------------------------------------------------------------------------------- an external cluster


_start_external_cluster, _stop_all, _guards = start_external_cluster, stop_all, guards


@pytest.mark.e2e
def test_an_external_cluster_retries_a_member_whose_worker_was_killed(local_fleet, tmp_path):
    """``dask scheduler`` + two ``dask worker`` on loopback, started here. The worker running seed 1 is killed
    with SIGKILL mid-member: the member's process group dies with it (its guard), the scheduler starts the
    member again on a worker, and it completes with the same recorded bytes as on the LocalCluster."""
    address, procs = _start_external_cluster(tmp_path, 2)
    out = tmp_path / "external"
    killed: dict[str, int] = {}

    def kill_mid_member(counts, eta) -> None:
        if killed:
            return
        for g in _guards(out):
            if "--seed" in g.cmdline() and g.cmdline()[g.cmdline().index("--seed") + 1] == "1":
                if (out / "members" / "seed1" / "node-default.log").exists():
                    killed["worker"], killed["guard"] = g.ppid(), g  # the Process: it knows its start time
                    os.kill(g.ppid(), signal.SIGKILL)
                    return

    try:
        res = run_fleet(_spec(), load_config(None), FleetOptions(out_dir=out, scheduler=address, model_flutter=False),
                        log=lambda m: None, progress=kill_mid_member)
        assert killed, "the member was never seen running"
        wait_until(lambda: not process_alive(killed["guard"]), timeout_s=10, describe="the killed member's group")
        seed1, seed2 = res.members
        assert seed1["status"] == "complete" and seed1["attempts"] == 2, seed1
        assert seed2["status"] == "complete" and seed2["attempts"] == 1, seed2
        assert res.doc["cluster"] == {"scheduler": address}
        ref, _ = local_fleet
        for name in ("seed1", "seed2"):
            a, b = _data(out / "members" / name / "recording.mcap"), _data(ref / "members" / name / "recording.mcap")
            assert a == b, name
        assert not _fleet_processes(out)
    finally:
        _stop_all(procs)


@pytest.mark.e2e
def test_a_member_whose_worker_dies_twice_is_marked_failed(tmp_path):
    """A LocalCluster of one worker; the worker is killed each time the member starts: after the second death
    the member is failed with the reason, and nothing of it is left running."""
    out = tmp_path / "dies"
    kills: list[int] = []

    sockets = {}

    def kill_each_start(counts, eta) -> None:
        for g in _guards(out):
            if g.pid not in kills:
                cmdline = g.cmdline()
                sockets[g.pid] = Path(cmdline[cmdline.index("--private-dir") + 1])
                kills.append(g.pid)
                os.kill(g.ppid(), signal.SIGKILL)

    res = run_fleet(_spec(seeds=(1,)), load_config(None), FleetOptions(out_dir=out, workers=1, model_flutter=False),
                    log=lambda m: None, progress=kill_each_start)
    (m,) = res.members
    # the members' private socket folders went with them (the guard removes them: the worker could not)
    assert len(sockets) == 2 and all(p.name.startswith("tsfleet-") for p in sockets.values())
    wait_until(lambda: not any(p.exists() for p in sockets.values()), timeout_s=10, describe="socket folders gone")
    assert m["status"] == "failed" and "worker died" in m["reason"], m
    assert len(kills) == 2
    wait_until(lambda: not _fleet_processes(out), timeout_s=10, describe="no member process left")
    assert json.loads((out / "fleet.json").read_text())["status"] == "failed"


# --------------------------------------------------------------------------------------------------- Ctrl-C


@pytest.mark.e2e
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_stops_every_member_and_leaves_no_process(tmp_path, sig):
    out = tmp_path / "interrupted"
    long_members = ["--model", "rom", "--alphas", "0", "--speeds", "10:50:2", "--dwell", "20", "--no-theory",
                    "--no-replay"]
    # a pytest started with SIGINT ignored (as a background job of a script) would hand that on to the fleet,
    # which would then never see the Ctrl-C: the fleet starts with Python's own SIGINT handling, as from a shell
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen([sys.executable, "-m", "tunnel_sim.cli", "fleet", "--seeds", "1:3", "--workers", "2",
                                 "--out", str(out)] + long_members, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True)
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        wait_until(lambda: len(_guards(out)) == 2 and all(
            (out / "members" / f"seed{s}" / "node-default.log").exists() for s in (1, 2)), timeout_s=90,
            interval_s=0.2, describe="two members running")
        groups = {g.pid for g in _guards(out)}
        fleet_tree = [proc.pid] + [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
        assert len(fleet_tree) >= 3  # the fleet, and its cluster's worker processes
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr.splitlines()[-1] and "Traceback" not in stderr

    def left() -> list[int]:
        pids = []
        for p in psutil.process_iter():
            try:
                if os.getpgid(p.pid) in groups or p.pid in fleet_tree:
                    pids.append(p.pid)
            except (ProcessLookupError, psutil.NoSuchProcess):
                pass
        return pids + [p.pid for p in _fleet_processes(out)]

    wait_until(lambda: not left(), timeout_s=15, describe="no tunnel, DAQ or Dask process left")
    doc = json.loads((out / "fleet.json").read_text())
    assert doc["status"] == "interrupted"
    assert {m["status"] for m in doc["members"]} <= {"cancelled", "complete"}
    assert sum(m["status"] == "cancelled" for m in doc["members"]) >= 2


def test_a_fleet_file_is_strict_json(local_fleet):
    out, _ = local_fleet
    text = (out / "fleet.json").read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))


def test_config_error_type_is_the_config_modules(tmp_path):
    with pytest.raises(ConfigError, match="structure.modal_damping"):
        members_of(_spec(vary={"structure.modal_damping": (2.0,)}), load_config(None))


@pytest.mark.e2e
def test_a_failing_member_is_marked_with_its_reason_and_the_command_exits_1(tmp_path, capsys):
    """--campaign-arg passes a flag to every member as is; one the campaign refuses fails each member, with
    the campaign's own one-line error as the reason."""
    out = tmp_path / "bad"
    code = tunnel_sim_main(["fleet", "--seeds", "1", "--workers", "1", "--no-model-flutter", "--out", str(out),
                            "--campaign-arg=--no-such-flag"] + SHORT)
    assert code == 1
    (m,) = json.loads((out / "fleet.json").read_text())["members"]
    assert m["status"] == "failed" and m["attempts"] == 1
    assert m["reason"].startswith("tunnel-sim campaign exit 2:") and "--no-such-flag" in m["reason"], m["reason"]
    assert not (out / m["directory"] / "manifest.json").exists()
    # stderr is not a terminal here: the status is plain lines, the failure a line of its own, no \r
    err = capsys.readouterr().err
    assert "\r" not in err
    assert "fleet: seed1 failed: tunnel-sim campaign exit 2" in err
    assert "fleet: 0/1 done, 0 running, 1 failed, about 0 s left" in err.splitlines()


def test_member_results_carry_predictions_when_the_analysis_made_them(tmp_path):
    from tunnel_sim.fleet.results import member_results

    summary = {"summary": [{"rig": "default", "alpha_deg": 0.0, "onset_speed_mps": 46.0, "onset_frequency_hz": 24.0},
                           {"rig": "default", "alpha_deg": 2.0, "onset_speed_mps": None, "onset_frequency_hz": None}]}
    onset = {"angles": [{"alpha_deg": 0.0, "predictions": [
        {"method": "zimmerman_weissenburger", "flutter_speed_mps": 44.5, "interval_90_mps": [43.0, 46.1],
         "lower_bound_90_mps": 43.4, "dwells_used": 4},
        {"method": "arma_jury", "flutter_speed_mps": None, "interval_90_mps": None, "lower_bound_90_mps": 40.0}]}]}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "flutter.json").write_text(json.dumps(onset))
    a0, a2 = member_results(tmp_path)
    assert a0["onset_speed_mps"] == 46.0 and a2["onset_speed_mps"] is None
    assert a0["predictions"] == [
        {"method": "zimmerman_weissenburger", "flutter_speed_mps": 44.5, "interval_90_mps": [43.0, 46.1],
         "lower_bound_90_mps": 43.4},
        {"method": "arma_jury", "flutter_speed_mps": None, "interval_90_mps": None, "lower_bound_90_mps": 40.0}]
    assert "predictions" not in a2  # no prediction there: the key is omitted, not made up
    assert member_results(tmp_path / "nowhere") == []


# ----------------------------------------------------------------------------- one campaign on several workers


@pytest.mark.slow
@pytest.mark.e2e
def test_a_campaign_on_two_workers_flies_its_angles_as_members_and_merges_them(tmp_path):
    """(slow: 20-40 s; ``pytest -m slow tests/test_fleet.py``) ``tunnel-sim campaign --workers 2``: one member per angle; the merged folder has the theory of both angles
    (the model's own flutter speed, computed here independently), one calibration, one report over both
    recordings and the onset of each angle; each angle's recording is that of a plain one-angle campaign with
    the same seed, byte for byte in its data."""
    out = tmp_path / "split"
    proc = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--workers", "2", "--out", str(out),
                           "--model", "rom", "--alphas", "0,2", "--speeds", "44:50:2", "--dwell", "12"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert [r["alpha_deg"] for r in summary["summary"]] == [0.0, 2.0]
    assert {s["name"]: s["status"] for s in summary["steps"]} == {
        "theory": "ok", "calibrate:default": "ok", "flutter:default": "ok", "report:default": "ok",
        "replay:alpha0": "ok", "replay:alpha2": "ok"}
    assert all((out / f"campaign_alpha{a}.rrd").stat().st_size > 0 for a in (0, 2))
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.theory import flutter_record

    cfg = load_config(None)
    setup = build_setup(cfg)
    for row in summary["summary"]:
        truth = flutter_record(setup, row["alpha_deg"], "zero", cfg.structure.modal_damping, "rom", (5.0, 150.0),
                               max_frequency_hz=60.0).flutter_speed_mps
        assert row["theory_zero_mps"] == pytest.approx(truth, abs=1e-6)
        assert row["onset_speed_mps"] is not None
    onset = json.loads((out / "flutter.json").read_text())
    assert [a["alpha_deg"] for a in onset["angles"]] == [0.0, 2.0]
    # the members only flew and recorded (campaign --no-analysis): the analysis is the merge's, done once
    members = sorted((out / "angles" / "members").iterdir())
    assert [m.name for m in members] == ["seed1_alpha0", "seed1_alpha2"]
    assert all((m / "recording.mcap").exists() and not (m / "report").exists() for m in members)
    assert (out / "report" / "report.md").exists() and (out / "calibration.json").exists()
    # the report, started before the theory was written and given it on its standard input, is the report of
    # the same recordings with --theory, file for file
    again_report = tmp_path / "report-after"
    subprocess.run([sys.executable, "-m", "analysis.cli", "report", str(out / "recording_alpha0.mcap"),
                    str(out / "recording_alpha2.mcap"), "--calibration", str(out / "calibration.json"),
                    "--theory", str(out / "theory"), "--out", str(again_report)], capture_output=True, check=True,
                   timeout=600)
    written = sorted(p.name for p in (out / "report").iterdir() if p.suffix in (".json", ".md"))
    lco = json.loads((out / "report" / "lco_comparison.json").read_text())["dwells"]
    assert any(d.get("theory_amplitude_at_accelerometer_over_h") is not None for d in lco)  # the theory is in
    assert written == sorted(p.name for p in again_report.iterdir() if p.suffix in (".json", ".md"))
    for name in written:
        assert (out / "report" / name).read_bytes() == (again_report / name).read_bytes(), name
    # the 2 deg member is the plain campaign at 2 deg with the same seed
    plain = tmp_path / "plain2"
    subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--out", str(plain), "--model", "rom",
                    "--alphas", "2", "--speeds", "44:50:2", "--dwell", "12", "--no-replay", "--no-theory"],
                   capture_output=True, check=True, timeout=600)
    assert _data(out / "recording_alpha2.mcap") == _data(plain / "recording.mcap")
    assert not _fleet_processes(out)
    # an output folder that holds a campaign is refused without --force
    again = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--workers", "1", "--out", str(out),
                            "--model", "rom", "--alphas", "0", "--no-replay"], capture_output=True, text=True,
                           timeout=120)
    assert again.returncode == 1 and "holds a campaign" in again.stderr


@pytest.mark.e2e
def test_the_theory_on_two_workers_gives_the_same_data_set(tmp_path):
    """``tunnel-sim theory --workers 2``: one task per angle on a LocalCluster, merged: the same theory.json as
    the data set computed in one process."""
    common = [sys.executable, "-m", "tunnel_sim.cli", "theory", "--alphas", "0,2", "--speeds", "44,46",
              "--duration", "3", "--model", "rom", "--flutter-model", "rom", "--sweep", "rom"]
    for name, extra in (("here", []), ("cluster", ["--workers", "2"])):
        proc = subprocess.run(common + ["--out", str(tmp_path / name)] + extra, capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
    here = json.loads((tmp_path / "here" / "theory.json").read_text())
    cluster = json.loads((tmp_path / "cluster" / "theory.json").read_text())
    assert [r["alpha_deg"] for r in cluster["flutter"]] == [r["alpha_deg"] for r in here["flutter"]]
    assert [r["alpha_deg"] for r in cluster["root_sweeps"]] == [0.0, 2.0]
    assert cluster == here
