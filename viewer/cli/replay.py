"""``daq replay FILE``: a recording into Rerun (an ``.rrd`` file, a spawned viewer, or a running viewer).

The thin shell around :mod:`viewer.replay.convert` (its :func:`add_parser` is found by ``daq.cli`` through
``EXTRA_SUBCOMMAND_MODULES``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from daq.wire import strict_json
from viewer.replay.layout import APPLICATION_ID
from viewer.replay.convert import (DEFAULT_EXAGGERATION, DEFAULT_MESH_RATE_HZ, ReplayOptions, build_blueprint,
                        check_rerun_version,
                        convert_recording)

__all__ = ["add_parser", "run_replay", "spawn_viewer", "positive_number", "mesh_divisions_type"]


def positive_number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text!r}")
    return value


def mesh_divisions_type(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not (value == 0 or 3 <= value <= 200):
        raise argparse.ArgumentTypeError(f"expected 0 (the structural mesh) or 3..200, got {text!r}")
    return value


def spawn_viewer(port: int, timeout_s: float = 20.0, memory_limit: str | None = None) -> str:
    """Start a Rerun viewer listening on 127.0.0.1:``port`` only; returns its proxy URL.

    ``memory_limit`` (e.g. ``"1GiB"``, ``"10%"``): the viewer's ``--memory-limit`` (past it, the viewer drops
    the oldest data) and its gRPC server's ``--server-memory-limit`` (what it buffers for late viewers).

    ``rr.spawn`` is not used: its viewer listens on all interfaces (0.0.0.0, measured with Rerun 0.41), and
    a replay has no business opening a port to the network. The viewer is detached (it outlives the
    command) and found next to the Python interpreter or on PATH.
    """
    import os
    import shutil
    import socket
    import subprocess
    import time

    exe = shutil.which("rerun", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if exe is None:
        raise ValueError("--spawn: the Rerun viewer executable 'rerun' is neither next to Python nor on PATH "
                         "(pip install rerun-sdk); or save a file with --save and open it later")
    with socket.socket() as s:
        if s.connect_ex(("127.0.0.1", port)) == 0:
            raise ValueError(f"--spawn: port {port} on 127.0.0.1 is already in use (a viewer running? then use "
                             f"--connect rerun+http://127.0.0.1:{port}/proxy; or pick --viewer-port)")
    limits = ["--memory-limit", memory_limit, "--server-memory-limit", memory_limit] if memory_limit else []
    subprocess.Popen([exe, "--bind", "127.0.0.1", "--port", str(port), *limits], stdin=subprocess.DEVNULL,
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return f"rerun+http://127.0.0.1:{port}/proxy"
        time.sleep(0.1)
    raise ValueError(f"--spawn: the viewer did not start listening on 127.0.0.1:{port} within {timeout_s:g} s "
                     "(no display? save with --save and open the file where there is one)")


def run_replay(args: argparse.Namespace) -> int:
    """Run ``daq replay`` with parsed ``args``; returns the exit code."""
    import rerun as rr

    check_rerun_version()
    if not (args.save or args.spawn or args.connect):
        raise ValueError("say where the replay goes: --save OUT.rrd, --spawn (start a viewer) and/or "
                         "--connect URL (a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy)")
    calibration = None
    if args.calibration:
        from analysis.calibration.io import load_calibration

        calibration = load_calibration(args.calibration)
    options = ReplayOptions(exaggeration=args.exaggeration, mesh_rate_hz=args.mesh_rate,
                            mesh_divisions=args.mesh_divisions, lattice=args.lattice,
                            calibration=calibration, run_id=args.run, recover=not args.no_recover,
                            progress=not args.no_progress, volts=not args.physical_only)
    if args.save:
        out = Path(args.save)
        if out.suffix != ".rrd":
            raise ValueError(f"--save {out}: the output should be an .rrd file")
        if out.exists() and not args.force:
            raise FileExistsError(f"refusing to overwrite {str(out)!r} (use --force)")
    rec = rr.RecordingStream(APPLICATION_ID)
    sinks = []
    if args.save:
        sinks.append(rr.FileSink(str(args.save)))
    if args.connect:
        sinks.append(rr.GrpcSink(args.connect))
    if args.spawn:
        sinks.append(rr.GrpcSink(spawn_viewer(args.viewer_port)))
    rec.set_sinks(*sinks)
    summary = convert_recording(args.file, rec, options)
    rec.send_recording_name(f"{summary.rig}/{summary.run_id}")
    rec.send_blueprint(build_blueprint(summary))
    rec.flush()
    rec.disconnect()
    for note in summary.notes:
        print(f"daq replay: note: {note}", file=sys.stderr)
    rate = summary.as_dict()["mesh_rate_hz"]
    print(f"daq replay: run {summary.rig}/{summary.run_id}: "
          + ", ".join(f"{k} {v} samples" for k, v in summary.sensor_samples.items())
          + f"; {summary.state_rows} tunnel states; {summary.events} events ({summary.alarms} alarms); "
          + (f"plate mesh {summary.mesh_frames} frames at {rate:g} Hz, deflection x{summary.exaggeration:g}"
             if summary.has_mesh else "no plate mesh")
          + (f"; saved {args.save}" if args.save else ""), file=sys.stderr)
    if args.json:
        strict_json.dump(summary.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``daq replay``."""
    p = sub.add_parser(
        "replay", help="replay a recording in Rerun (.rrd file or viewer)",
        description="Convert one run of an MCAP recording into a Rerun recording: every sensor channel as a "
                    "time series (V, and physical units with --calibration), tunnel speed/angle/run state, "
                    "events and alarms as a text log, and the plate as a 3D mesh deforming with the truth "
                    "channel's modal coordinates (deflection exaggerated), on the simulation-time timeline "
                    "'sim_time', with a layout that opens ready to watch. A truncated recording is recovered "
                    "into a temporary copy first. Open the result with: rerun OUT.rrd")
    p.add_argument("file", metavar="FILE", help="the recording (its numbered segments are read too)")
    p.add_argument("--save", metavar="OUT.rrd", help="write a Rerun file")
    p.add_argument("--spawn", action="store_true", help="start a Rerun viewer (listening on 127.0.0.1 only) and "
                   "stream to it")
    p.add_argument("--viewer-port", type=int, default=9876, metavar="PORT", help="port of the --spawn viewer "
                   "(default 9876)")
    p.add_argument("--connect", metavar="URL", help="stream to a running viewer, e.g. "
                   "rerun+http://127.0.0.1:9876/proxy")
    p.add_argument("--exaggeration", type=positive_number, default=DEFAULT_EXAGGERATION, metavar="X",
                   help=f"factor on the drawn plate deflection (default {DEFAULT_EXAGGERATION:g})")
    p.add_argument("--mesh-rate", type=positive_number, default=DEFAULT_MESH_RATE_HZ, metavar="HZ",
                   help=f"rate of the drawn plate: the truth channel is decimated to about HZ (default "
                        f"{DEFAULT_MESH_RATE_HZ:g}: 4 frames per cycle of a 25 Hz LCO; the truth's own rate, "
                        f"200 by default, draws every sample; the .rrd grows in proportion)")
    p.add_argument("--mesh-divisions", type=mesh_divisions_type, default=None, metavar="N",
                   help="detail of the drawn plate: N divisions along the root chord (default: half the "
                        "structural mesh's, 21 vertices on the default plate); 0 draws the structural mesh "
                        "itself (196 vertices: an .rrd about 3x larger)")
    p.add_argument("--lattice", action="store_true", help="draw the vortex-lattice plate panels")
    p.add_argument("--calibration", metavar="CAL.json", help="an analysis calibration file: adds velocity (m/s) "
                   "and strain tip deflection (m) channels")
    p.add_argument("--physical-only", action="store_true", dest="physical_only",
                   help="with --calibration: the calibrated channels in physical units only, not also in volts "
                        "(the sensors' share of the .rrd halves; the factors are in the recording's text)")
    p.add_argument("--run", metavar="RUN_ID", help="the run to replay (default: the first of the recording)")
    p.add_argument("--no-recover", action="store_true", help="refuse a truncated recording instead of recovering it")
    p.add_argument("--force", action="store_true", help="overwrite OUT.rrd")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="print the conversion summary as JSON on stdout")
    p.set_defaults(func=run_replay)
