"""``tunnel-sim cmd ACTION [NAME=VALUE ...]``: send one command to a running tunnel node, print its answer.

Examples::

    tunnel-sim cmd status
    tunnel-sim cmd set_speed speed_mps=30
    tunnel-sim cmd calibrate_accelerometer amplitude_m=0.001 frequency_hz=10
    tunnel-sim cmd emergency_stop --json      # the whole JSON reply

By default one line: ``accepted ACTION: <the new state in a few words>`` or the node's error verbatim
(``refused: start: interlock emergency_stop: ...``); ``--json`` prints the whole reply.

Exit code 0 on an ok reply, 1 on an error reply, 3 when no node answered within ``--timeout``, 2 on bad
arguments. Actions and parameters: :data:`daq.wire.COMMAND_PARAMS` (``tunnel-sim cmd --list``).
"""

from __future__ import annotations

import argparse
import sys

from daq.wire import strict_json
from tunnel_sim.commands._common import WALL_LIMIT_S, duration_type
from daq.wire.session import DEFAULT_ENDPOINT, SessionConfigError, add_session_arguments, config_from_args, open_session

__all__ = ["add_parser", "run", "send_command"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cmd", help="send a command to a running tunnel node (prints a one-line answer)",
                       description="Send one command to the tunnel node on vwt/<rig>/cmd and print its answer in one "
                                   "line (accepted and the new state, or refused and why); --json prints the reply.")
    p.add_argument("action", nargs="?", help="action, e.g. status, set_speed, start (see --list)")
    p.add_argument("params", nargs="*", metavar="NAME=VALUE", help="parameters, e.g. speed_mps=30")
    p.add_argument("--rig", default="default", help="rig name (default: default)")
    p.add_argument("--timeout", type=duration_type("--timeout", WALL_LIMIT_S), default=10.0, metavar="S", help="reply timeout, s (default 10)")
    p.add_argument("--raw", default=None, metavar="JSON", help="send this payload verbatim instead (testing the node)")
    p.add_argument("--list", action="store_true", help="list the actions and their parameters")
    p.add_argument("--json", action="store_true", help="print the whole JSON reply instead of one line")
    add_session_arguments(p, default_connect=[DEFAULT_ENDPOINT])
    p.set_defaults(func=run)


def _parse_params(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"parameter {item!r} is not NAME=VALUE")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"parameter {name}: {value!r} is not a number") from None
    return out


def send_command(session, rig: str, payload: bytes, timeout_s: float) -> dict | None:
    """Query ``vwt/<rig>/cmd`` with ``payload``; the decoded reply, or None (:func:`tunnel_sim.client.query_node`)."""
    from tunnel_sim.client import query_node

    return query_node(session, rig, payload, timeout_s)


def _one_line(action: str, reply: dict) -> str:
    """The answer in one line: ``accepted ACTION: <state summary>`` or the node's error text."""
    from tunnel_sim.client.state import RigState, StateError

    if not reply["ok"]:
        return str(reply["error"])
    try:
        summary = RigState.from_reply(reply["state"]).summary()
    except StateError as exc:
        summary = f"(state not understood: {exc})"
    return f"{'status' if action == 'status' else 'accepted ' + action}: {summary}"


def run(args: argparse.Namespace) -> int:
    from daq import wire  # protobuf: loaded by this command only, not by every tunnel-sim start

    if args.list:
        for action, params in wire.COMMAND_PARAMS.items():
            desc = ", ".join(f"{k} ({v})" for k, v in params.items()) or "no parameters"
            print(f"{action:<24s} {desc}")
        return 0
    if args.raw is None and not args.action:
        print("tunnel-sim cmd: give an ACTION (or --list)", file=sys.stderr)
        return 2
    try:
        payload = args.raw.encode() if args.raw is not None else wire.encode_command(args.action, **_parse_params(args.params))
    except (ValueError, wire.CommandError) as exc:
        print(f"tunnel-sim cmd: {exc}", file=sys.stderr)
        return 2
    try:
        session = open_session(config_from_args(args))
    except SessionConfigError as exc:
        print(f"tunnel-sim cmd: {exc}", file=sys.stderr)
        return 2
    try:
        reply = send_command(session, args.rig, payload, args.timeout)
    except wire.CommandError as exc:
        print(f"tunnel-sim cmd: {exc}", file=sys.stderr)
        return 1
    finally:
        session.close()
    if reply is None:
        error = f"no reply from vwt/{args.rig}/cmd within {args.timeout:g} s"
        print(strict_json.dumps({"ok": False, "error": error}) if args.json else error)
        return 3
    print(strict_json.dumps(reply, indent=2, sort_keys=True) if args.json else _one_line(args.action or "raw", reply))
    return 0 if reply["ok"] else 1
