"""``tunnel-sim console``: a web page that shows a running rig live and drives it (see :mod:`tunnel_sim.console`).

    tunnel-sim console                               # http://127.0.0.1:8470/ for rig "default"
    tunnel-sim console --rig lab1 --calibration cal.json --port 0

Prints the page's address at start (one line on stdout), serves until Ctrl-C or ``--duration``. Off loopback
(``--host``) it needs ``--tls-cert``, ``--tls-key`` and ``--login FILE`` (lines ``user:password``), and says so
loudly on stderr. Exit codes: 0 done, 2 bad input (option, calibration file, TLS or login file, Zenoh
configuration; refusing to listen off loopback without TLS and a login).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from daq.wire.session import DEFAULT_ENDPOINT, SessionConfigError, add_session_arguments, config_from_args, open_session
from tunnel_sim.commands._common import WALL_LIMIT_S, duration_type

__all__ = ["add_parser", "run"]

_DEFAULT_PORT = 8470


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("console", help="web console: see the rig live and drive it (127.0.0.1 by default)",
                       description="Serve a web page showing the rig's state and its two signals live (physical "
                                   "units; a calibration file adds velocity and tip deflection) and driving speed, "
                                   "angle, start, stop, emergency stop and reset through the node's commands.")
    p.add_argument("--rig", default="default", help="rig name (default: default)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1; anything else "
                   "needs --tls-cert, --tls-key and --login)")
    p.add_argument("--port", type=int, default=_DEFAULT_PORT, help=f"port (default {_DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--calibration", metavar="CAL.json", default=None, help="an 'analysis calibrate' file: the "
                   "accelerometer in m/s and the strain gauge as tip deflection")
    p.add_argument("--tls-cert", metavar="PEM", default=None, help="TLS certificate (required off loopback)")
    p.add_argument("--tls-key", metavar="PEM", default=None, help="TLS private key (required off loopback)")
    p.add_argument("--login", metavar="FILE", default=None, help="user:password lines for HTTP basic "
                   "authentication (required off loopback)")
    p.add_argument("--timeout", type=duration_type("--timeout", WALL_LIMIT_S), default=5.0, metavar="S", help="command reply timeout, s (default 5)")
    p.add_argument("--duration", type=duration_type("--duration", WALL_LIMIT_S), default=None, metavar="S", help="stop after S wall seconds")
    add_session_arguments(p, default_connect=[DEFAULT_ENDPOINT])
    p.set_defaults(func=run)


def _read_login(path: str) -> dict[str, str]:
    try:
        text = open(path, encoding="utf-8").read(1 << 16)
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"--login {path}: cannot read it ({exc})") from None
    users = {}
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        user, sep, password = line.partition(":")
        if not sep or not user or len(password) < 8:
            raise ValueError(f"--login {path}, line {i}: expected user:password (a password of 8 characters or more)")
        users[user] = password
    if not users:
        raise ValueError(f"--login {path}: no user:password line")
    return users


def run(args: argparse.Namespace) -> int:
    import ssl

    from tunnel_sim.client import Tunnel
    from tunnel_sim.console.live import RigFeed
    from tunnel_sim.console.server import ConsoleSecurityError, ConsoleServer, is_loopback_host
    from tunnel_sim.console.signals import CalibrationFileError, load_calibration_factors

    def fail(message: str) -> int:
        print(f"tunnel-sim console: {message}", file=sys.stderr)
        return 2

    if not 0 <= args.port <= 65535:
        return fail(f"--port {args.port} is not a port (0 to 65535)")
    if not args.timeout > 0:
        return fail("--timeout must be positive")
    try:
        from daq import wire

        wire.validate_name(args.rig)
    except ValueError as exc:
        return fail(str(exc))
    loopback = is_loopback_host(args.host)
    ssl_context, credentials = None, None
    try:
        calibration = load_calibration_factors(args.calibration) if args.calibration else None
        if not loopback and not (args.tls_cert and args.tls_key and args.login):
            raise ConsoleSecurityError(f"refusing to listen on {args.host}: off this host the console needs TLS "
                                       "and a login (give --tls-cert, --tls-key and --login FILE)")
        if bool(args.tls_cert) != bool(args.tls_key):
            raise ValueError("give both --tls-cert and --tls-key")
        if args.tls_cert:  # TLS and the login whenever given, required off loopback
            ssl_context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
            ssl_context.minimum_version = ssl.TLSVersion.TLSv1_2
            ssl_context.load_cert_chain(args.tls_cert, args.tls_key)
        if args.login:
            credentials = _read_login(args.login)
    except (CalibrationFileError, ConsoleSecurityError, ValueError) as exc:
        return fail(str(exc))
    except (OSError, ssl.SSLError) as exc:
        return fail(f"TLS certificate or key cannot be used: {exc}")
    try:
        session = open_session(config_from_args(args))
    except SessionConfigError as exc:
        return fail(str(exc))
    feed = RigFeed(session, args.rig, calibration)
    server = None
    try:
        feed.start()
        tunnel = Tunnel(rig=args.rig, timeout_s=args.timeout, session=session)
        try:
            server = ConsoleServer(feed, tunnel, args.host, args.port, ssl_context, credentials)
        except OSError as exc:
            return fail(f"cannot listen on {args.host}:{args.port}: {exc.strerror}")
        if not loopback:
            print(f"tunnel-sim console: WARNING: listening on {args.host}, beyond this host: anyone who can reach "
                  "it and log in can drive the tunnel (TLS and HTTP basic authentication are on)", file=sys.stderr,
                  flush=True)
        server.start()
        print(f"tunnel-sim console: {server.url} (rig {args.rig}"
              + (f", calibration {args.calibration}" if args.calibration else "") + ")", flush=True)
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        stop.wait(timeout=args.duration)
    finally:
        if server is not None:
            server.close()
        feed.close()
        session.close()
    return 0
