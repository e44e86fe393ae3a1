"""Replay of a recording in Rerun: MCAP (wire schema) -> Rerun recording (``.rrd``, live viewer).

:func:`convert_recording` streams the messages of one run of a recording (the file and its numbered
segments) into a :class:`rerun.RecordingStream`: the MCAP -> handlers loop (each message decoded and given
to the handler of its topic, :class:`viewer.replay.log.RunLogger`), a truncated file recovered first, and the
plate drawn after the pass from the decimated truth (:mod:`viewer.replay.plate`; the colour scale needs the
run's maximum deflection). Entity paths, the timeline and the blueprint (:func:`build_blueprint`) are those
of :mod:`viewer.replay.layout`, shared with the live monitor (``daq monitor``). The ``daq replay`` subcommand
(:mod:`viewer.cli.replay`) is the thin shell around it.

Cost: one pass over the messages (time proportional to the file size, progress by messages on stderr);
memory: the sensor/state/truth samples in bounded column batches, plus the decimated modal coordinates
of the run (n_frames x n_modes floats) that the mesh is drawn from after the pass.
"""

from __future__ import annotations

import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from daq.recording.mcapfile import McapFileError, TruncatedMcapError, check_mcap_file
from viewer.replay.layout import (APPLICATION_ID, EVENTS, PLATE_LATTICE, PLATE_MESH, PLATE_ROOT, PLATE_SENSORS,  # noqa: F401
                              RECORDING_DOC, SENSOR_ROOT, SUPPORTED_RERUN_LINE, TIMELINE, TRUTH_TIP, TUNNEL_ROOT,
                              build_blueprint, check_rerun_version)
from viewer.replay.log import DEFAULT_EXAGGERATION, ReplaySummary, RunLogger
from viewer.replay.plate import (DEFAULT_MESH_RATE_HZ, deflection_colors, log_plate_static, max_deflection_m,
                             mesh_decimation_stride, plate_from_run_info, plate_vertex_positions,
                             send_plate_frames)

__all__ = [
    "SUPPORTED_RERUN_LINE",
    "check_rerun_version",
    "TIMELINE",
    "DEFAULT_EXAGGERATION",
    "DEFAULT_MESH_RATE_HZ",
    "ReplayOptions",
    "ReplaySummary",
    "ReplayError",
    "convert_recording",
    "build_blueprint",
    "replay_to_rrd",
    "plate_vertex_positions",
    "deflection_colors",
    "mesh_decimation_stride",
]

_PROGRESS_STEP = 2000


class ReplayError(McapFileError):
    """A recording that cannot be replayed as asked (e.g. an ambiguous or absent run)."""


@dataclass
class ReplayOptions:
    """How to convert.

    Attributes
    ----------
    exaggeration : float
        Factor on the drawn out-of-plane deflection (> 0; default :data:`DEFAULT_EXAGGERATION`).
    mesh_rate_hz : float
        Target rate of the drawn plate, Hz (> 0); the truth is decimated by
        :func:`mesh_decimation_stride`.
    mesh_divisions : int or None
        Divisions along the root chord of the drawn mesh (>= 3), 0 for the structural mesh itself, None
        for the default (:func:`viewer.replay.plate.default_display_divisions`: half the structural mesh's).
    lattice : bool
        Also draw the vortex-lattice plate panels.
    calibration : analysis.calibration.factors.Calibration or None
        Adds the channels in physical units.
    run_id : str or None
        Run to convert; ``None``: the first run of the recording (others are reported, not converted).
    recover : bool
        Rebuild a truncated file (no footer) with :func:`daq.recording.recover.recover` into a temporary file and
        convert that; ``False``: refuse it with the error that says to run ``daq recover``.
    progress : bool
        tqdm progress bars on stderr.
    cache_dir : path or None
        Structural-model cache (default: the model cache's own default).
    volts : bool
        With a calibration, also the calibrated channels in volts (default); False: in physical units only
        (half the sensors' share of the file; the campaign's ``.rrd``).
    """

    exaggeration: float = DEFAULT_EXAGGERATION
    mesh_rate_hz: float = DEFAULT_MESH_RATE_HZ
    mesh_divisions: int | None = None
    lattice: bool = False
    calibration: Any | None = None
    run_id: str | None = None
    recover: bool = True
    progress: bool = True
    cache_dir: str | Path | None = None
    volts: bool = True

    def __post_init__(self) -> None:
        for name in ("exaggeration", "mesh_rate_hz"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"replay option {name} must be a positive finite number, got {value!r}")
        d = self.mesh_divisions
        if d is not None and (isinstance(d, bool) or not isinstance(d, int) or not (d == 0 or 3 <= d <= 200)):
            raise ValueError(f"replay option mesh_divisions must be 0 (the structural mesh) or an integer in "
                             f"[3, 200], got {d!r}")


def _readable_paths(path: str | Path, options: ReplayOptions, tmpdir: Path,
                    summary: ReplaySummary) -> tuple[list[Path], list[Path]]:
    """The recording's files (with segments), and the files to read: truncated ones recovered into
    ``tmpdir`` (or refused)."""
    from daq.recording.segments import existing_segments

    first = Path(path)
    check_mcap_file(first, need_footer=False)
    paths = existing_segments(first)
    if first not in paths:
        paths = [first]
    out: list[Path] = []
    for p in paths:
        try:
            check_mcap_file(p)
        except TruncatedMcapError:
            if not options.recover:
                raise
            from daq.recording.recover import recover

            fixed = tmpdir / f"recovered-{len(out)}-{p.name}"
            report = recover(p, fixed)
            info = report.as_dict()
            info.pop("output")  # a temporary file, gone after the conversion
            summary.recovered.append(info)
            summary.notes.append(
                f"{p} was truncated (no footer: recorder killed?): recovered {report.total_messages} messages from "
                f"{report.chunks_recovered} complete chunks; {info['lost_bytes']} bytes at the end were lost "
                f"({report.stop_reason}). Replayed from a temporary recovered copy; keep one with: "
                f"daq recover {p} OUT.mcap")
            p = fixed
        out.append(p)
    return paths, out


def _message_total(paths: Iterable[Path]) -> int | None:
    from mcap.reader import make_reader

    total = 0
    for p in paths:
        with open(p, "rb") as f:
            summary = make_reader(f).get_summary()
        if summary is None or summary.statistics is None:
            return None
        total += int(summary.statistics.message_count)
    return total


def convert_recording(path: str | Path, rec, options: ReplayOptions | None = None) -> ReplaySummary:
    """Stream one run of a recording into the Rerun recording ``rec``.

    Parameters
    ----------
    path : path
        The recording's (first) file; its numbered segments are read too.
    rec : rerun.RecordingStream
        Where to log (with a sink already set: ``save``, ``spawn``, ``connect_grpc``).
    options : ReplayOptions, optional

    Returns
    -------
    ReplaySummary

    Raises
    ------
    McapFileError
        Missing or garbage file; a truncated one with ``options.recover`` False.
    ReplayError
        ``options.run_id`` not in the recording, or no run at all.
    """
    import rerun as rr

    options = options or ReplayOptions()
    summary = ReplaySummary(paths=[Path(path)], exaggeration=float(options.exaggeration))
    logger = RunLogger(rec, summary, calibration=options.calibration, error=McapFileError, volts=options.volts)
    frames = _MeshFrames(options.mesh_rate_hz)
    with tempfile.TemporaryDirectory(prefix="vwt-replay-") as tmp:
        summary.paths, paths = _readable_paths(path, options, Path(tmp), summary)
        from daq.recording.schema_compat import check_file

        for p in paths:
            check_file(p)  # a newer wire schema is refused (docs/RECORDING_FORMAT.md)
        run_id = _message_loop(paths, logger, frames, options)
    if run_id is None:
        if summary.recovered:
            raise ReplayError(f"{path}: " + " ".join(summary.notes) + " Nothing of the wire schema was left to "
                              "replay (the recorder had not written a complete chunk yet).")
        raise ReplayError(f"{path}: the recording holds no message of the wire schema (no run to replay)")
    if options.run_id is not None and not logger.has_data:
        raise ReplayError(f"{path}: no run {options.run_id!r} in the recording; runs: {sorted(summary.other_runs)}")
    summary.run_id = run_id
    logger.flush()
    if summary.other_runs:
        summary.notes.append("the recording holds further runs, not converted: "
                             + ", ".join(f"{k} ({v} messages)" for k, v in summary.other_runs.items())
                             + "; convert one with --run RUN_ID")
    plate = plate_from_run_info(logger.info, logger.truth_modes, summary.notes, cache_dir=options.cache_dir,
                                mesh_divisions=options.mesh_divisions)
    if plate is not None:
        _log_plate(rec, plate, frames, options, summary)
    elif logger.truth_modes is None:
        summary.notes.append("no truth channel in the recording: no plate mesh (the instruments and tunnel "
                             "state are replayed as usual)")
    for note in summary.notes:
        logger.note(0.0, note)
    logger.flush()
    rr.log(RECORDING_DOC, rr.TextDocument(_recording_text(summary, logger.info, options), media_type="text/markdown"),
           static=True, recording=rec)
    return summary


def _message_loop(paths: list[Path], logger: RunLogger, frames: _MeshFrames, options: ReplayOptions) -> str | None:
    """Every message of the files (:func:`daq.recording.message_stream.iter_messages`) through the handlers of ``logger``;
    returns the run converted (or None)."""
    from tqdm import tqdm

    from daq.recording.message_stream import iter_messages

    summary = logger.summary
    run_id = options.run_id
    bar = tqdm(total=_message_total(paths), unit="msg", unit_scale=True, desc="replay: messages", file=sys.stderr,
               disable=not options.progress, mininterval=0.5)
    count = 0
    for path in paths:
        for parsed, m, _log_ns in iter_messages(path, skip=_refuse_undecodable):
            count += 1
            if count % _PROGRESS_STEP == 0:
                bar.update(_PROGRESS_STEP)
            if run_id is None:
                run_id = m.run_id
                summary.rig = parsed.rig
            if m.run_id != run_id or (summary.rig and parsed.rig != summary.rig):
                other = f"{parsed.rig}/{m.run_id}"
                summary.other_runs[other] = summary.other_runs.get(other, 0) + 1
                continue
            summary.rig = parsed.rig
            out = logger.handle(parsed.key, parsed, m)
            if parsed.topic == "truth" and out is not None:
                frames.add(out)
    bar.update(count % _PROGRESS_STEP)
    bar.close()
    return run_id


def _refuse_undecodable(topic: str, why: str) -> None:
    """A message that does not decode with its schema class stops the replay (the reader skips it, reported)."""
    raise McapFileError(f"a message on {topic} {why}")


class _MeshFrames:
    """The decimated truth of a run (every stride-th sample of the run's absolute truth clock, so robust
    to gaps and order), kept for the plate drawn after the pass."""

    def __init__(self, mesh_rate_hz: float) -> None:
        self.mesh_rate_hz = mesh_rate_hz
        self.stride: int | None = None
        self.q: list[np.ndarray] = []
        self.t: list[np.ndarray] = []

    def add(self, block) -> None:
        if self.stride is None:
            self.stride = mesh_decimation_stride(block.sample_period_s, self.mesh_rate_hz)
        k = np.rint(block.t_s / block.sample_period_s).astype(np.int64)
        keep = (k % self.stride) == 0
        if keep.any():
            self.q.append(block.q_modal[keep])
            self.t.append(block.t_s[keep])

    def arrays(self, n_modes: int) -> tuple[np.ndarray, np.ndarray]:
        """(t (f,), q (f, n_modes)) sorted by time."""
        q = np.concatenate(self.q) if self.q else np.zeros((0, n_modes))
        t = np.concatenate(self.t) if self.t else np.zeros(0)
        order = np.argsort(t, kind="stable")
        return t[order], q[order]


def _log_plate(rec, plate, frames: _MeshFrames, options: ReplayOptions, summary: ReplaySummary) -> None:
    from tqdm import tqdm

    from viewer.replay.plate import MESH_BATCH_FRAMES

    t, q = frames.arrays(plate.vertex_w.shape[1])
    summary.lattice_panels = log_plate_static(rec, plate, lattice=options.lattice)
    # the run's largest true deflection fixes the colour scale
    w_max = max_deflection_m(plate, q)
    bar = tqdm(total=t.size, unit="frame", desc="replay: plate mesh", file=sys.stderr, disable=not options.progress,
               mininterval=0.5)
    for i0 in range(0, t.size, MESH_BATCH_FRAMES):
        sl = slice(i0, i0 + MESH_BATCH_FRAMES)
        send_plate_frames(rec, plate, t[sl], q[sl], options.exaggeration, w_max)
        bar.update(t[sl].size)
    bar.close()
    summary.mesh_frames = int(t.size)
    summary.mesh_stride = int(frames.stride or 0)
    summary.mesh_vertices = plate.n_vertices
    summary.mesh_w_max_m = w_max
    summary.plate_bounds_m = plate.bounds_m


def _recording_text(summary: ReplaySummary, info, options: ReplayOptions) -> str:
    lines = [f"# Run {summary.rig}/{summary.run_id}", ""]
    lines.append(f"- source: {', '.join(str(p) for p in summary.paths)}")
    if info is not None:
        lines.append(f"- node: {info.node} ({info.description}); seed {info.seed}; fast mode {info.fast_mode}")
        if len(info.frequencies_hz):
            lines.append("- in-vacuo frequencies, Hz: " + ", ".join(f"{f:.2f}" for f in info.frequencies_hz))
    lines.append("- sensors: " + (", ".join(f"{k} ({v} samples)" for k, v in summary.sensor_samples.items()) or "none"))
    if summary.calibrated:
        lines.append(f"- physical units from the calibration for: {', '.join(summary.calibrated)}")
    if summary.has_mesh:
        rate = 1.0 / (summary.mesh_stride * summary.truth_sample_period_s)
        lines.append(f"- plate: out-of-plane deflection drawn x{options.exaggeration:g} (true w = drawn z / "
                     f"{options.exaggeration:g}); {summary.mesh_frames} frames, every {summary.mesh_stride}. truth "
                     f"sample ({rate:g} Hz); colour: true w, blue down / red up, saturating at "
                     f"{1e3 * summary.mesh_w_max_m:.3g} mm")
    lines.append(f"- events: {summary.events} ({summary.alarms} alarms); gaps: {len(summary.gaps)}; "
                 f"duplicates skipped: {summary.duplicates}")
    for note in summary.notes:
        lines.append(f"- NOTE: {note}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------------
# Convenience: file to file
# --------------------------------------------------------------------------------------------------

def replay_to_rrd(path: str | Path, out: str | Path, options: ReplayOptions | None = None) -> ReplaySummary:
    """Convert a recording to an ``.rrd`` file (overwrites ``out``) with the blueprint as its default."""
    import rerun as rr

    check_rerun_version()
    options = options or ReplayOptions()
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=None)
    out = Path(out)
    rec.save(out)
    summary = convert_recording(path, rec, options)
    rec.send_recording_name(f"{summary.rig}/{summary.run_id}")
    rec.send_blueprint(build_blueprint(summary))
    rec.flush()
    rec.disconnect()
    return summary
