"""One campaign on several workers (``tunnel-sim campaign --workers N | --scheduler ADDR``): its angles as
fleet members, merged back into the usual campaign folder.

Each angle is a member (:class:`~tunnel_sim.fleet.spec.FleetSpec` with ``split_angles``): a whole campaign at
that one angle -- its own calibrations, then the speed sweep -- in ``OUT/angles/members/seed<N>_alpha<A>/``,
with the campaign's seed. The theory runs on the same cluster, one task per angle (flutter for both in-plane
conditions and the LCO map at that angle), merged into one data set. As soon as the last angle is flown,
while the theory's last tasks may still run, the analysis starts (:class:`_MergeAnalysis`): the report
identifies the dwells meanwhile and is given the theory's folder on its standard input once it is written
(``analysis report --theory-on-stdin``; summary.json's ``analysis`` seconds count from then, so they overlap
``run``). In ``OUT`` as for one campaign:
``theory/``, ``calibration.json`` (from the first angle's calibrations), ``report/`` (``analysis report`` over
every angle's recording, which also writes the onset per angle, ``flutter.json``; its dwells identified in as
many processes as the local workers, at most this machine's cores: ``--jobs``), ``summary.json`` (the
steps, the onset per angle beside the theory, the timings, and the recordings), and each angle's recording
linked as ``recording_alpha<A>.mcap``.

Not the same numbers as the sequential campaign: there the turbulence runs on from one angle to the next and
the instruments are calibrated once; here each angle starts from its own calibrations with the same seed.
The Rerun files are one per angle (``campaign_alpha<A>.rrd``: ``daq replay`` converts one run of one
recording), written one at a time beside the report.
"""

from __future__ import annotations

import functools
import os
import queue
import shutil
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

from daq.wire import strict_json

from tunnel_sim.campaign.options import CampaignError, CampaignOptions, CampaignResult, StepOutcome
from tunnel_sim.campaign.postprocess import run_step, theory_lco_model, write_summary, compute_theory, summary_rows
from tunnel_sim.campaign.processes import python_module_command, run_checked
from tunnel_sim.config import SimConfig
from tunnel_sim.config_toml import dump_toml, load_config
from tunnel_sim.fleet.cluster_map import merge_theory
from tunnel_sim.fleet.runner import FleetOptions, run_fleet
from tunnel_sim.fleet.spec import FleetSpec

__all__ = ["run_split_campaign", "merge_theory"]


def _link(src: Path, dst: Path) -> None:
    dst.unlink(missing_ok=True)
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


def run_split_campaign(opts: CampaignOptions, workers: int | None = None, scheduler: str | None = None,
                       log: Callable[[str], None] = print) -> CampaignResult:
    """Fly ``opts`` with its angles as members on a cluster and merge them (see the module docstring).

    Raises
    ------
    CampaignError
        An angle's member failed (its reason), the output folder holds a campaign (without ``force``), or the
        options ask for what a split campaign cannot do (several rigs, ``--listen``).
    """
    from tunnel_sim.fleet.spec import FleetError

    if len(opts.rigs) != 1 or opts.node_listen:
        raise CampaignError("--workers/--scheduler fly one rig on endpoints of their own: no --rigs list, no --listen")
    out = Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if (out / "summary.json").exists() or (out / "angles").exists():
        if not opts.force:
            raise CampaignError(f"{out} holds a campaign; use --force to overwrite it or choose another --out")
        shutil.rmtree(out / "angles", ignore_errors=True)
    base = opts.config if isinstance(opts.config, SimConfig) else load_config(opts.config)
    plan = opts.plan
    extra = ["--no-analysis"] + ([] if opts.fast else ["--realtime"])  # the merge analyses every angle at once
    spec = FleetSpec(seeds=(opts.seed,), plan=plan, model=opts.model, base_config_toml=dump_toml(base),
                     theory=False, replay=False, split_angles=True, campaign_args=tuple(extra))
    side = {}
    if opts.theory:
        for a in plan.alphas_deg:  # the configuration itself (picklable), not a path a remote worker may not see
            side[f"theory-alpha{a:g}"] = (compute_theory, (base, (a,), plan.speeds_mps, opts.theory_flutter_model,
                                                          theory_lco_model(opts)))
    result = CampaignResult(out, out / "recording.mcap", completed=False)
    # the dwells of every angle identified on this machine's cores at once (the members are over by then)
    jobs = (workers or os.cpu_count() or 1) if scheduler is None else (os.cpu_count() or 1)
    merge: _MergeAnalysis | None = None

    def start_analysis(doc: dict[str, Any]) -> None:  # every angle flown; the theory tasks may still run
        nonlocal merge
        if all(m["status"] == "complete" for m in doc["members"]):
            merge = _MergeAnalysis(out, _link_recordings(out, doc["members"]), max(1, min(jobs, os.cpu_count() or 1)),
                                   log)

    t0 = time.perf_counter()
    try:
        try:
            fleet = run_fleet(spec, base, FleetOptions(out_dir=out / "angles", workers=workers, scheduler=scheduler,
                                                       member_timeout_s=opts.node_timeout_s, model_flutter=False),
                              log=log, side_tasks=side, on_members_done=start_analysis)
        except FleetError as exc:
            raise CampaignError(str(exc)) from None
        result.timings_s["run"] = time.perf_counter() - t0
        failed = [m for m in fleet.members if m["status"] != "complete"]
        if failed:
            raise CampaignError("; ".join(f"angle {m['alpha_deg']:g} deg: {m['reason']}" for m in failed))
        if merge is None:  # (the hook is not called when there was nothing to run)
            merge = _MergeAnalysis(out, _link_recordings(out, fleet.members), max(1, min(jobs, os.cpu_count() or 1)),
                                   log)
        result.recording = merge.recordings[0]
        _merge_outputs(opts, result, merge, fleet, log)
    finally:
        if merge is not None:
            merge.kill()  # (a no-op once it has finished)
    result.completed = True
    return result


def _link_recordings(out: Path, members: list[dict[str, Any]]) -> list[Path]:
    """Each angle's recording linked as ``OUT/recording_alpha<A>.mcap``, in the members' order."""
    recordings = []
    for m in members:
        link = out / f"recording_alpha{m['alpha_deg']:g}.mcap"
        _link(out / "angles" / m["directory"] / "recording.mcap", link)
        recordings.append(link)
    return recordings


class _MergeAnalysis:
    """The merged campaign's ``analysis calibrate`` (from the first angle's recording) and ``analysis report``
    over every angle's recording, started on a thread of their own as soon as every angle is flown: the report
    identifies the dwells while the theory tasks finish on the cluster, and reads the theory's folder on its
    standard input when it needs it (``--theory-on-stdin``; :meth:`give_theory`)."""

    def __init__(self, out: Path, recordings: list[Path], jobs: int, log: Callable[[str], None]) -> None:
        self.out, self.recordings, self.jobs, self.log = out, recordings, jobs, log
        self.calibration = out / "calibration.json"
        self.onset = out / "flutter.json"
        self.report_log = out / "analysis-report.log"
        self._theory: queue.Queue[Path | None] = queue.Queue(maxsize=1)
        self._calibrated = threading.Event()
        self._procs: list[subprocess.Popen] = []
        self._killed = False
        self.calibrate_outcome: StepOutcome | None = None
        self.report_outcome: StepOutcome | None = None
        self.t_start = time.perf_counter()
        self.seconds = 0.0
        self._thread = threading.Thread(target=self._run, name="split-campaign-analysis", daemon=True)
        self._thread.start()

    def _started(self, proc: subprocess.Popen) -> None:
        self._procs.append(proc)
        if self._killed:
            proc.kill()

    def _run(self) -> None:
        analysis = python_module_command("analysis.cli")
        cal_log = self.out / "analysis-calibrate.log"
        try:
            self.calibrate_outcome, _ = run_step("calibrate:default", lambda: run_checked(
                analysis + ["calibrate", str(self.recordings[0]), "--out", str(self.calibration)], cal_log,
                "analysis calibrate", started=self._started), self.log, log_path=cal_log)
        finally:
            self._calibrated.set()
        missing = [] if self.calibrate_outcome.status == "ok" else ["calibrate:default"]
        self.onset.unlink(missing_ok=True)
        cmd = analysis + ["report", *map(str, self.recordings), "--calibration", str(self.calibration), "--out",
                          str(self.out / "report"), "--flutter-json", str(self.onset), "--jobs", str(self.jobs),
                          "--theory-on-stdin"]

        def theory_line() -> str:
            folder = self._theory.get()
            return "" if folder is None else str(folder)

        self.report_outcome, _ = run_step("report:default", lambda: run_checked(
            cmd, self.report_log, "analysis report", stdin_line=theory_line, started=self._started), self.log,
            log_path=self.report_log, missing=missing)
        self.seconds = time.perf_counter() - self.t_start

    def give_theory(self, folder: Path | None) -> None:
        """The theory's folder for the report (None: the report is written without the theory)."""
        self._theory.put(folder)

    def wait_calibrated(self) -> StepOutcome:
        self._calibrated.wait()
        assert self.calibrate_outcome is not None
        return self.calibrate_outcome

    def wait_report(self) -> StepOutcome:
        self._thread.join()
        assert self.report_outcome is not None
        return self.report_outcome

    def kill(self) -> None:
        """End its processes now (an interrupted or failed merge); a no-op once they have ended."""
        self._killed = True
        for proc in self._procs:
            if proc.poll() is None:
                proc.kill()
        if self._theory.empty():
            try:
                self._theory.put_nowait(None)
            except queue.Full:
                pass


def _replays(opts: CampaignOptions, recordings: list[Path], calibration: Path | None,
             log: Callable[[str], None]) -> list[StepOutcome]:
    """``daq replay`` of each angle's recording into ``campaign_alpha<A>.rrd`` (optional steps)."""
    from tunnel_sim.campaign.processes import run_id_of

    out = Path(opts.out_dir)
    outcomes = []
    for a, rec in zip(opts.plan.alphas_deg, recordings):
        rrd, replay_log = out / f"campaign_alpha{a:g}.rrd", out / f"replay_alpha{a:g}.log"
        cmd = python_module_command("daq.cli") + ["replay", str(rec), "--save", str(rrd), "--force", "--run",
                                                  run_id_of(opts.rigs[0], opts.seed)]
        if calibration is not None:
            cmd += ["--calibration", str(calibration)]
        what = f"daq replay ({a:g} deg)"
        outcome, _ = run_step(f"replay:alpha{a:g}", functools.partial(run_checked, cmd, replay_log, what), log,
                               log_path=replay_log, optional=True)
        outcomes.append(outcome)
    return outcomes


def _merge_outputs(opts: CampaignOptions, result: CampaignResult, merge: _MergeAnalysis, fleet: Any,
                   log: Callable[[str], None]) -> None:
    """Theory, calibrate, report over every recording, summary.json: the steps of one campaign (the calibration
    and the report already under way, :class:`_MergeAnalysis`)."""

    from tunnel_sim.outputs.theory_outputs import write_theory_outputs

    out = result.out_dir
    recordings = merge.recordings
    t0 = time.perf_counter()
    theory_data = None
    if opts.theory:
        def theory_step() -> Any:
            parts = []
            for a in opts.plan.alphas_deg:
                status, value = fleet.side_results.get(f"theory-alpha{a:g}", ("error", "not computed"))
                if status != "ok":
                    raise CampaignError(f"the theory at {a:g} deg failed: {value}")
                parts.append(value)
            data = merge_theory(parts)
            write_theory_outputs(data, out / "theory")
            return data

        outcome, theory_data = run_step("theory", theory_step, log)
        result.steps.append(outcome)
        if theory_data is not None:
            result.theory = out / "theory" / "theory.json"
    result.timings_s["theory"] = time.perf_counter() - t0
    merge.give_theory(out / "theory" if result.theory is not None else None)
    cal = merge.calibration
    # the optional Rerun files, one per angle, one at a time beside the report (as the campaign does)
    with ThreadPoolExecutor(max_workers=1) as pool:
        outcome = merge.wait_calibrated()
        result.steps.append(outcome)
        missing = [] if outcome.status == "ok" else ["calibrate:default"]
        replays = pool.submit(_replays, opts, recordings, cal if not missing else None, log) if opts.replay else None
        report = merge.wait_report()
        t_replay = time.perf_counter()
        replay_outcomes = replays.result() if replays is not None else []
        if replays is not None:
            result.timings_s["replay"] = time.perf_counter() - t_replay
    flutter_json = None
    try:
        flutter_json = strict_json.load_file(merge.onset, "flutter onset document")
        result.steps.append(StepOutcome("flutter:default", "ok", report.seconds, "", str(merge.report_log)))
    except (OSError, ValueError):
        result.steps.append(StepOutcome("flutter:default", "failed" if report.status != "skipped" else "skipped",
                                        report.seconds, report.message or "no onset document",
                                        str(merge.report_log)))
    result.steps.append(report)
    result.steps.extend(replay_outcomes)
    # from the last angle flown (beside the theory's last tasks) to the report
    result.timings_s["analysis"] = merge.seconds
    rrds = [out / f"campaign_alpha{a:g}.rrd" for a in opts.plan.alphas_deg]
    if replay_outcomes and replay_outcomes[0].status == "ok":
        result.rrd = rrds[0]
    if outcome.status == "ok":
        result.calibration = cal
    if report.status == "ok":
        result.report = next(iter(sorted((out / "report").glob("*.md"))), None)
    if flutter_json is not None:
        result.summary = [{"rig": "default", **row} for row in summary_rows(flutter_json, theory_data)]
    result.notes.append(f"flown as {len(recordings)} members (one per angle) on a cluster: "
                        + ", ".join(r.name for r in recordings)
                        + ("; one Rerun file per angle: " + ", ".join(r.name for r in rrds) if opts.replay else ""))
    result.timings_s.update({f"fleet_{k}": v for k, v in fleet.timings_s.items()})
    write_summary(out, result)
