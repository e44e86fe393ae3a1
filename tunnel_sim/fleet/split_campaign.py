"""One campaign on several workers (``tunnel-sim campaign --workers N | --scheduler ADDR``): its angles as
fleet members, merged back into the usual campaign folder.

Each angle is a member (:class:`~tunnel_sim.fleet.spec.FleetSpec` with ``split_angles``): a whole campaign at
that one angle -- its own calibrations, then the speed sweep -- in ``OUT/angles/members/seed<N>_alpha<A>/``,
with the campaign's seed. The theory runs on the same cluster, one task per angle (flutter for both in-plane
conditions and the LCO map at that angle), merged into one data set. As soon as the last angle is flown,
while the theory's last tasks may still run, the analysis starts (:class:`_Merge`): the report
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
import shutil
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

from tunnel_sim.campaign.options import CampaignError, CampaignOptions, CampaignResult, StepOutcome
from tunnel_sim.campaign.postprocess import (AnalysisThread, WhenReady, analyse_rig, compute_theory, run_step,
                                             summary_rows, theory_lco_model, write_summary)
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
    jobs = max(1, min(jobs, os.cpu_count() or 1))
    merge: _Merge | None = None

    def start_analysis(doc: dict[str, Any]) -> None:  # every angle flown; the theory tasks may still run
        nonlocal merge
        if all(m["status"] == "complete" for m in doc["members"]):
            merge = _Merge(out, _link_recordings(out, doc["members"]), jobs, opts.theory, log)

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
            merge = _Merge(out, _link_recordings(out, fleet.members), jobs, opts.theory, log)
        result.recording = merge.recordings[0]
        _merge_outputs(opts, result, merge, fleet, log)
    finally:
        if merge is not None:
            merge.analysis.kill()  # (a no-op once it has finished)
    result.completed = True
    return result


class _Merge:
    """The merged campaign's analysis (:func:`~tunnel_sim.campaign.postprocess.analyse_rig` over every angle's
    recording, calibrated from the first), started as soon as every angle is flown, on a thread of its own
    (:class:`~tunnel_sim.campaign.postprocess.AnalysisThread`): the report identifies the dwells while the
    theory's last tasks run on the cluster, and is given the theory's folder once it is written."""

    def __init__(self, out: Path, recordings: list[Path], jobs: int, theory: bool, log: Callable[[str], None]) -> None:
        self.recordings = recordings
        self.calibrated = WhenReady()  # the calibration file, or None when it failed
        self.analysis = AnalysisThread(analyse_rig, "default", out, recordings, theory=theory, log=log,
                                       slots=threading.Semaphore(1), report_jobs=jobs,
                                       on_calibrated=lambda rig, cal: self.calibrated.set(cal))
        self.analysis.when_done(lambda: self.calibrated.set(None))  # (ended before its calibration: none)


def _link_recordings(out: Path, members: list[dict[str, Any]]) -> list[Path]:
    """Each angle's recording linked as ``OUT/recording_alpha<A>.mcap``, in the members' order."""
    recordings = []
    for m in members:
        link = out / f"recording_alpha{m['alpha_deg']:g}.mcap"
        _link(out / "angles" / m["directory"] / "recording.mcap", link)
        recordings.append(link)
    return recordings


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


def _merge_outputs(opts: CampaignOptions, result: CampaignResult, merge: _Merge, fleet: Any,
                   log: Callable[[str], None]) -> None:
    """Theory, calibrate, report over every recording, summary.json: the steps of one campaign (the calibration
    and the report already under way, :class:`_Merge`)."""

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
    merge.analysis.give_theory(out / "theory" if result.theory is not None else None)
    # the optional Rerun files, one per angle, one at a time beside the report (as the campaign does)
    with ThreadPoolExecutor(max_workers=1) as pool:
        cal = merge.calibrated.get()
        replays = pool.submit(_replays, opts, recordings, cal, log) if opts.replay else None
        analysis = merge.analysis.result()
        t_replay = time.perf_counter()
        replay_outcomes = replays.result() if replays is not None else []
        if replays is not None:
            result.timings_s["replay"] = time.perf_counter() - t_replay
    result.steps.extend(analysis.outcomes)  # calibrate, flutter, report
    result.steps.extend(replay_outcomes)
    # from the last angle flown (beside the theory's last tasks) to the report
    result.timings_s["analysis"] = merge.analysis.seconds
    rrds = [out / f"campaign_alpha{a:g}.rrd" for a in opts.plan.alphas_deg]
    if replay_outcomes and replay_outcomes[0].status == "ok":
        result.rrd = rrds[0]
    if cal is not None:
        result.calibration = cal
    if result.step_status("report:default") == "ok":
        result.report = next(iter(sorted((out / "report").glob("*.md"))), None)
    if analysis.flutter_json is not None:
        result.summary = [{"rig": "default", **row} for row in summary_rows(analysis.flutter_json, theory_data)]
    result.notes.append(f"flown as {len(recordings)} members (one per angle) on a cluster: "
                        + ", ".join(r.name for r in recordings)
                        + ("; one Rerun file per angle: " + ", ".join(r.name for r in rrds) if opts.replay else ""))
    result.timings_s.update({f"fleet_{k}": v for k, v in fleet.timings_s.items()})
    write_summary(out, result)
