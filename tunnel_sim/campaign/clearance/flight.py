"""The clearance campaign (``tunnel-sim campaign --clearance``): the loop around :func:`.planner.next_action`.

An orchestration shell. Steps:

1. start the tunnel node in lockstep (``tunnel-sim run --fast --lockstep``, its script holding only the
   calibrations: piston and static load with the tunnel off, as in the paper's plan) and the DAQ node, which
   records the whole campaign into the one ``recording.mcap``; open the campaign's own link to the node
   (:class:`.link.NodeLink`) and the analysis process (:class:`.analyst.ServicePredictor`);
2. let the node fly the calibrations, write their record and calibrate from it;
3. per angle: set the angle; then until the plan says stop: ask :func:`.planner.next_action` (dwells flown +
   the latest predictions), command the speed (or nothing, for an extension), let the node fly the dwell
   (``run_until``), write the dwell's record, identify it and predict from all the angle's dwells; stop the
   tunnel and let the fan spin down;
4. end the run; write ``clearance.json`` (the plan table: every decision, its reason, what the dwell gave);
5. the usual post-processing (theory for the flown speeds, ``analysis calibrate``, ``analysis report``, the
   optional .rrd), and the plan table appended to the report.

Commands are sent only while the node is held, so the run is as reproducible as a scripted one: the same seed,
configuration and predictions give the same recording.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any, Callable

from daq.wire import strict_json
from tunnel_sim.campaign.clearance.analyst import Predictor, PredictorError, ServicePredictor, method_predictions
from tunnel_sim.campaign.clearance.link import CHANNELS, NodeLink
from tunnel_sim.campaign.clearance.planner import ClearancePlanConfig, FlownDwell, next_action
from tunnel_sim.campaign.clearance.settings import clearance_config_to_dict
from tunnel_sim.campaign.options import CampaignError, CampaignOptions, CampaignResult
from tunnel_sim.campaign.plan import campaign_script
from tunnel_sim.campaign.postprocess import post_process
from tunnel_sim.campaign.processes import check_processes, Processes, stop_processes

__all__ = ["run_clearance_campaign", "fly_clearance", "plan_table_markdown"]

_PLAN_FILE = "clearance.json"
_RECORDS_DIR = "clearance"


def _calibration_script(opts: CampaignOptions) -> list[dict[str, Any]]:
    """The calibrations of the paper's procedure (everything before the first angle), as the node's script."""
    end = opts.plan.calibration_end_s
    return [e for e in campaign_script(opts.plan) if e["t_s"] < end - 1e-9]


def _decision_row(alpha: float, index: int, decision, t_s: float) -> dict[str, Any]:
    return {"alpha_deg": alpha, "step": index, "action": decision.action, "speed_mps": decision.speed_mps,
            "dwell_s": decision.dwell_s, "reason": decision.reason, "predicted_mps": decision.predicted_mps,
            "method": decision.method, "lower_bound_mps": decision.lower_bound_mps, "cap_mps": decision.cap_mps,
            "margin": decision.margin, "t_start_s": t_s}


def fly_clearance(opts: CampaignOptions, cfg: ClearancePlanConfig, link: NodeLink, predictor: Predictor,
                  log: Callable[[str], None], speed_max_mps: float = math.inf,
                  alive: Callable[[], str | None] | None = None,
                  doc: dict[str, Any] | None = None) -> dict[str, Any]:
    """Steps 2-4 of the module docstring on a started lockstep node; returns the plan document.

    ``doc`` (optional) is filled as the plan goes, so that a caller keeps what was flown when the run fails or
    is interrupted.

    Raises
    ------
    CampaignError
        The node refused a command, died, or the link lost samples; the analysis process died.
    """
    plan = opts.plan
    records = Path(opts.out_dir) / _RECORDS_DIR
    doc = {} if doc is None else doc
    doc.update({"config": clearance_config_to_dict(cfg), "channels": list(CHANNELS), "angles": []})
    t = plan.calibration_end_s
    log(f"clearance: calibrations (piston, static load) until {t:g} s simulated ...")
    link.run_until(t, alive=alive)
    link.write_record(0.0, t, records / "calibration.npz")
    doc["calibration"] = predictor.calibrate(records / "calibration.npz")
    link.forget_before(t)
    for i, alpha in enumerate(plan.alphas_deg):
        link.command("set_alpha", alpha_deg=float(alpha))
        angle: dict[str, Any] = {"alpha_deg": float(alpha), "t_start_s": t, "rows": []}
        doc["angles"].append(angle)
        dwells: list[FlownDwell] = []
        starts: list[float] = []
        predictions: list[dict[str, Any]] = []
        running = False
        while True:
            decision = next_action(cfg, dwells, method_predictions(predictions), speed_max_mps)
            row = _decision_row(float(alpha), len(angle["rows"]) + 1, decision, t)
            angle["rows"].append(row)
            log(f"clearance: alpha {alpha:g} deg, {decision.action}"
                f"{'' if decision.speed_mps is None else f' {decision.speed_mps:g} m/s for {decision.dwell_s:.0f} s'}"
                f": {decision.reason}")
            if decision.action == "stop":
                angle["stop_reason"] = decision.reason
                break
            if decision.action == "dwell":
                link.command("set_speed", speed_mps=float(decision.speed_mps))  # type: ignore[arg-type]
                if not running:
                    link.command("start")
                    running = True
                starts.append(t)
                dwells.append(FlownDwell(float(decision.speed_mps), decision.dwell_s))  # type: ignore[arg-type]
            else:  # extend the last dwell
                last = dwells[-1]
                dwells[-1] = FlownDwell(last.speed_mps, last.duration_s + decision.dwell_s, last.extensions + 1)
            t += decision.dwell_s
            link.run_until(t, alive=alive)
            key = f"a{i}-d{len(dwells):02d}"
            path = records / f"{key}.npz"
            link.write_record(starts[-1], t, path)
            row["t_end_s"] = t
            row["record"] = str(path.relative_to(opts.out_dir))
            try:
                ident = predictor.identify(path, key)
                row["identified"] = ident.get("identification")
                row["settled_s"] = ident.get("settled_s")
            except PredictorError as exc:
                row["identification_error"] = str(exc)
                log(f"clearance: the dwell at {dwells[-1].speed_mps:g} m/s was not identified: {exc}")
            try:
                predictions = predictor.predict(float(alpha))
            except PredictorError as exc:
                predictions = []
                row["prediction_error"] = str(exc)
            row["predictions"] = predictions
            link.forget_before(starts[-1])
        if running:
            link.command("stop")
        angle["t_stop_s"] = t
        angle["simulated_s"] = t - angle["t_start_s"]
        angle["dwells"] = [dataclasses.asdict(d) for d in dwells]
        angle["final_predictions"] = predictions
        t += plan.spin_down_s
        link.run_until(t, alive=alive)
    t += plan.settle_s
    link.run_until(t, alive=alive)
    link.command("end_run")
    doc["end_s"] = t
    return doc


def _fmt(x: Any, spec: str = ".2f") -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def plan_table_markdown(doc: dict[str, Any]) -> str:
    """The plan table for the report: which speeds were flown and why, per angle."""
    lines = ["## Clearance plan", "",
             "Flown by `tunnel-sim campaign --clearance`: after each dwell the modes were identified (both "
             "channels) and the flutter speed predicted; the next speed was chosen from the predictions alone "
             f"(the plan does not know the model's flutter speed). Parameters and every prediction: `{_PLAN_FILE}`.",
             ""]
    for angle in doc.get("angles", []):
        minutes = angle.get("simulated_s", 0.0) / 60.0
        lines += [f"### alpha = {angle['alpha_deg']:g} deg ({minutes:.1f} simulated minutes)", "",
                  "| # | action | speed m/s | dwell s | predicted U_f m/s (method) | 90 % lower bound | cap | margin "
                  "| reason |", "|---|---|---|---|---|---|---|---|---|"]
        for r in angle.get("rows", []):
            method = f" ({r['method']})" if r.get("method") else ""
            margin = None if r.get("margin") is None else 100.0 * r["margin"]
            reason = str(r.get("reason", "")).replace("|", "/")
            if r.get("identification_error"):
                reason += f" — not identified: {r['identification_error']}"
            lines.append(f"| {r['step']} | {r['action']} | {_fmt(r.get('speed_mps'), 'g')} | "
                         f"{_fmt(r.get('dwell_s'), '.0f') if r['action'] != 'stop' else '–'} | "
                         f"{_fmt(r.get('predicted_mps'))}{method} | {_fmt(r.get('lower_bound_mps'))} | "
                         f"{_fmt(r.get('cap_mps'))} | {_fmt(margin, '.1f')}{' %' if margin is not None else ''} | "
                         f"{reason} |")
        finals = angle.get("final_predictions") or []
        if finals:
            lines += ["", "Final predictions:", "", "| method | U_f m/s | 90 % interval | 90 % lower bound | note |",
                      "|---|---|---|---|---|"]
            for p in finals:
                iv = p.get("interval_90_mps")
                lines.append(f"| {p.get('method')} | {_fmt(p.get('flutter_speed_mps'))} | "
                             f"{'–' if not iv else f'[{iv[0]:.2f}, {iv[1]:.2f}]'} | "
                             f"{_fmt(p.get('lower_bound_90_mps'))} | {str(p.get('note', '')).replace('|', '/')} |")
        lines.append("")
    return "\n".join(lines) + "\n"


def _prepare(opts: CampaignOptions) -> tuple[CampaignResult, Path]:
    out = Path(opts.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    recording = out / "recording.mcap"
    if recording.exists() and not opts.force:
        raise CampaignError(f"{recording} exists; use --force to overwrite it or choose another --out")
    for old in out.glob("recording*.mcap"):
        old.unlink()
    if len(opts.rigs) != 1:
        raise CampaignError("the clearance plan flies one rig (give one --rigs name)")
    if not opts.fast:
        raise CampaignError("the clearance plan runs the node on the fast clock in lockstep (drop --realtime)")
    script_path = out / "script.json"
    script_path.write_text(strict_json.dumps(_calibration_script(opts), indent=1), encoding="utf-8")
    return CampaignResult(out, recording, completed=False), script_path


def run_clearance_campaign(opts: CampaignOptions, cfg: ClearancePlanConfig, log: Callable[[str], None] = print,
                           predictor: Predictor | None = None) -> CampaignResult:
    """Carry out a clearance campaign (see the module docstring); ``predictor`` defaults to the analysis process.

    Raises
    ------
    CampaignError
        A node failed or hung, the analysis process died, or the output folder is not usable. A failed
        post-processing step does not raise: it is recorded in ``CampaignResult.steps``.
    """
    from tunnel_sim.config_toml import load_config

    opts = dataclasses.replace(opts, lockstep=True)
    speed_max = load_config(opts.config).tunnel.speed_max_mps
    result, script_path = _prepare(opts)
    out = result.out_dir
    t0 = time.perf_counter()
    procs = Processes(opts, out, result.recording)
    failure: str | None = None
    interrupted = False
    doc: dict[str, Any] = {}
    link = None
    own_predictor = predictor is None
    try:
        procs.start(script_path, log)
        link = NodeLink(procs.all_endpoints(), opts.rigs[0])
        if predictor is None:
            predictor = ServicePredictor(out / "clearance-analysis.log")
        link.command("status", timeout_s=120.0)
        fly_clearance(opts, cfg, link, predictor, log, speed_max, alive=lambda: check_processes(procs, math.inf)[0],
                      doc=doc)
    except KeyboardInterrupt:
        interrupted = True
        log("\nclearance: interrupted: ending the run (tunnel stopped, recording closed) ...")
    except CampaignError as exc:
        failure = str(exc)
    finally:
        if link is not None and (failure or interrupted):
            try:
                link.command("end_run", timeout_s=5.0)
            except CampaignError:
                pass
        if link is not None:
            link.close()
        if own_predictor and predictor is not None:
            predictor.close()
        failure = stop_processes(procs, opts, failure, interrupted)
        procs.close()
    result.timings_s["run"] = time.perf_counter() - t0
    if doc:  # also what was flown before a failure or Ctrl-C
        if failure or interrupted:
            doc["ended"] = "failed: " + failure.splitlines()[0] if failure else "interrupted"
        (out / _PLAN_FILE).write_text(strict_json.dumps(doc, indent=1), encoding="utf-8")
    if failure:
        raise CampaignError(failure + f"\nclearance: the recording {result.recording} holds what was flown")
    flown = sorted({float(d["speed_mps"]) for a in doc.get("angles", []) for d in a.get("dwells", [])})
    if interrupted or not flown:
        result.notes.append("interrupted: the recording is closed and valid" if interrupted else "no dwell flown")
        return result
    result.completed = True
    post = dataclasses.replace(opts, plan=dataclasses.replace(opts.plan, speeds_mps=tuple(flown)))
    (out / "plan.json").write_text(strict_json.dumps({**post.plan.__dict__, "clearance": True}, indent=1),
                                   encoding="utf-8")
    post_process(post, result, result.recording, log, None)
    if result.report is not None and result.report.exists():
        with result.report.open("a", encoding="utf-8") as fh:
            fh.write("\n" + plan_table_markdown(doc))
    result.notes.append(f"clearance plan table: {out / _PLAN_FILE}")
    return result
