"""The campaign: the paper's procedure as a script (pure), and small end-to-end campaigns through real
processes on loopback Zenoh (fast clock, ROM aerodynamics to keep them short)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from daq.recording.reader import load_recording
from tunnel_sim.campaign import CampaignOptions, CampaignPlan, campaign_script, planned_dwells, run_campaign
from tunnel_sim.campaign.runner import free_tcp_endpoint
from support.waiting import PipeLines


def test_script_follows_the_papers_procedure():
    plan = CampaignPlan(alphas_deg=(0.0, 2.0), speeds_mps=(40.0, 42.0, 44.0), dwell_s=10.0)
    script = campaign_script(plan)
    times = [e["t_s"] for e in script]
    assert times == sorted(times)
    actions = [e["action"] for e in script]
    # calibrations first, tunnel off
    assert actions[:4] == ["calibrate_accelerometer", "calibrate_end", "calibrate_strain", "calibrate_end"]
    assert actions[-1] == "end_run" and script[-1]["t_s"] == pytest.approx(plan.duration_s)
    # at each angle: set the angle, then step the speed up (never down) with one dwell each, then stop
    for a in plan.alphas_deg:
        i = next(k for k, e in enumerate(script) if e["action"] == "set_alpha" and e["alpha_deg"] == a)
        speeds = []
        for e in script[i:]:
            if e["action"] == "set_speed":
                speeds.append(e["speed_mps"])
            if e["action"] == "stop":
                break
        assert speeds == list(plan.speeds_mps)
    dwells = planned_dwells(plan)
    assert len(dwells) == 6
    assert all(d.t_end_s - d.t_start_s == plan.dwell_s for d in dwells)
    sets = [e for e in script if e["action"] == "set_speed"]
    assert [d.t_start_s for d in dwells] == [e["t_s"] for e in sets]


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"speeds_mps": (44.0, 42.0)}, "increasing"),
        ({"dwell_s": 0.0}, "dwell_s"),
        ({"alphas_deg": ()}, "at least one"),
        ({"speeds_mps": (float("nan"),)}, "positive"),
    ],
)
def test_bad_plans_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(CampaignPlan(), **changes)


@pytest.mark.e2e
def test_small_campaign_finds_the_zero_angle_onset_within_a_speed_step(tmp_path):
    """Tunnel node + DAQ node as processes, calibrations, one sweep, analysis, report, .rrd; the measured
    onset at 0 deg lies within one speed step of the theory's flutter speed (same ROM physics in both).

    The tunnel's turbulence is set to 0.1 % here: at the default 0.5 % the buffeting near flutter (about
    1.5-2 h) hides the young LCO and the analysis finds the onset two steps late (measured: 46 m/s against
    43.2 m/s theory with the full lattice), the blurring the paper describes.
    """
    step = 2.0
    cfg = tmp_path / "quiet.toml"
    cfg.write_text("[tunnel.turbulence]\nintensity = 0.001\n")
    plan = CampaignPlan(alphas_deg=(0.0,), speeds_mps=(40.0, 42.0, 44.0, 46.0, 48.0, 50.0), dwell_s=25.0)
    res = run_campaign(CampaignOptions(plan=plan, out_dir=tmp_path / "out", model="rom", theory_flutter_model="rom",
                                       config=str(cfg)), log=lambda m: None)
    assert res.completed
    for path in (res.recording, res.calibration, res.theory, res.report, res.rrd):
        assert path is not None and path.exists() and path.stat().st_size > 0
    (row,) = res.summary
    theory = row["theory_zero_mps"]
    assert 40.0 < theory < 50.0
    assert row["onset_speed_mps"] is not None, row
    assert abs(row["onset_speed_mps"] - theory) <= step
    # the recording is complete: every sensor block once, no gap
    rec = load_recording(res.recording)
    (run,) = rec.runs
    assert not run.gaps
    acc = run.sensors["accelerometer"]
    assert acc.t_s.size == pytest.approx(plan.duration_s * 2000.0, rel=0.01)
    report = res.report.read_text()
    assert "Flutter onset per angle" in report
    _lco_against_truth(res, run)


def _lco_against_truth(res, run):
    """The lab's chain (accelerometer -> calibration -> integration -> LCO amplitude and frequency) against the
    simulator's truth at the sensor: the median per-cycle half peak-to-peak (the analysis's definition; near
    onset the LCO is still growing within a dwell) within 5 %, the frequency within 1 %."""
    import numpy as np

    from tunnel_sim.config import SimConfig
    from tunnel_sim.structure import load_structural_model

    out = subprocess.run([sys.executable, "-m", "analysis.cli", "lco", str(res.recording), "--calibration",
                          str(res.calibration), "--json"], capture_output=True, text=True, check=True)
    dwells = [d for d in json.loads(out.stdout)["dwells"] if d["is_lco"]]
    assert dwells, "no LCO dwell to compare"
    cfg = SimConfig()
    acc = cfg.instruments.accelerometer
    phi = load_structural_model(cfg).evaluate(np.array([[acc.x_m, acc.y_m]])).w[0]
    h = cfg.material.thickness_m
    truth = run.truth
    for d in dwells:
        sel = (truth.t_s >= d["start_s"]) & (truth.t_s <= d["end_s"])
        w = truth.q_modal[sel] @ phi / h
        w = w - w.mean()
        up = np.flatnonzero((w[:-1] < 0) & (w[1:] >= 0))  # upward zero crossings delimit the cycles
        half_p2p = np.median([0.5 * (w[i:j].max() - w[i:j].min()) for i, j in zip(up[:-1], up[1:])])
        spec = np.abs(np.fft.rfft(w * np.hanning(w.size), 16 * w.size))
        f_truth = np.fft.rfftfreq(16 * w.size, truth.sample_period_s)[np.argmax(spec)]
        assert d["amplitude_over_h"] == pytest.approx(half_p2p, rel=0.05), d
        assert d["frequency_hz"] == pytest.approx(f_truth, rel=0.01), d


@pytest.mark.e2e
def test_two_rigs_recorded_by_one_daq_through_a_router(tmp_path):
    """Distributed set-up: a router relays; two tunnel nodes and the DAQ only know the router's endpoint
    (client mode: a Zenoh router relays for clients, not between peers)."""
    router_ep = free_tcp_endpoint()
    py = sys.executable
    procs = []
    try:
        procs.append(subprocess.Popen([py, "-m", "tunnel_sim.cli", "router", "--listen", router_ep, "--duration", "120"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        out = tmp_path / "two.mcap"
        daq = subprocess.Popen([py, "-m", "daq.cli", "record", "--out", str(out), "--all-rigs", "--keep-going",
                                "--connect", router_ep, "--zenoh-mode", "client"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        procs.append(daq)
        daq_log = PipeLines(daq.stderr)
        nodes = []
        for i, rig in enumerate(("rigA", "rigB")):
            nodes.append(subprocess.Popen(
                [py, "-m", "tunnel_sim.cli", "run", "--rig", rig, "--fast", "--model", "rom", "--duration", "4",
                 "--seed", str(i), "--speed", "20", "--connect", router_ep, "--zenoh-mode", "client",
                 "--wait-subscriber", "30"],
                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
        procs += nodes
        for n in nodes:
            assert n.wait(timeout=120) == 0, n.stderr.read()
        for rig in ("rigA", "rigB"):  # --keep-going: stop the recorder once it has handled both run ends
            daq_log.wait_for(f"of rig {rig} ended at")
        daq.send_signal(2)
        assert daq.wait(timeout=60) == 0, daq_log.text()
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    runs = []
    for path in sorted(tmp_path.glob("two*.mcap")):
        runs += load_recording(path).runs
    rigs = sorted(r.rig for r in runs)
    assert rigs == ["rigA", "rigB"]
    for r in runs:
        assert not r.gaps
        assert r.sensors["strain"].t_s.size == pytest.approx(4.0 * 2000.0, rel=0.01)


@pytest.mark.e2e
def test_campaign_with_two_rigs_analyses_each_rig_on_its_own(tmp_path):
    """Two tunnel nodes (different rigs and seeds) recorded by one DAQ; the analysis is per rig."""
    plan = CampaignPlan(alphas_deg=(0.0,), speeds_mps=(44.0, 48.0, 50.0), dwell_s=15.0)
    res = run_campaign(CampaignOptions(plan=plan, out_dir=tmp_path, rigs=("rigA", "rigB"), model="rom", theory=False,
                                       replay=False), log=lambda m: None)
    assert res.completed
    assert sorted(r["rig"] for r in res.summary) == ["rigA", "rigB"]
    rec = load_recording(res.recording)
    assert sorted(r.rig for r in rec.runs) == ["rigA", "rigB"]
    for rig in ("rigA", "rigB"):
        flutter = json.loads((tmp_path / rig / "flutter.json").read_text())
        assert [a["alpha_deg"] for a in flutter["angles"]] == [0.0]
        assert (tmp_path / rig / "report" / "report.md").exists()
    # different seeds: different turbulence, so the two rigs' records differ
    a, b = (rec.run(rig=r).sensors["accelerometer"].values_v for r in ("rigA", "rigB"))
    assert a.shape == b.shape and not (a == b).all()


_FAILING_REPLAY = (
    "import runpy, sys\n"
    "if sys.argv[1:2] == ['replay']:\n"
    "    print('replay broken on purpose by the test', file=sys.stderr)\n"
    "    sys.exit(7)\n"
    "sys.argv = ['daq'] + sys.argv[1:]\n"
    "runpy.run_module('daq.cli', run_name='__main__')\n"
)


@pytest.mark.e2e
def test_a_failing_replay_keeps_the_science_and_says_so(tmp_path, monkeypatch, capsys):
    """The optional .rrd step fails on purpose: recording, calibration, theory, report and summary.json are
    complete, summary.json records which steps succeeded, one line names the failed step and its log, and
    the command's exit code is non-zero (3: only the optional step failed)."""
    from tunnel_sim.campaign import postprocess
    from tunnel_sim.cli import main

    real_py = postprocess.python_module_command

    def py(module: str) -> list[str]:
        if module == "daq.cli":
            return [sys.executable, "-c", _FAILING_REPLAY]
        return real_py(module)

    monkeypatch.setattr(postprocess, "python_module_command", py)
    out = tmp_path / "out"
    code = main(["campaign", "--alphas", "0", "--speeds", "46,50", "--dwell", "15", "--model", "rom",
                 "--out", str(out)])
    assert code == 3
    err = capsys.readouterr().err
    failed = [line for line in err.splitlines() if line.startswith("tunnel-sim campaign: step replay")]
    assert len(failed) == 1 and "failed" in failed[0] and str(out / "replay.log") in failed[0]
    for name in ("recording.mcap", "calibration.json", "flutter.json", "theory/theory.json", "report/report.md"):
        assert (out / name).stat().st_size > 0, name
    assert len(list((out / "report").glob("*.png"))) >= 4
    assert not (out / "campaign.rrd").exists()
    summary = json.loads((out / "summary.json").read_text(), parse_constant=_refuse_constant)
    status = {s["name"]: s["status"] for s in summary["steps"]}
    assert status == {"theory": "ok", "calibrate:default": "ok", "flutter:default": "ok", "report:default": "ok",
                      "replay:default": "failed"}
    assert summary["failed_steps"] == ["replay:default"]
    assert summary["summary"] and summary["summary"][0]["alpha_deg"] == 0.0
    assert "replay broken on purpose" in (out / "replay.log").read_text()


def _refuse_constant(token: str):
    raise AssertionError(f"summary.json is not strict JSON: {token}")
