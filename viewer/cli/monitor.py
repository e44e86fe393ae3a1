"""``daq monitor``: watch a running rig live in Rerun (a spawned viewer, a running one, and/or an ``.rrd``).

The thin shell around :mod:`viewer.monitor.live` (its :func:`add_parser` is found by ``daq.cli`` through
``EXTRA_SUBCOMMAND_MODULES``). ``--connect URL`` is the Rerun viewer's address, as for ``daq replay``; the
Zenoh endpoints are ``--zenoh-connect`` / ``--zenoh-listen`` (default: connect to the node's default
endpoint on loopback).
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from daq.wire import strict_json
from viewer.cli.replay import mesh_divisions_type, positive_number, spawn_viewer

__all__ = ["add_parser", "run_monitor", "DEFAULT_VIEWER_MEMORY_LIMIT"]

_SAVE_ONLY_FLUSH_S = 1.0
"""Wall seconds between two sends when the monitor only writes --save (no viewer waiting): 0.02 otherwise."""

DEFAULT_VIEWER_MEMORY_LIMIT = "1GiB"
"""The --spawn viewer's memory limit (past it the viewer drops the oldest data, so a day's monitor stays bounded)."""


def _memory_limit(text: str) -> str:
    """``NNN[KMG]iB``, ``NNN[KMG]B`` or ``NN%``: what ``rerun --memory-limit`` takes (checked, not passed blindly)."""
    import re

    t = text.strip()
    if not re.fullmatch(r"(\d+(\.\d+)?)\s*(B|KB|MB|GB|TB|KiB|MiB|GiB|TiB|%)", t) or float(re.sub(r"[^\d.]", "", t)) <= 0:
        raise argparse.ArgumentTypeError(f"expected a size such as 1GiB, 512MB or 25%, got {text!r}")
    return t.replace(" ", "")


def _sinks_factory(args: argparse.Namespace, viewer_url: str | None, viewers_only: bool = False):
    """``sinks(index)``: the Rerun sinks of the ``index``-th run (``viewers_only``: the viewers' alone)."""
    import rerun as rr

    from daq.recording.segments import segment_path

    def sinks(index: int) -> list:
        out: list[Any] = []
        if args.save and not viewers_only:
            # no footer while the run goes on: Rerun keeps a footer's manifest entry for every chunk in memory
            # until the file is closed (about 0.4 KB each: measured 14 MiB per 36,000 chunks, 1.7 without), which
            # grew the monitor by a MiB or more a minute; the footer is written when the run's file is compacted
            # (rerun rrd optimize, :func:`viewer.monitor.live.compact_rrd`)
            out.append(rr.FileSink(str(segment_path(Path(args.save), index)), write_footer=False))
        if args.connect:
            out.append(rr.GrpcSink(args.connect))
        if viewer_url:
            out.append(rr.GrpcSink(viewer_url))
        return out

    return sinks


def run_monitor(args: argparse.Namespace) -> int:
    """Run ``daq monitor`` with parsed ``args``; returns the exit code."""
    from viewer.replay.layout import check_rerun_version
    from daq.wire.session import DEFAULT_ENDPOINT, open_session, zenoh_config

    check_rerun_version()
    if not (args.save or args.spawn or args.connect):
        raise ValueError("say where the live view goes: --spawn (start a viewer), --connect URL (a running viewer, "
                         "e.g. rerun+http://127.0.0.1:9876/proxy) and/or --save FILE.rrd")
    if args.connect and not args.connect.startswith("rerun"):
        raise ValueError(f"--connect {args.connect}: that is the Rerun viewer's URL (rerun+http://HOST:PORT/proxy); "
                         "the node's Zenoh endpoint is --zenoh-connect EP")
    if args.save:
        from daq.recording.segments import existing_segments

        out = Path(args.save)
        if out.suffix != ".rrd":
            raise ValueError(f"--save {out}: the output should be an .rrd file")
        taken = [p for p in existing_segments(out) if p.exists()]
        if taken and not args.force:
            raise FileExistsError(f"refusing to overwrite {str(taken[0])!r} (use --force)")
    calibration = None
    if args.calibration:
        from analysis.calibration.io import load_calibration

        calibration = load_calibration(args.calibration)
    from viewer.monitor.live import Monitor, MonitorOptions, warm_up

    warm_up()  # before the session opens: a node waiting for subscribers must not start while we load

    options = MonitorOptions(rig=None if args.all_rigs else args.rig, calibration=calibration,
                             exaggeration=args.exaggeration, mesh_rate_hz=args.mesh_rate,
                             mesh_divisions=args.mesh_divisions, spectrum_window_s=args.spectrum_window,
                             node_timeout_s=args.node_timeout,
                             # only a file to write: no one waits for a sample, so send once a second (a Rerun
                             # chunk per entity per send, each held by the file sink until the file is closed)
                             flush_interval_s=_SAVE_ONLY_FLUSH_S if not (args.spawn or args.connect) else MonitorOptions.flush_interval_s)
    config = zenoh_config(listen=args.zenoh_listen,
                          connect=args.zenoh_connect if (args.zenoh_connect or args.zenoh_listen or args.zenoh_config)
                          else [DEFAULT_ENDPOINT], config_file=args.zenoh_config, mode=args.zenoh_mode)
    viewer_url = spawn_viewer(args.viewer_port, memory_limit=args.memory_limit) if args.spawn else None
    session = open_session(config)
    monitor = Monitor(session, options, _sinks_factory(args, viewer_url), save=args.save,
                      viewer_sinks=_sinks_factory(args, viewer_url, viewers_only=True))
    previous = {}
    try:
        monitor.start()

        def on_signal(_signum: int, _frame: Any) -> None:
            monitor.request_stop()

        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
        monitor.run_until(duration_s=args.duration, stop_on_run_end=args.exit_on_run_end or args.until_run_end)
        runs = monitor.stop()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        session.close()
    for run in runs:
        lat = run.latency_stats()
        print(f"daq monitor: run {run.rig}/{run.run_id}: "
              + ", ".join(f"{k} {v} samples" for k, v in run.summary.sensor_samples.items())
              + (f"; joined at t = {run.joined_at_s:.2f} s" if run.joined_at_s else "")
              + f"; {len(run.summary.gaps)} gap(s); plate {run.summary.mesh_frames} frames"
              + (f" ({run.frames_skipped} skipped: behind)" if run.frames_skipped else "")
              + (f"; latency median {1e3 * lat['median_s']:.0f} ms, p95 {1e3 * lat['p95_s']:.0f} ms, "
                 f"max {1e3 * lat['max_s']:.0f} ms" if lat["median_s"] is not None else "")
              + (f"; saved {run.path}" if run.path else ""), file=sys.stderr)
    if not runs:
        print("daq monitor: no run was seen", file=sys.stderr)
    if args.json:
        strict_json.dump({"runs": [r.as_dict() for r in runs]}, sys.stdout, indent=2)
        sys.stdout.write("\n")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``daq monitor``."""
    from viewer.replay.convert import DEFAULT_EXAGGERATION, DEFAULT_MESH_RATE_HZ

    p = sub.add_parser(
        "monitor", help="watch a running rig live in Rerun",
        description="Stream a rig's Zenoh channels into Rerun as they arrive, with the entity paths and layout of "
                    "'daq replay': the sensors (V, physical units with --calibration), the tunnel state and events, "
                    "the deforming plate, and a live spectrum of the accelerometer with its dominant frequency and "
                    "LCO amplitude. Runs alongside 'daq record' (never instead of it): it has its own Zenoh session "
                    "and drops what it cannot show in time, so it never slows the node. Joins a run in progress; a "
                    "node restart is a new run (a new recording; with --save the next numbered file). Stops on "
                    "SIGINT/SIGTERM, --duration or (--until-run-end) when the runs end or their node dies.")
    rig = p.add_mutually_exclusive_group()
    rig.add_argument("--rig", default="default", help="rig name (default: default)")
    rig.add_argument("--all-rigs", action="store_true", help="every rig (vwt/*/...)")
    p.add_argument("--spawn", action="store_true", help="start a Rerun viewer (listening on 127.0.0.1 only) and "
                   "stream to it")
    p.add_argument("--viewer-port", type=int, default=9876, metavar="PORT", help="port of the --spawn viewer "
                   "(default 9876)")
    p.add_argument("--memory-limit", default=DEFAULT_VIEWER_MEMORY_LIMIT, metavar="SIZE", type=_memory_limit,
                   help="memory of the --spawn viewer (and of its server's buffer) past which it drops the oldest "
                        f"data, e.g. 2GiB or 25%% (default {DEFAULT_VIEWER_MEMORY_LIMIT}): a monitor left on for a "
                        "day shows the latest hours, never exhausts the machine; a viewer of --connect is "
                        "started with its own rerun --memory-limit")
    p.add_argument("--connect", metavar="URL", help="stream to a running Rerun viewer, e.g. "
                   "rerun+http://127.0.0.1:9876/proxy")
    p.add_argument("--save", metavar="FILE.rrd", help="also write the live stream to a Rerun file (run k > 0 of the "
                   "session: FILE.<k:03d>.rrd)")
    p.add_argument("--force", action="store_true", help="overwrite FILE.rrd")
    p.add_argument("--calibration", metavar="CAL.json", help="an analysis calibration file: adds velocity (m/s) "
                   "and strain tip deflection (m) channels")
    p.add_argument("--exaggeration", type=positive_number, default=DEFAULT_EXAGGERATION, metavar="X",
                   help=f"factor on the drawn plate deflection (default {DEFAULT_EXAGGERATION:g})")
    p.add_argument("--mesh-rate", type=positive_number, default=DEFAULT_MESH_RATE_HZ, metavar="HZ",
                   help=f"rate of the drawn plate (default {DEFAULT_MESH_RATE_HZ:g}, as daq replay)")
    p.add_argument("--mesh-divisions", type=mesh_divisions_type, default=None, metavar="N",
                   help="detail of the drawn plate, as daq replay (0: the structural mesh)")
    p.add_argument("--spectrum-window", type=positive_number, default=4.0, metavar="S",
                   help="the live spectrum is taken over the last S seconds of the accelerometer (default 4)")
    p.add_argument("--duration", type=positive_number, default=None, metavar="S", help="stop after S wall-clock seconds")
    p.add_argument("--exit-on-run-end", action="store_true", help="stop when every run seen has ended (the same "
                   "as --until-run-end)")
    p.add_argument("--until-run-end", action="store_true", help="stop (the .rrd finalised) when every run seen has "
                   "ended: its run_end, or its node gone (liveliness token vwt/<rig>/alive/<node> dropped) for "
                   "--node-timeout seconds")
    p.add_argument("--node-timeout", type=positive_number, default=10.0, metavar="S", help="with --until-run-end: a run "
                   "whose node has gone without run_end counts as ended after S seconds (default 10)")
    p.add_argument("--json", action="store_true", help="print a summary of each run as JSON on stdout at the end")
    g = p.add_argument_group("Zenoh")
    g.add_argument("--zenoh-connect", metavar="EP", action="append", default=None,
                   help="Zenoh endpoint to connect to (repeatable; default tcp/127.0.0.1:7447, the node's)")
    g.add_argument("--zenoh-listen", metavar="EP", action="append", default=None,
                   help="Zenoh endpoint to listen on (repeatable)")
    g.add_argument("--zenoh-config", metavar="FILE", default=None, help="Zenoh JSON5 configuration file")
    g.add_argument("--zenoh-mode", choices=("peer", "client"), default="peer", help="Zenoh mode (default peer)")
    p.set_defaults(func=run_monitor)
