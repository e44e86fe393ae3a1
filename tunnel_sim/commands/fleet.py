"""``tunnel-sim fleet``: many campaigns (seeds x ``--vary`` values) on a Dask cluster, one ``fleet.json``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tunnel_sim.commands._common import (SIMULATED_LIMIT_S, WALL_LIMIT_S, alphas_type, duration_type, plan_from_args,
                                        speeds_type)

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "fleet",
        help="many campaigns (seeds x --vary values) on a local Dask cluster or an existing scheduler",
        description="Runs one `tunnel-sim campaign` per member -- the product of --seeds and the --vary values -- "
                    "each in its own process group on its own Zenoh endpoint, on a Dask LocalCluster (processes, "
                    "one thread each) or on the cluster of --scheduler, and writes DIR/fleet.json (every member's "
                    "seed, overrides, status, folder, wall time and results) as members finish. A member whose "
                    "worker dies is retried once, then marked failed. `analysis fleet DIR` reports on it. "
                    "Exit codes: 0 every member complete; 1 a member failed; 2 bad input (nothing started); "
                    "130 interrupted (every member stopped).",
    )
    p.add_argument("--seeds", required=True, metavar="A:B", help="seeds FIRST:LAST (inclusive) or a,b,c")
    p.add_argument("--alphas", type=alphas_type(), default=None, help="angles of attack, deg (as tunnel-sim campaign)")
    p.add_argument("--speeds", type=speeds_type(), default=None, help="speeds start:stop:step or a,b,c, m/s (as tunnel-sim campaign)")
    p.add_argument("--dwell", type=duration_type("--dwell", SIMULATED_LIMIT_S), default=None, help="simulated seconds at each speed")
    plan = p.add_mutually_exclusive_group()
    plan.add_argument("--paper", action="store_true", help="each member flies the paper's full campaign")
    plan.add_argument("--clearance", action="store_true",
                      help="each member flies the clearance plan (tunnel-sim campaign --clearance) at --alphas: "
                           "the plan chooses the speeds and dwells in flight; fleet.json gives each member's final "
                           "predictions and the speeds it flew")
    p.add_argument("--clearance-config", default=None, metavar="FILE",
                   help="TOML with a [clearance] table for every member's plan (needs --clearance)")
    p.add_argument("--model", choices=("full", "rom"), default="full", help="aerodynamics (default full)")
    p.add_argument("--config", default=None, metavar="FILE", help="base configuration TOML of every member")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                   help="a configuration key and its values (repeatable; members are the product)")
    p.add_argument("--campaign-arg", action="append", default=[], metavar="ARG",
                   help="a further `tunnel-sim campaign` argument for every member, as is (repeatable, e.g. "
                        "--campaign-arg=--no-analysis); the plan, seed, configuration and output are the fleet's "
                        "own flags")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker processes of the local cluster (default: the machine's cores)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                       help="submit to this Dask scheduler; nothing is started locally (--out must be on a file "
                            "system its workers see)")
    p.add_argument("--endpoint", choices=("unix", "tcp"), default="unix",
                   help="each member's Zenoh endpoint: a Unix socket (default) or a free loopback TCP port")
    p.add_argument("--member-timeout", type=duration_type("--member-timeout", WALL_LIMIT_S), default=3600.0, metavar="S",
                   help="wall-clock limit of one member, s (default 3600)")
    p.add_argument("--no-theory", action="store_true", help="members skip the theory comparison")
    p.add_argument("--no-replay", action="store_true", help="members skip the Rerun .rrd")
    p.add_argument("--no-model-flutter", action="store_true",
                   help="do not compute the model's flutter speed per configuration")
    p.add_argument("--out", required=True, metavar="DIR", help="the fleet's folder (new, empty, or with --resume)")
    p.add_argument("--resume", action="store_true",
                   help="continue the fleet in --out: members whose folder verifies are kept, the others run")
    p.set_defaults(func=run)


def _fail(message: str) -> int:
    print(f"tunnel-sim fleet: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    import math

    from tunnel_sim.config_toml import dump_toml, load_config
    from tunnel_sim.fleet import FleetError, FleetOptions, FleetSpec, members_of, parse_seeds, parse_vary, run_fleet

    try:
        seeds = parse_seeds(args.seeds)
        vary = parse_vary(args.vary)
    except FleetError as exc:
        return _fail(str(exc))
    if args.workers is not None and not 1 <= args.workers <= 1024:
        return _fail(f"--workers must be between 1 and 1024, got {args.workers}")
    if not (math.isfinite(args.member_timeout) and args.member_timeout > 0):
        return _fail(f"--member-timeout must be a positive number of seconds, got {args.member_timeout!r}")
    if args.scheduler is not None and "://" not in args.scheduler:
        return _fail(f"--scheduler {args.scheduler!r}: expected an address like tcp://HOST:8786")
    owned = _fleet_owned(args.campaign_arg)
    if owned:
        return _fail(f"--campaign-arg {owned}: the fleet sets that itself (use the fleet's own flag)")
    base = load_config(args.config)  # a ConfigError: the CLI's one line, exit 2
    clearance_toml = ""
    if args.clearance:
        given = [flag for flag, on in (("--speeds", args.speeds), ("--dwell", args.dwell is not None)) if on]
        if given:
            return _fail(f"{given[0]} does not go with --clearance (the plan chooses the speeds and dwells)")
        if args.clearance_config is not None:
            from tunnel_sim.campaign.clearance.settings import load_clearance_config

            load_clearance_config(args.clearance_config)  # a ConfigError: the CLI's one line, exit 2
            clearance_toml = Path(args.clearance_config).read_text(encoding="utf-8")
    elif args.clearance_config is not None:
        return _fail("--clearance-config needs --clearance")
    try:
        plan = plan_from_args(args, base)
    except ValueError as exc:
        return _fail(str(exc))
    spec = FleetSpec(seeds=seeds, vary=vary, plan=plan, model=args.model, base_config_toml=dump_toml(base),
                     theory=not args.no_theory, replay=not args.no_replay, campaign_args=tuple(args.campaign_arg),
                     endpoint=args.endpoint, clearance=args.clearance, clearance_toml=clearance_toml)
    members = members_of(spec, base)  # every --vary key and value checked before anything starts
    too_fast = [m.name for m in members if plan.speeds_mps[-1] > _speed_max(m.config_toml)]
    if too_fast and not args.clearance:
        return _fail(f"{plan.speeds_mps[-1]:g} m/s is above the tunnel's top speed for {too_fast[0]}")
    opts = FleetOptions(out_dir=Path(args.out), workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                        member_timeout_s=args.member_timeout, model_flutter=not args.no_model_flutter)
    each = (f"the clearance plan at {len(plan.alphas_deg)} angle(s) (speeds and dwells chosen in flight)"
            if args.clearance else f"{len(plan.alphas_deg)} angle(s) x {len(plan.speeds_mps)} speed(s), "
                                   f"{plan.duration_s:.0f} s simulated")
    print(f"fleet: {len(members)} member(s) = {len(seeds)} seed(s) x "
          f"{len(members) // len(seeds)} configuration(s); each {each}, {args.model} aerodynamics",
          file=sys.stderr, flush=True)
    import signal

    def _terminate(*_: object) -> None:
        raise KeyboardInterrupt  # SIGTERM stops the fleet as Ctrl-C does: every member's group, the cluster

    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        result = run_fleet(spec, base, opts)
    except FleetError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:
        print(f"tunnel-sim fleet: interrupted; every member stopped; {Path(args.out) / 'fleet.json'} says which "
              "completed (--resume continues)", file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    n_ok, n_failed = result.count("complete"), result.count("failed")
    print(f"fleet: {n_ok} of {len(result.members)} member(s) complete, {n_failed} failed: "
          f"{result.out_dir / 'fleet.json'}")
    t = result.timings_s
    if "members" in t:
        print(f"  timings: members {t['members']:.1f} s wall ({t.get('members_sum', 0.0):.1f} s summed), "
              f"cluster start {t.get('cluster_start', 0.0):.1f} s, close {t.get('cluster_close', 0.0):.1f} s")
    print(f"  report: analysis fleet {result.out_dir}")
    return 0 if n_failed == 0 else 1


_FLEET_OWNED = ("--paper", "--clearance", "--clearance-config", "--alphas", "--speeds", "--dwell", "--seed",
                "--config", "--out", "--listen", "--model", "--workers", "--scheduler")
"""``tunnel-sim campaign`` flags the fleet sets for every member itself: refused in ``--campaign-arg``."""


def _fleet_owned(campaign_args: list[str]) -> str | None:
    """The first ``--campaign-arg`` that is one of the fleet's own flags (``--speeds=...`` included), or None."""
    for arg in campaign_args:
        flag = arg.split("=", 1)[0].strip()
        if flag in _FLEET_OWNED:
            return arg
    return None


def _speed_max(config_toml: str) -> float:
    import tomllib

    from tunnel_sim.config_toml import config_from_dict

    return config_from_dict(tomllib.loads(config_toml)).tunnel.speed_max_mps
