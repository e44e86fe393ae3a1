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

def fail_if_asked(what):
    if rig in os.environ.get("FAKE_FAIL_" + what, "").split(","):
        print(f"{what} broken on purpose for {rig}", file=sys.stderr)
        sys.exit(3)


# FAKE_FAIL_flutter: the report's dwell analysis fails (no onset, no report); FAKE_FAIL_report: a figure
# fails after the onset document was written
fail_if_asked("flutter" if step == "report" else step)
if step == "calibrate":
    Path(args[args.index("--out") + 1]).write_text("{}")
elif step == "replay":
    Path(args[args.index("--save") + 1]).write_bytes(b"rrd")
elif step == "report":
    if "--flutter-json" in args:
        Path(args[args.index("--flutter-json") + 1]).write_text(json.dumps(
            {"angles": [{"alpha_deg": 0.0, "onset_speed_mps": 44.0, "onset_speed_uncertainty_mps": 1.0}]}))
    if "--theory-on-stdin" in args:  # the campaign hands the theory's folder over once it is written
        (marks / f"theory-line-{rig}").write_text(sys.stdin.readline())
    fail_if_asked("report")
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
    return _post_process_in(out, rigs, replay)


def _post_process_in(out: Path, rigs: tuple[str, ...], replay: bool = False, theory=None) -> tuple[CampaignResult, dict]:
    recording = out / "recording.mcap"
    recording.write_bytes(b"")  # the fake analysis does not read it
    opts = CampaignOptions(plan=CampaignPlan(alphas_deg=(0.0,), speeds_mps=(44.0,), dwell_s=10.0), out_dir=out,
                           rigs=rigs, theory=theory is not None, replay=replay)
    result = CampaignResult(out_dir=out, recording=recording, completed=True)
    postprocess.post_process(opts, result, recording, log=lambda message: None, theory=theory)
    return result, json.loads((out / "summary.json").read_text())


class _SlowTheory:
    """The theory computed beside the nodes, finished only once the report has started (so that a campaign that
    waited for the theory before its analysis would never finish it); or failing."""

    def __init__(self, marks: Path, rig: str, fail: bool = False) -> None:
        self.marks, self.rig, self.fail = marks, rig, fail

    def result(self):
        import time

        t_end = time.monotonic() + 30.0
        while not (self.marks / f"start-report-{self.rig}").exists():
            if time.monotonic() > t_end:
                raise RuntimeError("the report never started while the theory was being finished")
            time.sleep(0.01)
        if self.fail:
            raise RuntimeError("the theory broke on purpose")
        return {"flutter": [], "lco": []}


@pytest.mark.parametrize("fail", [False, True], ids=["theory", "theory-failed"])
def test_the_report_analyses_the_dwells_while_the_theory_is_finished(tmp_path, fake_analysis, monkeypatch, fail):
    from tunnel_sim.outputs import theory_outputs

    def write_theory_outputs(data, folder):
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "theory.json").write_text(json.dumps(data))

    monkeypatch.setattr(theory_outputs, "write_theory_outputs", write_theory_outputs)
    out = tmp_path / "out"
    out.mkdir()
    result, summary = _post_process_in(out, ("default",), theory=_SlowTheory(fake_analysis, "default", fail))
    assert [(s["name"], s["status"]) for s in summary["steps"]] == [
        ("theory", "failed" if fail else "ok"), ("calibrate:default", "ok"), ("flutter:default", "ok"),
        ("report:default", "ok")]
    # the report was given the theory's folder once it was written (an empty line: the report without it)
    assert (fake_analysis / "theory-line-default").read_text() == ("\n" if fail else f"{out / 'theory'}\n")
    assert (result.theory is None) == fail


def _timeline(marks: Path) -> list[tuple[str, str, float, float]]:
    rows = [line.split() for line in (marks / "timeline.txt").read_text().splitlines()]
    return [(step, rig, float(t0), float(t1)) for step, rig, t0, t1 in rows]


def test_one_report_process_gives_the_onset_and_the_report_after_the_calibration(tmp_path, fake_analysis):
    result, summary = _post_process(tmp_path, ("default",))
    out = tmp_path / "out"
    assert [(s["name"], s["status"]) for s in summary["steps"]] == [
        ("calibrate:default", "ok"), ("flutter:default", "ok"), ("report:default", "ok")]
    assert summary["failed_steps"] == []
    assert [r["onset_speed_mps"] for r in summary["summary"]] == [44.0]
    assert json.loads((out / "flutter.json").read_text())["angles"][0]["onset_speed_mps"] == 44.0
    assert result.report == out / "report" / "report.md"
    assert result.calibration == out / "calibration.json"
    times = {step: (t0, t1) for step, _, t0, t1 in _timeline(fake_analysis)}
    assert set(times) == {"calibrate", "report"}, "the dwell analysis runs once, in the report's process"
    assert times["calibrate"][1] <= times["report"][0], "the report waits for the calibration"
    args = json.loads((fake_analysis / "args-report-default").read_text())
    assert args[args.index("--flutter-json") + 1] == str(out / "flutter.json")
    # one rig: its report takes the slot a second rig would have had, for its dwells (the same results)
    assert args[args.index("--jobs") + 1] == str(postprocess.ANALYSIS_JOBS)
    steps = {s["name"]: s for s in summary["steps"]}
    assert 0.0 <= steps["flutter:default"]["seconds"] <= steps["report:default"]["seconds"] + 1.0
    assert steps["flutter:default"]["log"] == str(out / "analysis-report.log")


def test_a_failed_figure_costs_the_report_not_the_onset_and_a_stale_onset_never_counts(tmp_path, fake_analysis,
                                                                                        monkeypatch):
    monkeypatch.setenv("FAKE_FAIL_report", "rigA")
    monkeypatch.setenv("FAKE_FAIL_flutter", "rigB")
    out = tmp_path / "out"
    (out / "rigB").mkdir(parents=True)
    (out / "rigB" / "flutter.json").write_text(json.dumps({"angles": [{"alpha_deg": 0.0, "onset_speed_mps": 1.0}]}))
    result, summary = _post_process_in(out, ("rigA", "rigB"))
    assert [(s["name"], s["status"]) for s in summary["steps"]] == [
        ("calibrate:rigA", "ok"), ("flutter:rigA", "ok"), ("report:rigA", "failed"),
        ("calibrate:rigB", "ok"), ("flutter:rigB", "failed"), ("report:rigB", "failed")]
    steps = {s["name"]: s for s in summary["steps"]}
    assert "report broken on purpose" in steps["report:rigA"]["message"]
    assert "flutter broken on purpose" in steps["flutter:rigB"]["message"]
    assert [(r["rig"], r["onset_speed_mps"]) for r in summary["summary"]] == [("rigA", 44.0)]
    assert not (out / "rigB" / "flutter.json").exists(), "the earlier run's onset was not taken for this one's"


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
        ("calibrate:rigB", "ok"), ("flutter:rigB", "failed"), ("report:rigB", "failed"),
        ("calibrate:rigC", "failed"), ("flutter:rigC", "skipped"), ("report:rigC", "skipped")]
    assert summary["failed_steps"] == ["flutter:rigB", "report:rigB", "calibrate:rigC", "flutter:rigC",
                                       "report:rigC"]
    steps = {s["name"]: s for s in summary["steps"]}
    assert "broken on purpose" in steps["flutter:rigB"]["message"]
    assert steps["flutter:rigB"]["log"] == str(out / "rigB" / "analysis-report.log")
    assert steps["report:rigC"]["message"] == "needs calibrate:rigC"
    assert [r["rig"] for r in summary["summary"]] == ["rigA"]  # only the rig whose onset was found
    assert not (out / "rigB" / "report" / "report.md").exists() and not (out / "rigB" / "flutter.json").exists()
    assert not (out / "rigC" / "report").exists()
    assert result.calibration == out / "rigA" / "calibration.json"
    # as many rigs as slots or more: each report identifies its dwells in one process
    args = json.loads((fake_analysis / "args-report-rigA").read_text())
    assert args[args.index("--jobs") + 1] == "1"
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


class _InterruptedTheory(_SlowTheory):
    """Ctrl-C while the campaign collects the theory, the report already running."""

    def result(self):
        super().result()
        raise KeyboardInterrupt


def test_ctrl_c_while_the_theory_is_collected_ends_the_running_report(tmp_path, fake_analysis, monkeypatch):
    import time

    import psutil

    # the report would run for a minute (it waits for a step that never starts)
    monkeypatch.setenv("FAKE_WAIT_report_default", "never-started")
    out = tmp_path / "out"
    out.mkdir()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        _post_process_in(out, ("default",), theory=_InterruptedTheory(fake_analysis, "default"))
    assert time.monotonic() - t0 < 20.0
    script = str(tmp_path / "fake_analysis.py")
    assert not [p for p in psutil.process_iter(["cmdline"]) if script in (p.info["cmdline"] or [])
                and p.status() != psutil.STATUS_ZOMBIE]
