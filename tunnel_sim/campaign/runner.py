"""The whole experiment in one command: tunnel node(s) + DAQ node as processes over Zenoh, then analysis.

This is an orchestration shell (processes, files, Zenoh); the procedure itself is the pure
:func:`tunnel_sim.campaign.plan.campaign_script`. Steps:

1. write the command script; start one tunnel node per rig (``tunnel-sim run --fast --script``, listening on
   a free loopback port, or on the endpoints given) and one DAQ node (``daq record``) connected to them;
2. follow the run through the tunnel-state channel (progress bar in simulation time); a node that exits with
   an error is reported with the tail of its log and the others are stopped; Ctrl-C ends the run cleanly
   (``end_run`` to the nodes, the recorder finalises its file) and says what was completed;
3. calibrate from the recording (``analysis calibrate``), compute the theory for the flown angles and speeds,
   write the report (``analysis report`` with the theory beside the experiment) and the Rerun file
   (``daq replay``), and print the summary table: flutter onset per angle, measured and predicted.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Callable

from daq.wire import strict_json
from tunnel_sim.campaign.background import BackgroundCall
from tunnel_sim.campaign.options import CampaignError, CampaignOptions, CampaignResult, StepOutcome
from tunnel_sim.campaign.plan import campaign_script, planned_dwells
from tunnel_sim.campaign.postprocess import (post_process, theory_lco_model, write_summary, compute_theory,
                                             format_summary, summary_rows)
from tunnel_sim.campaign.processes import follow_run, Processes, stop_processes, free_tcp_endpoint

__all__ = ["CampaignOptions", "CampaignResult", "CampaignError", "StepOutcome", "run_campaign", "free_tcp_endpoint",
           "summary_rows", "format_summary", "compute_theory"]


def run_campaign(opts: CampaignOptions, log: Callable[[str], None] = print) -> CampaignResult:
    """Carry out a campaign; see the module docstring.

    The steps: :func:`_prepare` the output folder and the script, :func:`_start` the nodes and the DAQ,
    :func:`follow_run` the run to its end (or a failure, or Ctrl-C), :func:`stop_processes` what still runs, then
    :func:`post_process` (theory, calibrate, flutter, report, summary, the optional .rrd).

    Raises
    ------
    CampaignError
        A node failed or hung, or the output folder is not usable (the message names it and shows its log).
        A failed post-processing step does not raise: it is recorded in ``CampaignResult.steps``.
    """
    opts = _with_config_file(opts)
    result, script_path = _prepare(opts)
    # the theory needs only the plan and the configuration: computed in its own process while the nodes fly
    theory = (BackgroundCall(compute_theory, opts.config, opts.plan.alphas_deg, opts.plan.speeds_mps,
                             opts.theory_flutter_model, theory_lco_model(opts)) if opts.theory and opts.analysis else None)
    try:
        return _fly_and_process(opts, result, script_path, theory, log)
    finally:
        if theory is not None:
            theory.cancel()


def _fly_and_process(opts: CampaignOptions, result: CampaignResult, script_path: Path,
                     theory: BackgroundCall | None, log: Callable[[str], None]) -> CampaignResult:
    """The run (start, follow, stop the nodes and the DAQ), then the post-processing."""
    t_start = time.perf_counter()
    procs = Processes(opts, result.out_dir, result.recording)
    t_reached = 0.0
    failure: str | None = None
    interrupted = False
    try:
        procs.start(script_path, log)
        failure, interrupted, t_reached = follow_run(procs, opts, log)
        failure = stop_processes(procs, opts, failure, interrupted)
    finally:
        procs.close()
    result.timings_s["run"] = time.perf_counter() - t_start
    plan = opts.plan
    done = [d for d in planned_dwells(plan) if d.t_end_s <= t_reached + 1e-6]
    if failure:
        raise CampaignError(failure + f"\ncampaign: completed {len(done)} of {len(planned_dwells(plan))} dwells "
                            f"(simulation time {t_reached:.1f} s); the recording {result.recording} holds them")
    if interrupted:
        result.notes.append(f"interrupted at simulation time {t_reached:.1f} s: {len(done)} of "
                            f"{len(planned_dwells(plan))} dwells completed; the recording is closed and valid")
        log("campaign: " + result.notes[-1])
        if not done:
            return result
    result.completed = not interrupted
    if not opts.analysis:  # fly and record only (a fleet member whose analysis is done by the merge)
        write_summary(result.out_dir, result)
        return result
    post_process(opts, result, result.recording, log, theory)
    return result


def _with_config_file(opts: CampaignOptions) -> CampaignOptions:
    """The options with the configuration as a file: a :class:`SimConfig` object is written to
    ``out_dir/config.toml`` (the nodes' processes and the theory read that file)."""
    from tunnel_sim.config import SimConfig

    if not isinstance(opts.config, SimConfig):
        return opts
    from tunnel_sim.config_toml import dump_toml

    out = Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "config.toml"
    path.write_text(dump_toml(opts.config), encoding="utf-8")
    return dataclasses.replace(opts, config=str(path))


def _prepare(opts: CampaignOptions) -> tuple[CampaignResult, Path]:
    """The output folder (refusing to overwrite a recording without ``force``), the script and the plan."""
    out = Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    recording = out / "recording.mcap"
    if recording.exists() and not opts.force:
        raise CampaignError(f"{recording} exists; use --force to overwrite it or choose another --out")
    if recording.exists():
        for old in out.glob("recording*.mcap"):
            old.unlink()
    if opts.node_listen and len(opts.rigs) > 1:
        raise CampaignError("--listen names the endpoint of a single node; with several rigs the ports are chosen")
    script_path = out / "script.json"
    script_path.write_text(strict_json.dumps(campaign_script(opts.plan), indent=1), encoding="utf-8")
    (out / "plan.json").write_text(strict_json.dumps(opts.plan.__dict__, indent=1), encoding="utf-8")
    return CampaignResult(out, recording, completed=False), script_path
