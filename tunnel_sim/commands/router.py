"""``tunnel-sim router``: a Zenoh router session, for set-ups where the peers cannot reach each other.

zenohd is not on PyPI; a Python session in router mode relays between peers (or clients) that connect to it.
Typical use across machines: run the router on a host both sides can reach, and give its endpoint to the
nodes with ``--connect``::

    tunnel-sim router --listen tcp/0.0.0.0:7447          # on the relay host (choose the interface!)
    tunnel-sim run --connect tcp/RELAY:7447 ...          # tunnel host
    daq record --out run.mcap --connect tcp/RELAY:7447   # DAQ host
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from tunnel_sim.commands._common import WALL_LIMIT_S, duration_type

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("router", help="run a Zenoh router (relay between nodes that cannot reach each other)")
    p.add_argument("--listen", action="append", required=True, metavar="EP", help="endpoint to listen on (repeatable)")
    p.add_argument("--connect", action="append", default=None, metavar="EP", help="other routers to connect to")
    p.add_argument("--zenoh-config", default=None, metavar="FILE", help="Zenoh JSON5 configuration file")
    p.add_argument("--duration", type=duration_type("--duration", WALL_LIMIT_S), default=None, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from daq.wire.session import SessionConfigError, exposure_warning, open_session, zenoh_config

    try:
        config = zenoh_config(listen=args.listen, connect=args.connect, config_file=args.zenoh_config, mode="router")
        session = open_session(config)
    except SessionConfigError as exc:
        print(f"tunnel-sim router: {exc}", file=sys.stderr)
        return 2
    warning = exposure_warning(config)
    if warning:
        print(f"tunnel-sim router: {warning}", file=sys.stderr, flush=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"tunnel-sim router: relaying on {', '.join(args.listen)} (zid {session.zid()})", file=sys.stderr, flush=True)
    stop.wait(timeout=args.duration)
    session.close()
    print("tunnel-sim router: stopped", file=sys.stderr)
    return 0
