"""The campaign's analysis phase: steps run side by side (at most ANALYSIS_JOBS processes), each failure isolated,
and summary.json's steps in the sequential order whatever order they finished in.

The analysis command line is replaced by a small script (the real one is exercised by the e2e campaign tests):
it logs when it runs, fails where a test asks it to, and can wait until another step has started.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from tunnel_sim.campaign import postprocess
from tunnel_sim.campaign.options import CampaignOptions, CampaignResult
from tunnel_sim.campaign.plan import CampaignPlan

FAKE_ANALYSIS = r'''
import atexit, json, os, sys, time
from pathlib import Path
step, args = sys.argv[1], sys.argv[2:]
rig = args[args.index("--rig") + 1] if "--rig" in args else args[args.index("--run") + 1].split("-")[1]
marks = Path(os.environ["FAKE_MARKS"])
(marks / f"args-{step}-{rig}").write_text(json.dumps(args))
t_start = time.time()  # before the mark: whoever sees the mark sees a step that had started by then
(marks / f"start-{step}-{rig}").touch()


def log_interval():  # also when the step fails (sys.exit)
    with open(marks / "timeline.txt", "a") as fh:
        fh.write(f"{step} {rig} {t_start!r} {time.time()!r}\n")


atexit.register(log_interval)
wait_for = os.environ.get("FAKE_WAIT_" + step + "_" + rig)
if wait_for:  # run only alongside that step: it must start while this one runs
    t_end = time.monotonic() + 60.0
    while not (marks / f"start-{wait_for}").exists():
        if time.monotonic() > t_end:
            print(f"{wait_for} never started while {step} ran", file=sys.stderr)
            sys.exit(5)
        time.sleep(0.01)
if rig in os.environ.get("FAKE_FAIL_" + step, "").split(","):
    print(f"{step} broken on purpose for {rig}", file=sys.stderr)
    sys.exit(3)
if step == "calibrate":
    Path(args[args.index("--out") + 1]).write_text("{}")
elif step == "flutter":
    print(json.dumps({"angles": [{"alpha_deg": 0.0, "onset_speed_mps": 44.0, "onset_speed_uncertainty_mps": 1.0}]}))
elif step == "replay":
    Path(args[args.index("--save") + 1]).write_bytes(b"rrd")
elif step == "report":
    out = Path(args[args.index("--out") + 1])
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text("# report\n")
'''


@pytest.fixture()
def fake_analysis(tmp_path, monkeypatch):
    script = tmp_path / "fake_analysis.py"
    script.write_text(FAKE_ANALYSIS)
    marks = tmp_path / "marks"
    marks.mkdir()
    monkeypatch.setenv("FAKE_MARKS", str(marks))
    real = postprocess.python_module_command

    def command(module: str) -> list[str]:
        return [sys.executable, str(script)] if module in ("analysis.cli", "daq.cli") else real(module)

    monkeypatch.setattr(postprocess, "python_module_command", command)
    return marks


def _post_process(tmp_path: Path, rigs: tuple[str, ...], replay: bool = False) -> tuple[CampaignResult, dict]:
    out = tmp_path / "out"
    out.mkdir()
    recording = out / "recording.mcap"
    recording.write_bytes(b"")  # the fake analysis does not read it
    opts = CampaignOptions(plan=CampaignPlan(alphas_deg=(0.0,), speeds_mps=(44.0,), dwell_s=10.0), out_dir=out,
                           rigs=rigs, theory=False, replay=replay)
    result = CampaignResult(out_dir=out, recording=recording, completed=True)
    postprocess._post_process(opts, result, recording, log=lambda message: None)
    return result, json.loads((out / "summary.json").read_text())


def _timeline(marks: Path) -> list[tuple[str, str, float, float]]:
    rows = [line.split() for line in (marks / "timeline.txt").read_text().splitlines()]
    return [(step, rig, float(t0), float(t1)) for step, rig, t0, t1 in rows]


def test_flutter_and_report_of_a_rig_run_side_by_side(tmp_path, fake_analysis, monkeypatch):
    # flutter and report each exit with an error unless the other starts while it runs
    monkeypatch.setenv("FAKE_WAIT_flutter_default", "report-default")
    monkeypatch.setenv("FAKE_WAIT_report_default", "flutter-default")
    result, summary = _post_process(tmp_path, ("default",))
    assert [(s["name"], s["status"]) for s in summary["steps"]] == [
        ("calibrate:default", "ok"), ("flutter:default", "ok"), ("report:default", "ok")]
    assert summary["failed_steps"] == []
    assert [r["onset_speed_mps"] for r in summary["summary"]] == [44.0]
    assert result.report == tmp_path / "out" / "report" / "report.md"
    assert result.calibration == tmp_path / "out" / "calibration.json"
    times = {step: (t0, t1) for step, _, t0, t1 in _timeline(fake_analysis)}
    assert set(times) == {"calibrate", "flutter", "report"}
    assert times["calibrate"][1] <= min(times["flutter"][0], times["report"][0]), "both wait for the calibration"


def test_failures_stay_isolated_and_steps_keep_the_sequential_order(tmp_path, fake_analysis, monkeypatch):
    monkeypatch.setenv("FAKE_FAIL_calibrate", "rigC")
    monkeypatch.setenv("FAKE_FAIL_flutter", "rigB")
    # rigB's and rigC's calibrations each wait until the other has started: they run at the same time, and
    # rigC's fails while rigB's is still running (the steps finish out of order)
    monkeypatch.setenv("FAKE_WAIT_calibrate_rigB", "calibrate-rigC")
    monkeypatch.setenv("FAKE_WAIT_calibrate_rigC", "calibrate-rigB")
    result, summary = _post_process(tmp_path, ("rigA", "rigB", "rigC"))
    out = tmp_path / "out"
    assert [(s["name"], s["status"]) for s in summary["steps"]] == [
        ("calibrate:rigA", "ok"), ("flutter:rigA", "ok"), ("report:rigA", "ok"),
        ("calibrate:rigB", "ok"), ("flutter:rigB", "failed"), ("report:rigB", "ok"),
        ("calibrate:rigC", "failed"), ("flutter:rigC", "skipped"), ("report:rigC", "skipped")]
    assert summary["failed_steps"] == ["flutter:rigB", "calibrate:rigC", "flutter:rigC", "report:rigC"]
    steps = {s["name"]: s for s in summary["steps"]}
    assert "broken on purpose" in steps["flutter:rigB"]["message"]
    assert steps["flutter:rigB"]["log"] == str(out / "rigB" / "analysis-flutter.log")
    assert steps["report:rigC"]["message"] == "needs calibrate:rigC"
    assert [r["rig"] for r in summary["summary"]] == ["rigA"]  # only the rig whose onset was found
    assert (out / "rigB" / "report" / "report.md").exists() and not (out / "rigB" / "flutter.json").exists()
    assert not (out / "rigC" / "report").exists()
    assert result.calibration == out / "rigA" / "calibration.json"
    # never more than ANALYSIS_JOBS analysis processes at once
    intervals = [(t0, t1) for _, _, t0, t1 in _timeline(fake_analysis)]
    most = max(sum(1 for a0, a1 in intervals if a0 <= t < a1) for t, _ in intervals)
    assert 2 <= most <= postprocess.ANALYSIS_JOBS


def test_the_replay_runs_beside_the_analysis_once_its_rig_is_calibrated(tmp_path, fake_analysis, monkeypatch):
    # rigA's replay and report each exit with an error unless the other starts while it runs; rigB's
    # calibration fails, so its replay runs without a calibration (its flutter and report are skipped)
    monkeypatch.setenv("FAKE_WAIT_replay_rigA", "report-rigA")
    monkeypatch.setenv("FAKE_WAIT_report_rigA", "replay-rigA")
    monkeypatch.setenv("FAKE_FAIL_calibrate", "rigB")
    result, summary = _post_process(tmp_path, ("rigA", "rigB"), replay=True)
    out = tmp_path / "out"
    assert [(s["name"], s["status"]) for s in summary["steps"]] == [
        ("calibrate:rigA", "ok"), ("flutter:rigA", "ok"), ("report:rigA", "ok"),
        ("calibrate:rigB", "failed"), ("flutter:rigB", "skipped"), ("report:rigB", "skipped"),
        ("replay:rigA", "ok"), ("replay:rigB", "ok")]
    assert summary["failed_steps"] == ["calibrate:rigB", "flutter:rigB", "report:rigB"]
    assert result.rrd == out / "rigA" / "campaign.rrd" and result.rrd.read_bytes() == b"rrd"
    times = {(step, rig): (t0, t1) for step, rig, t0, t1 in _timeline(fake_analysis)}
    assert times[("calibrate", "rigA")][1] <= times[("replay", "rigA")][0], "the replay waits for its calibration"
    assert times[("replay", "rigA")][0] < times[("report", "rigA")][1], "and runs beside the report"
    args_a = json.loads((fake_analysis / "args-replay-rigA").read_text())
    args_b = json.loads((fake_analysis / "args-replay-rigB").read_text())
    assert args_a[args_a.index("--calibration") + 1] == str(out / "rigA" / "calibration.json")
    assert "--calibration" not in args_b
    assert "replay" in summary["timings_s"] and summary["timings_s"]["replay"] >= 0.0
