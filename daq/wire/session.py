"""Opening a Zenoh session with the project's defaults (shared by the tunnel node and the DAQ).

Defaults (docs/ARCHITECTURE.md): peer mode, multicast scouting off, loopback only. The node listens on
:data:`DEFAULT_ENDPOINT` and the recorder (or ``tunnel-sim cmd``) connects to it; nothing is reachable from
another machine unless ``--listen``/``--connect`` endpoints or a ``--zenoh-config`` file say so. A peer that
connects keeps retrying in the background, so a recorder may be started before the node.

Typical use::

    parser = argparse.ArgumentParser()
    add_session_arguments(parser)
    args = parser.parse_args()
    session = open_session(zenoh_config(listen=args.listen, connect=args.connect, config_file=args.zenoh_config))
"""

from __future__ import annotations

import argparse
import ipaddress
import json
from pathlib import Path
from typing import Iterable, Sequence

import zenoh

__all__ = [
    "DEFAULT_ENDPOINT",
    "PUBLISHING_QUEUE",
    "SessionConfigError",
    "zenoh_config",
    "open_session",
    "add_session_arguments",
    "config_from_args",
    "declare_data_publisher",
    "exposure_warning",
    "is_loopback_endpoint",
    "listen_exposure_warning",
    "new_timestamp_ns",
    "timestamp_ns",
]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
"""The node's default listen endpoint and the recorder's default connect endpoint (loopback only)."""

PUBLISHING_QUEUE: dict[str, int] = {
    "transport/link/tx/queue/size/data": 16,
    "transport/link/tx/queue/congestion_control/drop/wait_before_drop": 0,
}
"""Transmission queue of every session (set over a ``--zenoh-config`` file too), for the node's DROP publishers.

Zenoh keeps one queue per link and priority: 16 batches of up to 64 kB (the most Zenoh allows; default 2) let a
subscriber fall about 1 MB (about 2.5 s of a fast run, 25 s of real time) plus its kernel buffers behind
before it loses anything; a message for a link whose queue is full is dropped at once for that link only
(``wait_before_drop`` 0 µs; default 1000 µs, which cost the node 1 ms per put and per stalled subscriber).
"""

_RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}


class SessionConfigError(ValueError):
    """A Zenoh configuration (file, endpoint) that cannot be used; the message says what was wrong."""


def _check_endpoint(endpoint: str) -> str:
    if not isinstance(endpoint, str) or "/" not in endpoint or endpoint.startswith("/"):
        raise SessionConfigError(
            f"invalid Zenoh endpoint {endpoint!r}: expected <proto>/<address>, e.g. {DEFAULT_ENDPOINT!r}"
        )
    return endpoint


def zenoh_config(
    listen: Iterable[str] | None = None,
    connect: Iterable[str] | None = None,
    config_file: str | Path | None = None,
    mode: str = "peer",
) -> zenoh.Config:
    """Build the Zenoh configuration of a project process.

    Parameters
    ----------
    listen : iterable of str, optional
        Endpoints to listen on (e.g. ``["tcp/127.0.0.1:7447"]``). None or empty: listen on nothing
        but what ``config_file`` says (a connecting peer needs no listener).
    connect : iterable of str, optional
        Endpoints to connect to; connection failures are retried in the background (100 ms to 1 s).
    config_file : path, optional
        A Zenoh JSON5 configuration file (TLS, authentication, access control...). Its settings are the
        base; ``listen``/``connect`` given here replace its endpoints. Multicast scouting stays as the file
        says; without a file it is off.
    mode : str
        ``"peer"`` (default), ``"client"`` or ``"router"`` (a Python router can relay when needed).

    Returns
    -------
    zenoh.Config

    Raises
    ------
    SessionConfigError
        Unreadable or invalid file, malformed endpoint, unknown mode.
    """
    if mode not in ("peer", "client", "router"):
        raise SessionConfigError(f"unknown Zenoh mode {mode!r}; expected 'peer', 'client' or 'router'")
    listen = [_check_endpoint(e) for e in (listen or [])]
    connect = [_check_endpoint(e) for e in (connect or [])]
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise SessionConfigError(f"Zenoh configuration file {str(path)!r} does not exist")
        try:
            config = zenoh.Config.from_file(str(path))
        except Exception as exc:  # zenoh raises ZError
            raise SessionConfigError(f"Zenoh configuration file {str(path)!r} is invalid: {exc}") from exc
    else:
        config = zenoh.Config()
        config.insert_json5("mode", json.dumps(mode))
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("listen/endpoints", "[]")
        config.insert_json5("connect/retry", json.dumps(_RETRY))
        # A peer that is not up yet: open returns, and the connection is retried in the background
        # (timeout -1 with exit_on_failure false; a timeout of 0 would give up after the first attempt).
        config.insert_json5("connect/timeout_ms", "-1")
        config.insert_json5("connect/exit_on_failure", "false")
    for key, value in PUBLISHING_QUEUE.items():
        config.insert_json5(key, json.dumps(value))
    try:
        if listen:
            config.insert_json5("listen/endpoints", json.dumps(listen))
        if connect:
            config.insert_json5("connect/endpoints", json.dumps(connect))
    except Exception as exc:
        raise SessionConfigError(f"invalid Zenoh endpoint in listen={listen} connect={connect}: {exc}") from exc
    return config


_LOCAL_PROTOCOLS = ("unixsock-stream", "unixpipe", "vsock")


def is_loopback_endpoint(endpoint: str) -> bool:
    """True if a Zenoh endpoint can be reached only from this host.

    ``tcp/127.0.0.1:7447``, ``tls/[::1]:7447``, ``tcp/localhost:7447`` and Unix sockets are local;
    ``0.0.0.0``, ``[::]`` (every interface), any other address and any other host name (not resolved) are not.
    Endpoint options and metadata (``#...``, ``?...``) are ignored.
    """
    proto, _, address = endpoint.partition("/")
    if proto in _LOCAL_PROTOCOLS:
        return True
    address = address.split("#", 1)[0].split("?", 1)[0]
    host = address.rsplit(":", 1)[0] if ":" in address else address
    host = host.strip("[]").split("%", 1)[0]
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to any interface
        return False


def listen_exposure_warning(listen: Sequence[str], usrpwd: bool, mtls: bool) -> str | None:
    """The warning a process prints at start when it listens beyond this host without authentication.

    Parameters
    ----------
    listen : sequence of str
        The endpoints the session listens on.
    usrpwd : bool
        User/password authentication is configured (``transport/auth/usrpwd``: a user and password, or a
        dictionary file).
    mtls : bool
        Mutual TLS is enabled (``transport/link/tls/enable_mtls``): peers need a certificate.

    Returns
    -------
    str or None
        One line naming the endpoints and what to do, or None (loopback only, or authenticated).
    """
    exposed = [e for e in listen if not is_loopback_endpoint(e)]
    if not exposed or usrpwd or mtls:
        return None
    return (f"WARNING: listening on {', '.join(exposed)} WITHOUT AUTHENTICATION: anyone who can reach "
            f"{'it' if len(exposed) == 1 else 'them'} can read the data and command the tunnel; use "
            "--zenoh-config with user/password (tunnel_sim/node/acl_example.json5), over tls/ where the network "
            "is not trusted")


def exposure_warning(config: zenoh.Config) -> str | None:
    """:func:`listen_exposure_warning` of a Zenoh configuration (its listen endpoints and auth settings)."""
    def get(key: str):
        try:
            return json.loads(config.get_json(key))
        except Exception:  # a key this zenoh version does not have
            return None

    listen = get("listen/endpoints")
    if isinstance(listen, dict):  # per-mode endpoints {"router": [...], "peer": [...]}
        mode = get("mode") or "peer"
        listen = listen.get(mode, [])
    usrpwd = get("transport/auth/usrpwd") or {}
    has_usrpwd = bool((usrpwd.get("user") and usrpwd.get("password")) or usrpwd.get("dictionary_file"))
    mtls = bool(get("transport/link/tls/enable_mtls"))
    return listen_exposure_warning([str(e) for e in listen or []], has_usrpwd, mtls)


def open_session(config: zenoh.Config) -> zenoh.Session:
    """Open a Zenoh session; :class:`SessionConfigError` (with Zenoh's reason) if it cannot be opened."""
    try:
        return zenoh.open(config)
    except Exception as exc:
        raise SessionConfigError(f"cannot open the Zenoh session: {exc}") from exc


def add_session_arguments(parser: argparse.ArgumentParser, default_listen: Sequence[str] = (),
                          default_connect: Sequence[str] = ()) -> None:
    """Add ``--listen EP``, ``--connect EP`` (both repeatable) and ``--zenoh-config FILE`` to a parser.

    ``default_listen``/``default_connect`` apply when neither ``--listen``, ``--connect`` nor
    ``--zenoh-config`` is given (the node: listen on :data:`DEFAULT_ENDPOINT`; the recorder: connect to it).
    """
    group = parser.add_argument_group("Zenoh")
    group.add_argument("--listen", metavar="EP", action="append", default=None,
                       help=f"endpoint to listen on (repeatable), e.g. {DEFAULT_ENDPOINT}"
                       + (f" (default: {', '.join(default_listen)})" if default_listen else ""))
    group.add_argument("--connect", metavar="EP", action="append", default=None,
                       help=f"endpoint to connect to (repeatable), e.g. {DEFAULT_ENDPOINT}"
                       + (f" (default: {', '.join(default_connect)})" if default_connect else ""))
    group.add_argument("--zenoh-config", metavar="FILE", default=None,
                       help="Zenoh JSON5 configuration file (TLS, access control, routers...)")
    group.add_argument("--zenoh-mode", choices=("peer", "client"), default="peer",
                       help="Zenoh mode (default peer); use client to reach the others through a router "
                            "(tunnel-sim router): a router does not relay between peers")
    parser.set_defaults(_default_listen=list(default_listen), _default_connect=list(default_connect))


def config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """The :func:`zenoh_config` of parsed :func:`add_session_arguments` options."""
    listen, connect, file = args.listen, args.connect, args.zenoh_config
    if listen is None and connect is None and file is None:
        listen = getattr(args, "_default_listen", [])
        connect = getattr(args, "_default_connect", [])
    mode = getattr(args, "zenoh_mode", "peer")
    config = zenoh_config(listen=listen, connect=connect, config_file=file, mode=mode)
    if file is not None and mode != "peer":
        config.insert_json5("mode", json.dumps(mode))
    return config


def declare_data_publisher(session: zenoh.Session, key: str, message_class,
                           congestion_control: zenoh.CongestionControl = zenoh.CongestionControl.BLOCK) -> zenoh.Publisher:
    """Declare a DAQ-bound publisher: reliable, the schema's encoding, BLOCK congestion control by default.

    Parameters
    ----------
    session : zenoh.Session
    key : str
        A data key of :mod:`daq.wire` (e.g. ``wire.sensor_key(rig, "strain")``).
    message_class : protobuf message class
        The class published on ``key`` (checked against the key).
    congestion_control : zenoh.CongestionControl
        What a put does when the queue towards one subscriber is full. ``BLOCK`` (default; the test fixture
        publisher) waits, so one slow subscriber paces the publisher, up to Zenoh's ``wait_before_close``
        (5 s) per stall; ``DROP`` (the tunnel node) waits at most ``wait_before_drop`` (1 ms) and drops the
        message for that subscriber only: Zenoh keeps one queue per link, so a subscriber that keeps up
        still gets every message and the one that stalled sees a sequence gap.
    """
    from daq import wire  # protobuf: loaded by the publishers, not by every command line that takes --connect

    expected = wire.message_class_for_key(key)
    if expected is not message_class:
        raise wire.WireError(f"{key!r} carries {expected.DESCRIPTOR.name}, not {message_class.DESCRIPTOR.name}")
    return session.declare_publisher(
        key,
        encoding=zenoh.Encoding(wire.encoding_for(message_class)),
        congestion_control=congestion_control,
        reliability=zenoh.Reliability.RELIABLE,
    )


def timestamp_ns(timestamp: zenoh.Timestamp | None) -> int | None:
    """Nanoseconds since the Unix epoch of a Zenoh timestamp (None stays None)."""
    if timestamp is None:
        return None
    ntp = timestamp.get_time_as_ntp64()
    return int(ntp.as_secs()) * 1_000_000_000 + int(ntp.subsec_nanos())


def new_timestamp_ns(session: zenoh.Session) -> tuple[zenoh.Timestamp, int]:
    """A fresh session timestamp (to pass as ``put(..., timestamp=ts)``) and its ns since the epoch."""
    ts = session.new_timestamp()
    return ts, timestamp_ns(ts)
