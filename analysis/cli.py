"""``analysis``: the offline analysis of recordings, as the lab did it (thin shell over the library).

Commands (JSON keys fixed; scripts read them)::

    analysis calibrate FILE --out CAL.json [--json]
    analysis lco FILE... --calibration CAL.json [--json]
        -> {"dwells": [{"speed_mps", "alpha_deg", "amplitude_over_h", "frequency_hz",
                        "static_tip_deflection_over_h", ...}, ...],
            "skipped_dwells": [{"speed_mps", "alpha_deg", "start_s", "end_s", "status", "lost_spans_s"}, ...]}
    analysis flutter FILE... --calibration CAL.json [--json]
        -> {"angles": [{"alpha_deg", "onset_speed_mps", "onset_frequency_hz", "subcritical_estimate_mps", ...}]}
        (subcritical_estimate_mps: the Zimmerman-Weissenburger prediction of predict-flutter, with its
        interval and lower bound beside it, "predictions" and "identified" as predict-flutter gives them; the old
        line through the damping as "damping_line_estimate_mps")
    analysis export FILE [--calibration CAL.json] --format csv|parquet|netcdf --out PATH
        (every sample of every channel with time, run, dwell, speed and angle columns; units in the CSV's
        ``#`` header lines, in Parquet's field metadata, in netCDF's attributes)
    analysis predict-flutter FILE --calibration CAL.json [--below U | --below-fraction F] [--rig NAME] [--json]
        -> {"angles": [{"alpha_deg", "predictions": [{"method", "flutter_speed_mps", "interval_90_mps",
                        "lower_bound_90_mps", "dwells_used", "note"}],
                        "identified": [{"speed_mps", "modes": [{"frequency_hz", "damping_ratio",
                                        "damping_ratio_sd", "frequency_hz_sd"}]}]}], "skipped_dwells": [...]}
        (exit 2 when no method could predict anything, not even a lower bound)
    analysis report FILE... --calibration CAL.json [--theory DIR | --theory-on-stdin] --out DIR [--flutter-json ONSET.json]
        (--flutter-json: also the onset document of ``analysis flutter --json``, from the same dwell
        analysis, written before the figures)
    analysis fleet DIR [--out DIR2]
        (a fleet of ``tunnel-sim fleet``: reads DIR/fleet.json only; writes fleet.md, fleet_analysis.json, figures)

FILE is an MCAP recording of the DAQ (its numbered segments are read too); every run in it is analysed. Only
the instrument channels, the tunnel state, the events and the run description are read, never the truth
channel. A damaged recording is read as far as it is intact: each damaged stretch is a warning line on
stderr, and a dwell that touches lost data is not analysed but listed (``"skipped_dwells"`` in the JSON of
``lco``). Exit status: see :data:`EXIT_STATUS` (and ``analysis --help``).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from analysis.inputs.recording import AnalysisInputError, Recording
from daq.wire import arguments, strict_json

__all__ = ["build_parser", "main", "EXIT_STATUS"]

EXIT_STATUS = {
    0: "success (a damaged recording: what is intact was analysed, the rest is listed as skipped)",
    2: "bad input: a missing or unreadable file, not a recording, a truncated one (run daq recover), an "
       "unsupported schema, a bad option or calibration file, nothing to analyse in it",
    3: "the recording is damaged where the analysis needs it (e.g. every dwell or the calibration fixture "
       "touches lost data): recover it (daq recover) or record again",
    70: "internal error (a bug: please report the one-line message)",
    130: "interrupted",
}
"""Exit status of ``analysis`` -> meaning (also in ``--help``)."""


def _warn(line: str) -> None:
    print(f"analysis: {line}", file=sys.stderr)


def _print_json(obj: Any) -> None:
    strict_json.dump(obj, sys.stdout, indent=2)
    sys.stdout.write("\n")


def _load(files: Sequence[str], rig: str | None = None, stream: bool = False) -> list[Recording]:
    """The recordings; ``stream``: their channels read dwell by dwell from the files (lco, flutter, report)."""
    from analysis.inputs.daq_input import load_recordings

    out: list[Recording] = []
    for f in files:
        if not Path(f).exists():
            raise AnalysisInputError(f"{f}: no such file")
        out += load_recordings(f, rig, warn=_warn, stream=stream)
    return out


def _skipped_json(source: str, dwell: Any, spans: list[tuple[float, float]], reason: str = "data lost"
                  ) -> dict[str, Any]:
    return {"source": source, "speed_mps": dwell.speed_set_mps, "alpha_deg": dwell.alpha_deg,
            "start_s": dwell.start_s, "end_s": dwell.end_s, "status": f"skipped: {reason}", "reason": reason,
            "lost_spans_s": [[a, b] for a, b in spans]}


def _settings(args: argparse.Namespace):
    from analysis.report.pipeline import AnalysisSettings

    return AnalysisSettings(highpass_hz=args.highpass_hz, settle_s=args.settle_s,
                            critical_band_hz=tuple(args.critical_band))


def _analyse(args: argparse.Namespace, identify: bool = False):
    from analysis.calibration.io import load_calibration

    cal = load_calibration(args.calibration)
    from analysis.inputs.daq_input import DamagedRecordingError

    recordings = _load(args.files, args.rig, stream=True)
    results: list[Any] = []
    swept: list[Recording] = []
    skipped: list[dict[str, Any]] = []
    args.identified = []
    with contextlib.ExitStack() as stack:
        identifier = None
        if identify:
            from analysis.prediction.recording import DwellIdentifier

            # each recording's dwells identified (in --jobs processes) while this one analyses it and reads the next
            identifier = stack.enter_context(DwellIdentifier(getattr(args, "jobs", 1)))
        for rec in recordings:
            _analyse_one(args, rec, cal, results, swept, skipped, identifier)
        if identifier is not None:
            args.identified = identifier.results()[0]
    if not results and any(s["lost_spans_s"] for s in skipped):
        raise DamagedRecordingError(f"every dwell of {', '.join(args.files)} touches lost data "
                                    f"({len(skipped)} skipped): recover the file (daq recover) or record again")
    if not results:
        raise AnalysisInputError(f"no settled wind-on dwell in {', '.join(args.files)}")
    args.skipped_dwells = skipped
    return cal, swept, results


def _analyse_one(args: argparse.Namespace, rec: Any, cal: Any, results: list, swept: list,
                 skipped: list[dict[str, Any]], identifier: Any) -> None:
    """One recording of :func:`_analyse`: its dwells' envelopes into ``results``, their identification
    submitted to ``identifier`` (when there is one)."""
    from analysis.inputs.daq_input import DamagedRecordingError
    from analysis.report.pipeline import analyse_dwells

    if rec.tunnel is None or rec.accelerometer_v is None:
        return

    def on_skipped(dwell: Any, spans: list[tuple[float, float]], reason: str = "data lost",
                   source: str = rec.source) -> None:
        skipped.append(_skipped_json(source, dwell, spans, reason))
        where = (" at t = " + ", ".join(f"{a:.2f} .. {b:.2f}" for a, b in spans) + " s") if spans else ""
        _warn(f"warning: {source}: dwell at {dwell.speed_set_mps:g} m/s, alpha {dwell.alpha_deg:g} deg "
              f"(t = {dwell.start_s:.2f} .. {dwell.end_s:.2f} s) not analysed: {reason}{where}")

    submitted = False
    try:
        if identifier is not None:
            identifier.submit(rec, cal, settle_s=args.settle_s, warn=_warn)
            submitted = True
        results += analyse_dwells(rec, cal, args.thickness_m, _settings(args), on_skipped=on_skipped)
        swept.append(rec)
    except AnalysisInputError as exc:
        if submitted:
            identifier.discard_last()  # as before: a recording the envelope analysis refuses is not identified
        if "no settled dwell" in str(exc):
            return  # e.g. a calibration-only run
        if rec.damaged_s:
            raise DamagedRecordingError(f"{rec.source}: {exc} (the recording is damaged)") from None
        raise


def _turbulence_intensity(recordings: Sequence[Recording]) -> float | None:
    for rec in recordings:
        if rec.turbulence_intensity is not None:
            return rec.turbulence_intensity
    return None


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from analysis.calibration.io import save_calibration
    from analysis.calibration.records import calibrate_recording

    from analysis.inputs.daq_input import DamagedRecordingError

    recordings = _load([args.file], args.rig)
    errors = []
    result = None
    for rec in reversed(recordings):  # the last run that holds the fixtures
        try:
            result = calibrate_recording(rec, settle_s=args.settle_s)
            break
        except AnalysisInputError as exc:
            errors.append(f"{rec.source}: {exc}" + (" (the recording is damaged)" if rec.damaged_s else ""))
    if result is None:
        damaged = any(rec.damaged_s for rec in recordings)
        raise (DamagedRecordingError if damaged else AnalysisInputError)(
            "no run could be calibrated: " + "; ".join(errors))
    save_calibration(result.calibration, args.out)
    c, s, k = result.calibration, result.sensitivity, result.strain
    if args.json:
        _print_json({"calibration_file": str(args.out), **dataclasses.asdict(c),
                     "piston_measured_frequency_hz": s.measured_frequency_hz, "piston_noise_rms_v": s.noise_rms_v,
                     "strain_delta_v": k.delta_v})
    else:
        print(f"accelerometer sensitivity  {c.accelerometer_sensitivity_v_per_mps:.6g} +/- "
              f"{c.accelerometer_sensitivity_uncertainty_v_per_mps:.2g} V/(m/s)  (piston at "
              f"{s.measured_frequency_hz:.4f} Hz, noise {s.noise_rms_v * 1e3:.3g} mV rms)")
        print(f"strain tip factor          {c.strain_factor_m_per_v:.6g} +/- {c.strain_factor_uncertainty_m_per_v:.2g} m/V"
              f"  (delta {k.delta_v:.4g} V)")
        print(f"written to {args.out}")
    return 0


def _cmd_lco(args: argparse.Namespace) -> int:
    from analysis.report.theory import load_theory

    _, _, results = _analyse(args)
    theory = load_theory(args.theory) if args.theory else None
    if args.json:
        rows = [r.to_json() | (r.theory_comparison(theory) if theory is not None else {}) for r in results]
        _print_json({"dwells": rows, "skipped_dwells": args.skipped_dwells})
        return 0
    if results and results[0].accelerometer_position_m is not None:
        x, y = results[0].accelerometer_position_m
        print(f"amplitudes at the accelerometer ({x:.4g}, {y:.4g}) m; static: strain-gauge estimate at the tip")
    print(f"{'alpha':>6} {'U m/s':>7} {'LCO':>4} {'trend':>8} {'amp/h':>7} {'rms/h':>7} {'f Hz':>7} {'2f/f':>5} "
          f"{'3f/f':>5} {'env CV':>6} {'static/h':>8}" + (f" {'theory/h':>8} {'tip est/h':>9} {'th tip/h':>8}" if theory else ""))
    for r in results:
        m = r.metrics
        line = (f"{r.dwell.alpha_deg:6.2f} {r.dwell.speed_set_mps:7.2f} {'yes' if m.is_lco else 'no':>4} "
                f"{m.envelope_trend:>8} {m.amplitude_over_h:7.3f} {m.amplitude_rms_over_h:7.3f} {m.frequency_hz:7.3f} "
                f"{m.harmonic_ratio_2:5.2f} {m.harmonic_ratio_3:5.2f} {m.envelope_cv:6.2f} "
                f"{r.static_tip_deflection_over_h:8.2f}")
        if theory is not None:
            c = r.theory_comparison(theory)

            def f(x: float | None) -> str:
                return f"{x:8.3f}" if isinstance(x, float) and math.isfinite(x) else f"{'-':>8}"
            line += (f" {f(c['theory_amplitude_at_accelerometer_over_h'])}  {f(c['amplitude_tip_model_based_over_h'])}"
                     f" {f(c['theory_amplitude_tip_over_h'])}")
        print(line + ("  CLIPPED" if r.accelerometer_clipped_fraction > 0 else ""))
    for sk in args.skipped_dwells:
        where = (" at t = " + ", ".join(f"{a:.2f} .. {b:.2f}" for a, b in sk["lost_spans_s"]) + " s"
                 if sk["lost_spans_s"] else "")
        print(f"{sk['alpha_deg']:6.2f} {sk['speed_mps']:7.2f}    -  {sk['status']}{where}")
    return 0


def _onset_document(angles: Sequence[Any]) -> dict[str, Any]:
    """The JSON document of ``analysis flutter --json`` (and ``report --flutter-json``)."""
    return {"angles": [a.to_json() for a in angles]}


def _write_atomically(path: Path, text: str) -> None:
    """``text`` to ``path`` through a temporary file beside it: a reader sees the whole file or none."""
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _cmd_flutter(args: argparse.Namespace) -> int:
    from analysis.report.pipeline import analyse_flutter

    _, swept, results = _analyse(args, identify=True)
    angles = analyse_flutter(results, _turbulence_intensity(swept), _settings(args), args.identified)
    if args.json:
        _print_json(_onset_document(angles))
        return 0

    def fmt(x: float | None, spec: str = ".2f") -> str:
        return "-" if x is None or not math.isfinite(x) else format(x, spec)

    print(f"{'alpha':>6} {'onset m/s':>10} {'+/-':>5} {'f Hz':>7} {'ZW m/s':>8} {'90 % interval':>15} {'90 % lower':>10}")
    for a in angles:
        o = a.onset
        zw = a.prediction.prediction("zimmerman_weissenburger") if a.prediction is not None else None
        iv = "-" if zw is None or zw.interval_90_mps is None else "%.1f .. %.1f" % zw.interval_90_mps
        print(f"{a.alpha_deg:6.2f} {fmt(o.onset_speed_mps):>10} {fmt(o.speed_uncertainty_mps):>5} "
              f"{fmt(o.onset_frequency_hz):>7} {fmt(None if zw is None else zw.flutter_speed_mps):>8} {iv:>15} "
              f"{fmt(None if zw is None else zw.lower_bound_90_mps):>10}")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from analysis.report.pipeline import analyse_flutter
    from analysis.report.document import write_report
    from analysis.report.theory import load_theory

    theory = load_theory(args.theory) if args.theory else None
    onset_path = Path(args.flutter_json) if args.flutter_json else None
    if onset_path is not None and not onset_path.parent.is_dir():
        raise AnalysisInputError(f"--flutter-json {args.flutter_json}: no such directory {str(onset_path.parent)!r}")
    cal, swept, results = _analyse(args, identify=True)
    angles = analyse_flutter(results, _turbulence_intensity(swept), _settings(args), args.identified)
    if onset_path is not None:  # before the figures: the onset stands even if a figure fails
        _write_atomically(onset_path, strict_json.dumps(_onset_document(angles), indent=1))
        print(f"flutter onset written to {onset_path}")
    if getattr(args, "theory_on_stdin", False):
        line = sys.stdin.readline().strip()
        theory = load_theory(line) if line else None
    path = write_report(args.out, results, angles, swept, cal, theory, highpass_hz=args.highpass_hz,
                        skipped_dwells=args.skipped_dwells)
    for sk in args.skipped_dwells:
        print(f"dwell at {sk['speed_mps']:g} m/s, alpha {sk['alpha_deg']:g} deg not analysed: {sk['reason']}")
    print(f"report written to {path}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from analysis.calibration.io import load_calibration
    from analysis.data.export import export_table
    from analysis.data.frames import MissingOptionalDependency
    from analysis.data.opened import open_recording

    out = Path(args.out)
    if not out.parent.is_dir():
        raise AnalysisInputError(f"--out {args.out}: no such directory {str(out.parent)!r}")
    cal = load_calibration(args.calibration) if args.calibration else None
    rec = open_recording(args.file, args.rig)
    for line in rec.warnings:
        _warn(line)
    table = rec.table(cal, settle_s=args.settle_s)
    try:
        export_table(table, args.format, out)
    except MissingOptionalDependency as exc:
        raise AnalysisInputError(str(exc)) from None
    print(f"{table.n_rows} samples of {len(table.attrs['run_ids'])} run(s), {len(table.columns)} columns, "
          f"written to {out} ({args.format})")
    return 0


def _cmd_predict_flutter(args: argparse.Namespace) -> int:
    from analysis.prediction import predict_from_recording

    doc = predict_from_recording(args.file, args.calibration, below_mps=args.below, below_fraction=args.below_fraction,
                                 rig=args.rig, settle_s=args.settle_s, warn=_warn)
    anything = any(p["flutter_speed_mps"] is not None or p["lower_bound_90_mps"] is not None
                   for a in doc["angles"] for p in a["predictions"])
    if args.json:
        _print_json(doc)
    else:
        def fmt(x: float | None) -> str:
            return "-" if x is None else f"{x:.2f}"

        for a in doc["angles"]:
            below = "" if a["below_mps"] is None else f" (dwells below {a['below_mps']:g} m/s)"
            print(f"alpha {a['alpha_deg']:g} deg{below}")
            print(f"  {'method':<24} {'U_f m/s':>8} {'90 % interval':>17} {'90 % lower':>10}  note")
            for p in a["predictions"]:
                iv = p["interval_90_mps"]
                ivs = "-" if iv is None else f"{iv[0]:.2f} .. {iv[1]:.2f}"
                print(f"  {p['method']:<24} {fmt(p['flutter_speed_mps']):>8} {ivs:>17} "
                      f"{fmt(p['lower_bound_90_mps']):>10}  {p['note']}")
            print("  identified modes: U m/s: f Hz (sd) zeta (sd)")
            for d in a["identified"]:
                print(f"  {d['speed_mps']:6.2f}: " + "; ".join(
                    f"{m['frequency_hz']:.2f} ({m['frequency_hz_sd']:.2f}) {m['damping_ratio']:.4f} "
                    f"({m['damping_ratio_sd']:.4f})" for m in d["modes"]))
        for sk in doc["skipped_dwells"]:
            print(f"skipped: {sk['speed_mps']:g} m/s, alpha {sk['alpha_deg']:g} deg: {sk['reason']}")
    if not anything:
        _warn(f"{args.file}: nothing could be predicted: " + "; ".join(
            f"alpha {a['alpha_deg']:g}: " + " / ".join(f"{p['method']}: {p['note']}" for p in a["predictions"])
            for a in doc["angles"]))
        return 2
    return 0


def _cmd_fleet(args: argparse.Namespace) -> int:
    from analysis.fleet import write_fleet_report

    out = Path(args.out) if args.out else Path(args.dir) / "report"
    page = write_fleet_report(args.dir, out)
    print(f"fleet report written to {page}")
    return 0


def _rig_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rig", default=None, metavar="NAME", help="analyse only this rig's runs (default: every run)")


def _jobs_type(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--jobs must be a whole number, got {text!r}") from None
    if not 1 <= n <= 256:
        raise argparse.ArgumentTypeError(f"--jobs must be between 1 and 256, got {n}")
    return n


def _jobs_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", type=_jobs_type, default=1, metavar="N",
                   help="identify the dwells in N processes at once (default 1: the campaign runs the report "
                        "beside its other processes); the same results")


def _common(p: argparse.ArgumentParser) -> None:
    _rig_option(p)
    p.add_argument("--calibration", required=True, metavar="CAL.json", help="calibration file from 'analysis calibrate'")
    p.add_argument("--thickness-m", type=arguments.number_type("--thickness-m", 0.0, 0.1, lo_open=True, hi_open=True,
                                                               unit="m"), default=None, dest="thickness_m",
                   help="plate thickness h, m (default: the recording's run description, else the calibration file)")
    p.add_argument("--highpass-hz", type=arguments.number_type("--highpass-hz", 0.0, 1000.0, lo_open=True, unit="Hz"),
                   default=3.0, dest="highpass_hz",
                   help="integration high-pass corner, Hz, below the first mode (default 3)")
    p.add_argument("--settle-s", type=arguments.number_type("--settle-s", 0.0, 3600.0, unit="s"), default=5.0,
                   dest="settle_s",
                   help="time discarded after the fan reaches each set point, s (default 5)")
    p.add_argument("--critical-band", type=arguments.interval_type("--critical-band", 0.0, 1000.0, lo_open=True, unit="Hz"),
                   default="15,40", dest="critical_band", metavar="LO,HI",
                   help="band searched for the critical mode below flutter, Hz (default 15,40)")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``analysis``."""
    parser = arguments.OneLineErrorParser(
        prog="analysis",
        description="Offline analysis of virtual-tunnel recordings (MCAP): calibration, LCO amplitude and frequency, "
        "flutter onset, the paper's figures.",
        epilog="exit status:\n" + "\n".join(f"  {code:<4} {text}" for code, text in EXIT_STATUS.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    p = sub.add_parser("calibrate", help="accelerometer sensitivity and strain factor from a calibration recording")
    p.add_argument("file", metavar="FILE", help="MCAP recording holding the piston and static-load runs")
    p.add_argument("--out", required=True, metavar="CAL.json", help="calibration file to write")
    p.add_argument("--settle-s", type=arguments.number_type("--settle-s", 0.0, 3600.0, unit="s"), default=3.0,
                   dest="settle_s", help="discarded after each fixture starts, s")
    _rig_option(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_cmd_calibrate)
    p = sub.add_parser("lco", help="per-dwell LCO amplitude, frequency, harmonics, static deflection")
    p.add_argument("files", nargs="+", metavar="FILE")
    _common(p)
    p.add_argument("--json", action="store_true", help='print {"dwells": [...]}')
    p.add_argument("--theory", metavar="DIR", default=None,
                   help="theory data set (tunnel-sim theory --point accelerometer --out DIR): adds the theory at "
                        "the accelerometer and at the tip, and the model-based tip estimate, per dwell")
    p.set_defaults(func=_cmd_lco)
    p = sub.add_parser("flutter", help="flutter onset speed and frequency per angle, and the subcritical estimate")
    p.add_argument("files", nargs="+", metavar="FILE")
    _common(p)
    p.add_argument("--json", action="store_true", help='print {"angles": [...]}')
    p.set_defaults(func=_cmd_flutter)
    p = sub.add_parser("predict-flutter", help="flutter speed predicted from subcritical dwells (identified modes, "
                       "Zimmerman-Weissenburger, damping extrapolation, ARMA/Jury, envelope test), 90 %% intervals")
    p.add_argument("file", metavar="FILE", help="MCAP recording of the DAQ")
    _rig_option(p)
    p.add_argument("--calibration", required=True, metavar="CAL.json", help="calibration file from 'analysis calibrate'")
    p.add_argument("--settle-s", type=float, default=5.0, dest="settle_s",
                   help="time discarded after the fan reaches each set point, s (default 5)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--below", type=float, default=None, metavar="U",
                       help="predict from the dwells below U m/s (default: every dwell)")
    group.add_argument("--below-fraction", type=float, default=None, dest="below_fraction", metavar="F",
                       help="predict from the dwells below F times each angle's highest dwell speed")
    p.add_argument("--json", action="store_true", help='print {"angles": [...]}')
    p.set_defaults(func=_cmd_predict_flutter)
    p = sub.add_parser("report", help="the paper's figures and a Markdown report")
    p.add_argument("files", nargs="+", metavar="FILE")
    _common(p)
    theory = p.add_mutually_exclusive_group()
    theory.add_argument("--theory", metavar="DIR", default=None, help="theory data set (tunnel-sim theory --out DIR)")
    theory.add_argument("--theory-on-stdin", action="store_true", dest="theory_on_stdin",
                        help="read the theory data set's folder as one line on standard input once the dwells are "
                             "analysed (an empty line or the end of input: no theory); for a caller that computes "
                             "the theory while the report runs (tunnel-sim campaign --workers)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--flutter-json", default=None, dest="flutter_json", metavar="ONSET.json",
                   help="also write the onset document of 'analysis flutter --json' (the same dwell analysis, "
                        "done once), before the figures")
    _jobs_option(p)
    p.set_defaults(func=_cmd_report)
    p = sub.add_parser("export", help="every sample of every channel, calibrated, as CSV, Parquet or netCDF")
    p.add_argument("file", metavar="FILE", help="MCAP recording (its numbered segments are read too)")
    p.add_argument("--calibration", default=None, metavar="CAL.json",
                   help="calibration file: adds the calibrated columns (velocity m/s, tip deflection m)")
    p.add_argument("--format", required=True, choices=("csv", "parquet", "netcdf"),
                   help="csv (no extra), parquet or netcdf (pip install \".[export]\")")
    p.add_argument("--out", required=True, metavar="PATH", help="file to write (replaced atomically)")
    p.add_argument("--settle-s", type=float, default=5.0, dest="settle_s",
                   help="dwell settling time for the dwell column, s (default 5, as the analysis)")
    _rig_option(p)
    p.set_defaults(func=_cmd_export)
    p = sub.add_parser("fleet", help="a fleet's distributions, sensitivities and interval coverage (fleet.json)")
    p.add_argument("dir", metavar="DIR", help="the folder of `tunnel-sim fleet` (or its fleet.json)")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory (default DIR/report)")
    p.set_defaults(func=_cmd_fleet)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``analysis``; returns the exit status."""
    from threadpoolctl import threadpool_limits

    from analysis.inputs.daq_input import DamagedRecordingError

    args = build_parser().parse_args(argv)
    try:
        # one BLAS thread: the analysis's products are small, and a second thread only spun (measured on the
        # paper campaign's `analysis flutter`: the same wall time, 0.61 of the CPU), taking the core the
        # campaign gives the report or the replay running beside it
        with threadpool_limits(1, user_api="blas"):
            return int(args.func(args) or 0)
    except DamagedRecordingError as exc:
        print(f"analysis {args.command}: damaged recording: {exc}", file=sys.stderr)
        return 3
    except AnalysisInputError as exc:
        print(f"analysis: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("analysis: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, never a traceback (a file input is named by the message)
        print(f"analysis {args.command}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 70


if __name__ == "__main__":
    sys.exit(main())
