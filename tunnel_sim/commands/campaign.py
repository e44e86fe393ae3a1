"""``tunnel-sim campaign``: the paper's wind-tunnel campaign, recorded, analysed and replayable."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from tunnel_sim.commands._common import SIMULATED_LIMIT_S, alphas_type, duration_type, plan_from_args, speeds_type

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "campaign",
        help="run the experiment: tunnel + DAQ nodes over Zenoh, calibrations, sweeps, analysis, report, .rrd",
        description="Starts a tunnel node and a DAQ node as separate processes on loopback, runs the calibrations, "
                    "steps the speed up with dwells at each angle (the paper's procedure), then analyses the "
                    "recording and writes the report, the Rerun .rrd and the theory comparison into --out. "
                    "The default is a quick campaign (2 angles, 7 speeds around flutter, fast clock: a few "
                    "minutes); --paper flies the paper's full campaign (0-4 deg, 10-52 m/s). Each post-processing "
                    "step (theory, calibrate, flutter, report, then the optional .rrd) runs on its own: a failed "
                    "step is reported in one line with its log and recorded in summary.json's 'steps', and the "
                    "others still write their outputs. Exit codes: 0 all done; 1 the run itself failed; 2 a "
                    "science step failed; 3 only the optional .rrd failed; 130 interrupted.",
    )
    p.add_argument("--alphas", type=alphas_type(), default=None, help="angles of attack, deg (quick default 0,2; --paper 0,1,2,3,4)")
    p.add_argument("--speeds", type=speeds_type(), default=None, help="speeds start:stop:step or a,b,c, m/s (quick default 38:50:2; --paper 10:52:2)")
    p.add_argument("--dwell", type=duration_type("--dwell", SIMULATED_LIMIT_S), default=None,
                   help="simulated seconds at each speed (quick 25, --paper 30)")
    p.add_argument("--paper", action="store_true", help="the paper's full campaign (long: about an hour of simulated time)")
    p.add_argument("--realtime", action="store_true", help="run the nodes on the wall clock instead of the fast clock")
    p.add_argument("--fast", action="store_true", help="fast clock (the default; kept for symmetry with tunnel-sim run)")
    p.add_argument("--model", choices=("full", "rom"), default="full", help="aerodynamics of the tunnel node (default full)")
    p.add_argument("--rigs", default="default", help="rig names, comma separated: one tunnel node each, one DAQ for all")
    p.add_argument("--seed", type=int, default=1, help="seed of the first rig's turbulence and noise (default 1)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="configuration TOML for the nodes and the theory; - reads it from standard input")
    p.add_argument("--listen", action="append", default=None, metavar="EP",
                   help="endpoint for the tunnel node to listen on (default: a free loopback port)")
    p.add_argument("--no-theory", action="store_true", help="skip the theory comparison")
    p.add_argument("--no-replay", action="store_true", help="skip the Rerun .rrd")
    p.add_argument("--no-analysis", action="store_true",
                   help="fly and record only: no theory, calibration, report or .rrd (summary.json has the timings)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output directory (default: a new recordings/<YYYY-MM-DD>_<rig>_campaign-seed<N>/, "
                        "suffixed _2, _3... rather than reusing one)")
    p.add_argument("--force", action="store_true", help="overwrite a previous campaign's recording in --out")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="fly the angles as members on a local Dask cluster of N workers and merge them into "
                            "--out (tunnel_sim.fleet.split_campaign); the theory runs on the cluster too")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                       help="the same on an existing Dask scheduler (--out on a file system its workers see)")
    p.add_argument("--clearance", action="store_true",
                   help="fly the clearance plan: after each dwell identify the modes, predict the flutter speed and "
                        "choose the next speed from the prediction (never above a fraction of its 90 %% lower "
                        "bound); stop when the predicted margin is small or the interval narrow. Writes "
                        "clearance.json (which speeds were flown and why) and the plan table in the report")
    p.add_argument("--clearance-config", default=None, metavar="FILE",
                   help="TOML with a [clearance] table: the plan's parameters (default: the documented defaults)")
    p.set_defaults(func=run)


def _default_out_dir(rigs: tuple[str, ...], seed: int) -> Path:
    """A new folder ``recordings/<today>_<rigs>_campaign-seed<seed>/`` (created here, so never reused)."""
    import datetime

    from daq.recording.home import RECORDINGS_DIR, campaign_name, claim_directory

    return claim_directory(RECORDINGS_DIR, campaign_name(rigs, seed, datetime.date.today()))


def _refuse(message: str) -> int:
    """A plan that cannot be flown: one line on stderr, exit status 2 (bad input), nothing started."""
    print(f"tunnel-sim campaign: {message}", file=sys.stderr)
    return 2


def _run_clearance(args: argparse.Namespace) -> int:
    """``--clearance``: the plan chooses the speeds and the dwells; the angles, seed, configuration, model and
    outputs are as for the other plans."""
    from tunnel_sim.campaign import QUICK_PLAN, CampaignError, CampaignOptions
    from tunnel_sim.campaign.clearance.flight import run_clearance_campaign
    from tunnel_sim.campaign.clearance.settings import load_clearance_config
    from tunnel_sim.config_toml import load_config

    for flag, given in (("--paper", args.paper), ("--speeds", args.speeds), ("--dwell", args.dwell is not None),
                        ("--realtime", args.realtime), ("--workers", args.workers is not None),
                        ("--scheduler", args.scheduler is not None)):
        if given:
            return _refuse(f"{flag} does not go with --clearance (the plan chooses the speeds and dwells, on "
                           f"the fast clock, one angle after the other)")
    rigs = tuple(r.strip() for r in args.rigs.split(",") if r.strip())
    if len(rigs) != 1:
        return _refuse("--clearance flies one rig")
    cfg = load_config(args.config)
    plan_cfg = load_clearance_config(args.clearance_config)
    plan = QUICK_PLAN
    if args.alphas:
        try:
            plan = dataclasses.replace(plan, alphas_deg=tuple(args.alphas))
        except ValueError as exc:
            return _refuse(str(exc))
    bad = [a for a in plan.alphas_deg if not cfg.mount.alpha_min_deg <= a <= cfg.mount.alpha_max_deg]
    if bad:
        return _refuse(f"angles {bad} are outside the mount's range [{cfg.mount.alpha_min_deg:g}, "
                       f"{cfg.mount.alpha_max_deg:g}] deg")
    out_dir = Path(args.out) if args.out is not None else _default_out_dir(rigs, args.seed)
    opts = CampaignOptions(plan=plan, out_dir=out_dir, rigs=rigs, fast=True, model=args.model, config=args.config,
                           seed=args.seed, node_listen=args.listen, theory=not args.no_theory,
                           replay=not args.no_replay, force=args.force, theory_flutter_model=args.model)
    print(f"campaign: clearance plan, {len(plan.alphas_deg)} angle(s), {args.model} aerodynamics, fast clock in "
          f"lockstep", file=sys.stderr)
    try:
        res = run_clearance_campaign(opts, plan_cfg, log=lambda m: print(m, file=sys.stderr, flush=True))
    except CampaignError as exc:
        print(f"tunnel-sim campaign: {exc}", file=sys.stderr)
        return 1
    return _print_outcome(res)


def run(args: argparse.Namespace) -> int:
    if args.clearance:
        return _run_clearance(args)
    if args.clearance_config:
        return _refuse("--clearance-config needs --clearance")
    from tunnel_sim.campaign import CampaignError, CampaignOptions, run_campaign
    from tunnel_sim.config_toml import load_config

    cfg = load_config(args.config)  # validate before starting anything
    try:
        plan = plan_from_args(args, cfg)
    except ValueError as exc:
        return _refuse(str(exc))
    fast = [u for u in plan.speeds_mps if u > cfg.tunnel.speed_max_mps]
    if fast:
        return _refuse(f"--speeds: {max(fast):g} m/s is above the tunnel's {cfg.tunnel.speed_max_mps:g} m/s")
    rigs = tuple(r.strip() for r in args.rigs.split(",") if r.strip())
    out_dir = Path(args.out) if args.out is not None else _default_out_dir(rigs, args.seed)
    opts = CampaignOptions(plan=plan, out_dir=out_dir, rigs=rigs, fast=not args.realtime, model=args.model,
                           config=cfg if args.config == "-" else args.config, seed=args.seed, node_listen=args.listen, theory=not args.no_theory,
                           replay=not args.no_replay, force=args.force, theory_flutter_model=args.model,
                           analysis=not args.no_analysis)
    n_dwells = len(plan.alphas_deg) * len(plan.speeds_mps)
    print(f"campaign: {len(plan.alphas_deg)} angle(s) x {len(plan.speeds_mps)} speed(s) = {n_dwells} dwells of "
          f"{plan.dwell_s:g} s, {plan.duration_s:.0f} s simulated, {args.model} aerodynamics, "
          f"{'real-time' if args.realtime else 'fast'} clock", file=sys.stderr)
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise SystemExit(f"tunnel-sim campaign: --workers must be between 1 and 1024, got {args.workers}")
    try:
        if args.workers is not None or args.scheduler is not None:
            from tunnel_sim.fleet.split_campaign import run_split_campaign

            res = run_split_campaign(opts, args.workers, args.scheduler,
                                     log=lambda m: print(m, file=sys.stderr, flush=True))
        else:
            res = run_campaign(opts, log=lambda m: print(m, file=sys.stderr, flush=True))
    except CampaignError as exc:
        print(f"tunnel-sim campaign: {exc}", file=sys.stderr)
        return 1
    return _print_outcome(res)


def _print_outcome(res) -> int:
    """The summary, the outputs and the exit code of a finished campaign."""
    from tunnel_sim.campaign import format_summary

    if res.summary:
        print("\nflutter onset per angle: measured (this campaign) and predicted (theory)")
        print(format_summary(res.summary))
    print(f"\noutputs in {res.out_dir}:")
    for label, path in (("recording", res.recording), ("calibration", res.calibration), ("theory", res.theory),
                        ("report", res.report), ("rerun", res.rrd)):
        if path is not None:
            print(f"  {label:<12} {path}")
    if res.rrd is not None:
        print(f"  open it with: rerun --bind 127.0.0.1 {res.rrd}")
    timings = ", ".join(f"{k} {v:.0f} s" for k, v in res.timings_s.items())
    print(f"  timings: {timings}")
    for note in res.notes:
        print(f"  note: {note}")
    for step in res.failed_steps:
        where = f" (log: {step.log})" if step.log else ""
        print(f"tunnel-sim campaign: step {step.name} {step.status}: {step.message}{where}", file=sys.stderr)
    if not res.completed:
        return 130
    if res.failed_steps:
        return 3 if all(s.optional for s in res.failed_steps) else 2
    return 0
