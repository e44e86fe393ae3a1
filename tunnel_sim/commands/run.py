"""``tunnel-sim run``: the tunnel node (the virtual rig over Zenoh) until ``end_run``, ``--duration`` or Ctrl-C.

Examples::

    tunnel-sim run                                    # real time, rig "default", listen on tcp/127.0.0.1:7447
    tunnel-sim run --fast --duration 20 --speed 40 --alpha 1 --seed 3
    tunnel-sim run --fast --script campaign.json      # scripted commands at simulation times (reproducible)

``--speed U`` (with ``--alpha``) is the same as a script starting with ``set_alpha``, ``set_speed`` and
``start`` at t = 0: the fan then spins up with its lag.

One rig, one node: before building the model the node asks for the rig's liveliness tokens
(``vwt/<rig>/alive/*``) and refuses to start (exit 4, one line naming the holder) if another node holds the
rig, unless it is given an explicit identity with ``--node NAME`` (then only a node of that same name stops it).
A node asked to listen beyond this host without authentication prints a WARNING line at start
(:func:`daq.wire.session.exposure_warning`). Exit codes: 0 done, 2 bad input (option, configuration, script,
Zenoh configuration), 4 the rig is held.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

from daq.wire import arguments, strict_json
from daq.wire.session import (DEFAULT_ENDPOINT, SessionConfigError, add_session_arguments, config_from_args,
                         exposure_warning, open_session)
from tunnel_sim.commands._common import WALL_LIMIT_S, add_config_argument, duration_type
from tunnel_sim.commands._common import config_from_args as sim_config_from_args

__all__ = ["add_parser", "run"]

_DEFAULT_NODE_NAME = "tunnel"
_EXIT_RIG_IN_USE = 4
_CONNECT_WAIT_S = 2.0
"""With connect endpoints, wait up to this long (wall s) for a connection before asking who holds the rig."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the tunnel node (virtual rig over Zenoh)",
                       description="Run the virtual wind-tunnel rig: steps the aeroelastic model, publishes the "
                                   "instruments, truth, state and events on vwt/<rig>/..., takes commands on "
                                   "vwt/<rig>/cmd (see `tunnel-sim cmd --help`).")
    p.add_argument("--rig", default="default", help="rig name (key prefix vwt/<rig>/; default: default)")
    p.add_argument("--node", "--node-name", dest="node_name", default=None, metavar="NAME",
                   help="node identity, the name of its liveliness token vwt/<rig>/alive/<NAME> (default: tunnel); "
                        "without it the node refuses to start on a rig another node holds")
    p.add_argument("--speed", type=float, default=None, metavar="U", help="start the tunnel at t = 0 with this set point, m/s")
    p.add_argument("--alpha", type=float, default=None, metavar="DEG", help="root angle of attack at t = 0, deg")
    p.add_argument("--fast", action="store_true", help="fast mode: as fast as possible (default: real time)")
    p.add_argument("--lockstep", action="store_true",
                   help="step only up to the hold time that the node's run_until command sets (starts at 0 s): a "
                        "controller commanding the rig while it is held gets every command at the boundary it chose")
    p.add_argument("--duration", type=duration_type("--duration", WALL_LIMIT_S), default=None, metavar="S",
                   help="end the run at this simulation time, s")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the turbulence and sensor noise (default 0)")
    p.add_argument("--script", default=None, metavar="FILE",
                   help='commands at simulation times: JSON list or lines of {"t_s": 2.0, "action": "set_speed", "speed_mps": 30}')
    p.add_argument("--model", choices=("full", "rom"), default=None, help="aerodynamic model (default: [node] aero_model, full)")
    p.add_argument("--run-id", default=None, help="run id (default: a fresh uuid; give one to reproduce a run's bytes)")
    p.add_argument("--wait-subscriber", type=arguments.number_type("--wait-subscriber", 0.0, WALL_LIMIT_S, unit="s"), default=5.0, metavar="S",
                   help="wait up to S wall seconds for a subscriber (e.g. the recorder) before the run starts (default 5; 0: start at once)")
    add_config_argument(p)
    add_session_arguments(p, default_listen=[DEFAULT_ENDPOINT])
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.node.commands import ScriptError, load_script, parse_script
    from daq import wire
    from tunnel_sim.node.node import RigInUse, TunnelNode, check_rig_free, wait_for_connection
    from tunnel_sim.rig.simulation import RigSimulation
    from tunnel_sim.aero.rom_cache import rom_source_from_environment

    from tunnel_sim.rig.fan import validate_alpha, validate_speed

    cfg = sim_config_from_args(args)
    try:
        if args.speed is not None:
            validate_speed(cfg.tunnel, args.speed)
        if args.alpha is not None:
            validate_alpha(cfg.mount, args.alpha)
    except ValueError as exc:
        print(f"tunnel-sim run: {exc}", file=sys.stderr)
        return 2
    try:
        script = load_script(args.script) if args.script else []
        initial = []
        if args.alpha is not None:
            initial.append({"t_s": 0.0, "action": "set_alpha", "alpha_deg": args.alpha})
        if args.speed is not None:
            initial += [{"t_s": 0.0, "action": "set_speed", "speed_mps": args.speed}, {"t_s": 0.0, "action": "start"}]
        script = parse_script(initial, "--speed/--alpha") + script
    except ScriptError as exc:
        print(f"tunnel-sim run: {exc}", file=sys.stderr)
        return 2
    if args.seed < 0:
        print("tunnel-sim run: --seed must be >= 0", file=sys.stderr)
        return 2
    explicit_node = args.node_name is not None
    node_name = args.node_name if explicit_node else _DEFAULT_NODE_NAME
    try:
        wire.validate_name(args.rig)
        wire.validate_name(node_name, "node")
        zconfig = config_from_args(args)
        warning = exposure_warning(zconfig)
        if warning:
            print(f"tunnel-sim run: {warning}", file=sys.stderr, flush=True)
        session = open_session(zconfig)
    except (SessionConfigError, ValueError) as exc:
        print(f"tunnel-sim run: {exc}", file=sys.stderr)
        return 2
    try:
        if args.connect or args.zenoh_config:
            wait_for_connection(session, _CONNECT_WAIT_S)
        check_rig_free(session, args.rig, node_name, explicit_node)  # before the model is built: fail fast
        t0 = time.perf_counter()
        print(f"tunnel-sim run: building the {args.model or cfg.node.aero_model} model ...", file=sys.stderr, flush=True)
        setup = build_setup(cfg, rom_source=rom_source_from_environment())
        sim = RigSimulation(setup, args.seed, aero_model=args.model)
        print(f"tunnel-sim run: model ready in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
        node = TunnelNode(session, sim, rig=args.rig, node_name=node_name, fast=args.fast,
                          duration_s=args.duration, script=script, run_id=args.run_id,
                          wait_subscriber_s=args.wait_subscriber, allow_other_nodes=explicit_node,
                          lockstep=args.lockstep)
    except RigInUse as exc:
        session.close()
        print(f"tunnel-sim run: {exc}", file=sys.stderr)
        return _EXIT_RIG_IN_USE
    except ValueError as exc:
        session.close()
        print(f"tunnel-sim run: {exc}", file=sys.stderr)
        return 2
    except BaseException:
        session.close()
        raise
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: node.stop_requested.set())
    print(strict_json.dumps({"event": "started", "rig": args.rig, "run_id": node.run_id, "fast": args.fast}), flush=True)
    try:
        summary = node.run()
    finally:
        time.sleep(0.2)  # let the last samples leave
        node.close()
        session.close()
    print(strict_json.dumps({"event": "finished", **summary}), flush=True)
    return 0
