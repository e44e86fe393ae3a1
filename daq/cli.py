"""``daq``: the DAQ command line (record, info, recover; replay and monitor are added by the viewer).

Subcommands are functions ``add_parser(subparsers)``, which register the subcommand and set ``func(args) -> int``
on it. This file holds the three of the recorder; further ones (``daq replay`` and ``daq monitor``, from
:mod:`viewer.cli.replay` and :mod:`viewer.cli.monitor`) are entry points of the group
:data:`SUBCOMMAND_ENTRY_POINTS` (``pyproject.toml``), so the DAQ, which sits below the viewer, never imports it.
"""

from __future__ import annotations

import argparse
from importlib.metadata import entry_points
import sys
from pathlib import Path

from daq.wire import arguments, strict_json

__all__ = ["build_parser", "main", "SUBCOMMAND_ENTRY_POINTS", "EXIT_STATUS"]

EXIT_STATUS = {
    0: "success (daq recover: whatever was intact is in OUT; the report lists what was skipped)",
    1: "the recording failed (daq record: the recorder stopped on an error)",
    2: "bad input: a bad option, a missing or unreadable file, not an MCAP file, a truncated one (run daq "
       "recover), a wire schema this version does not read, nothing recoverable in it",
    3: "the recording is damaged (daq info: described as far as it is intact, each damaged stretch listed; "
       "run daq recover to rebuild it)",
    4: "the output cannot be written (exists without --force, is the input itself or a link to it, no space, "
       "no permission)",
    70: "internal error (a bug: please report the one-line message)",
    130: "interrupted",
}
"""Exit status of ``daq`` -> meaning (also in ``daq --help``)."""

SUBCOMMAND_ENTRY_POINTS = "daq.subcommands"
"""Entry-point group of the further ``daq`` subcommands: each names an ``add_parser(subparsers)``."""


def _exit_epilog() -> str:
    return "exit status:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_STATUS.items())


def _positive(text: str) -> float:
    """A positive finite number (the shared parser :func:`daq.wire.arguments.parse_number`)."""
    try:
        return arguments.parse_number(text, "value", 0.0, None, lo_open=True)
    except arguments.ArgumentRangeError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("value ")) from None


def _default_record_path(rig: str | None) -> Path:
    """``recordings/<date>_<rig>_<HHMMSS>.mcap`` (a free name) when ``daq record`` has no ``--out``."""
    import datetime

    from daq.recording.home import RECORDINGS_DIR, free_file_path, record_name

    return free_file_path(RECORDINGS_DIR, record_name(rig, datetime.datetime.now()))


def _cmd_record(args: argparse.Namespace) -> int:
    from daq.recorder.recorder import RecorderOptions, record
    from daq.wire.session import config_from_args, exposure_warning

    out = Path(args.out) if args.out is not None else _default_record_path(None if args.all_rigs else args.rig)
    options = RecorderOptions(
        out=out, rig=None if args.all_rigs else args.rig, force=args.force, duration_s=args.duration,
        flush_interval_s=args.flush_interval,
        rotate_size_bytes=None if args.rotate_size_mb is None else int(args.rotate_size_mb * 1e6),
        rotate_duration_s=args.rotate_duration, stop_on_run_end=not args.keep_going,
        node_timeout_s=args.node_timeout,
    )
    zconfig = config_from_args(args)
    warning = exposure_warning(zconfig)
    if warning:
        print(f"daq record: {warning}", file=sys.stderr, flush=True)
    summary = record(options, zconfig)
    n_gaps = sum(g.missing for g in summary.gaps)
    total = sum(summary.messages.values())
    apart = ""
    if summary.foreign or summary.rejected:
        apart = (f"; recorded apart: {sum(summary.foreign.values())} foreign, {sum(summary.rejected.values())} "
                 f"rejected message(s)")
    print(f"daq: {total} messages in {len(summary.paths)} file(s): {', '.join(map(str, summary.paths))}; "
          f"{len(summary.gaps)} gap(s) ({n_gaps} messages missing){apart}; end: {summary.end_reason}",
          file=sys.stderr)
    if args.json:
        strict_json.dump(summary.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from daq.recording.info import describe, format_info
    from daq.recording.mcapfile import Damage

    info = describe(args.file)
    if args.json:
        strict_json.dump(info, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_info(info))
    for d in info["damage"]:
        print(f"daq info: damaged: {Damage(**{'path' if k == 'file' else k: v for k, v in d.items()}).message()}",
              file=sys.stderr)
    return 3 if info["damage"] else 0


def _cmd_recover(args: argparse.Namespace) -> int:
    from daq.recording.recover import recover

    report = recover(args.broken, args.out, force=args.force)
    if args.json:
        strict_json.dump(report.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        lost = ("" if report.data_section_complete else
                f"; {report.input_bytes - report.scanned_bytes} bytes at the end were unrecoverable")
        rebuilt = sum(report.rebuilt_channels.values())
        print(f"recovered {report.total_messages} messages ({report.chunks_recovered} chunks, "
              f"{report.chunks_damaged} damaged stretches skipped, {report.metadata} metadata, "
              f"{report.attachments} attachments) into {report.output_path}{lost} ({report.stop_reason})"
              + (f"; {rebuilt} messages of {len(report.rebuilt_channels)} lost channels rebuilt from the wire schema"
                 if rebuilt else "")
              + (f"; {report.unattributed_messages} messages of lost channels could not be attributed"
                 if report.unattributed_messages else ""))
    for d in report.damage:
        print(f"daq recover: skipped: {d.message()}", file=sys.stderr)
    return 0


def _add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``record``, ``info`` and ``recover``."""
    from daq.wire.session import DEFAULT_ENDPOINT, add_session_arguments

    p = sub.add_parser("record", help="record a rig's Zenoh channels to MCAP",
                       description="Record a tunnel node's channels (vwt/<rig>/...) to an MCAP file until the run "
                                   "ends, --duration passes, or SIGINT/SIGTERM. Connects to "
                                   f"{DEFAULT_ENDPOINT} unless told otherwise.")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="output MCAP file; later segments (rotation, new run) are <stem>.001<suffix>, ... "
                        "(default: a new recordings/<YYYY-MM-DD>_<rig>_<HHMMSS>.mcap, never an existing one)")
    p.add_argument("--rig", default="default", help="rig name (default: default)")
    p.add_argument("--all-rigs", action="store_true", help="record every rig (vwt/*/...)")
    p.add_argument("--duration", type=_positive, default=None, metavar="S", help="stop after S wall-clock seconds")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("--flush-interval", type=_positive, default=0.5, metavar="S",
                   help="write the chunk in progress at least every S seconds (default 0.5: a crash loses <= S)")
    p.add_argument("--rotate-size-mb", type=_positive, default=None, metavar="MB", help="new segment past MB megabytes")
    p.add_argument("--rotate-duration", type=_positive, default=None, metavar="S", help="new segment every S seconds")
    ending = p.add_mutually_exclusive_group()
    ending.add_argument("--until-run-end", action="store_true", help="stop (files finalised) when every run seen has "
                        "ended: its run_end event, or its node gone for --node-timeout seconds (the default; "
                        "stated for scripts)")
    ending.add_argument("--keep-going", action="store_true", help="do not stop when the run ends (wait for the next run)")
    p.add_argument("--node-timeout", type=_positive, default=10.0, metavar="S",
                   help="a run whose node has gone (crashed: liveliness token and session gone) without run_end "
                        "counts as ended after S seconds (default 10)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    add_session_arguments(p, default_connect=[DEFAULT_ENDPOINT])
    p.set_defaults(func=_cmd_record)

    p = sub.add_parser("info", help="describe a recording", description="Channels, message counts, time span, runs, "
                       "gaps, metadata and damage of an MCAP recording (chunk CRCs and the summary's are checked).",
                       epilog=_exit_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true", help="JSON on stdout")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("recover", help="rebuild a truncated or damaged recording",
                       description="Rebuild a valid indexed MCAP file from a truncated or damaged one (recorder killed, "
                                   "bit rot): a linear scan keeps every finished chunk, resynchronises on the next "
                                   "intact record after damage, and rebuilds lost channels from the wire schema.",
                       epilog=_exit_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("broken", metavar="BROKEN")
    p.add_argument("out", metavar="OUT")
    p.add_argument("--force", action="store_true", help="overwrite OUT")
    p.add_argument("--json", action="store_true", help="JSON report on stdout")
    p.set_defaults(func=_cmd_recover)


def build_parser() -> argparse.ArgumentParser:
    """The ``daq`` parser with every subcommand."""
    parser = arguments.OneLineErrorParser(prog="daq", description="DAQ of the virtual wind tunnel: Zenoh -> MCAP, and tools "
                                     "for the recordings.",
                                     epilog=_exit_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_parser(sub)
    for entry in sorted(entry_points(group=SUBCOMMAND_ENTRY_POINTS), key=lambda e: e.name):
        entry.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``daq``; returns the exit code (:data:`EXIT_STATUS`)."""
    from daq.recording.mcapfile import DamagedMcapError, McapFileError
    from daq.recorder.recorder import RecorderError
    from daq.recording.recover import RecoverOutputError
    from daq.wire.session import SessionConfigError
    from daq.wire import WireError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except RecoverOutputError as exc:
        print(f"daq {args.command}: error: {exc}", file=sys.stderr)
        return 4
    except DamagedMcapError as exc:
        print(f"daq {args.command}: damaged recording: {exc}", file=sys.stderr)
        return 3
    except (McapFileError, SessionConfigError, WireError, FileExistsError, ValueError) as exc:
        print(f"daq {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"daq {args.command}: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except RecorderError as exc:
        print(f"daq {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"daq {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, never a traceback
        print(f"daq {args.command}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 70


if __name__ == "__main__":
    sys.exit(main())
