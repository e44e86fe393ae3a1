"""Adapter from the DAQ's reader (:mod:`daq.recording.reader`) to the analysis' :class:`~analysis.inputs.recording.Recording`.

The only module of the analysis that knows the recording format. It takes what a real DAQ recorded: the
``accelerometer`` and ``strain`` channels, the tunnel state, the events and the run description (the
configuration TOML in RunInfo, for the plate thickness, the accelerometer's nominal AC coupling and the
turbulence intensity; RunInfo's instrument list, for where the sensors were; its model summary, for the
aerodynamic model the node ran). The simulator's truth channel is never loaded (``include_truth=False``).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from analysis.inputs.recording import AnalysisInputError, Event, Recording, Signal, TunnelStateSeries
from daq.wire import strict_json

__all__ = ["recording_from_run", "load_recordings", "DamagedRecordingError", "damaged_spans_s"]


class DamagedRecordingError(AnalysisInputError):
    """A recording so damaged (or damaged just where it matters) that the analysis cannot be done."""

_ACCELEROMETER_CHANNEL = "accelerometer"
_STRAIN_CHANNEL = "strain"


def _description(run: Any) -> dict[str, Any]:
    toml_text = run.config_toml
    if not toml_text:
        return {}
    try:
        return tomllib.loads(toml_text)
    except tomllib.TOMLDecodeError as exc:
        raise AnalysisInputError(f"run {run.run_id}: the recorded configuration is not valid TOML: {exc}") from None


def _run_info(run: Any) -> dict[str, Any]:
    """What RunInfo says beside the configuration (see :attr:`Recording.run_info`).

    ``{"instruments": {name: {"x_m", "y_m", "kind", "unit", "sample_rate_hz"}}, "aero_model": str | None,
    "description": str, "node", "seed", "fast_mode", "schema_version", "frequencies_hz", "n_modes",
    "start_wall_time_ns", "model_summary": dict}``.
    """
    info = run.info
    if info is None:
        return {}
    out: dict[str, Any] = {"description": str(getattr(info, "description", "") or "")}
    inst = {}
    for i in getattr(info, "instruments", None) or ():
        inst[str(i.name)] = {"x_m": float(i.x_m), "y_m": float(i.y_m), "kind": str(getattr(i, "kind", "")),
                             "unit": str(getattr(i, "unit", "")), "sample_rate_hz": float(getattr(i, "sample_rate_hz", 0.0))}
    out["instruments"] = inst
    summary_text = getattr(info, "model_summary_json", "") or ""
    summary: Any = {}
    if summary_text:
        try:
            summary = strict_json.loads_bounded(summary_text, "model summary")
        except strict_json.JsonInputError:
            summary = {}
    summary = summary if isinstance(summary, dict) else {}
    out["aero_model"] = summary.get("aero_model")
    out["model_summary"] = summary
    out["node"] = str(getattr(info, "node", ""))
    out["seed"] = int(getattr(info, "seed", 0))
    out["fast_mode"] = bool(getattr(info, "fast_mode", False))
    out["schema_version"] = int(getattr(info, "schema_version", 0))
    out["frequencies_hz"] = [float(f) for f in getattr(info, "frequencies_hz", ())]
    out["n_modes"] = int(getattr(info, "n_modes", 0))
    out["start_wall_time_ns"] = int(getattr(info, "start_wall_time_ns", 0))
    return out


def damaged_spans_s(run: Any, damage: Any = ()) -> tuple[tuple[float, float], ...]:
    """Time spans (s) where a run lost data: its sensor and state gaps, and the reader's damage spans.

    Parameters
    ----------
    run : daq.recording.reader.Run
    damage : iterable of daq.recording.mcapfile.Damage
        What the reader skipped (spans with known times are kept).
    """
    spans: list[tuple[float, float]] = []
    for ch in run.sensors.values():
        if ch.block_samples.size:  # blocks of the wrong length, kept out of the data: what they covered is lost
            spans += getattr(ch, "malformed_spans_s", [])
        if ch.sequence.size >= 2:
            ends = ch.block_t0_s + ch.block_samples * ch.sample_periods_s
            for j in np.nonzero(np.diff(ch.sequence) > 1)[0]:
                spans.append((float(ends[j]), float(ch.block_t0_s[j + 1])))
    st = run.state
    if st is not None and st.sequence.size >= 2:
        for j in np.nonzero(np.diff(st.sequence) > 1)[0]:
            spans.append((float(st.t_s[j]), float(st.t_s[j + 1])))
    for d in damage:
        if d.start_s is not None and d.end_s is not None:
            spans.append((float(d.start_s), float(d.end_s)))
    merged: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return tuple(merged)


def recording_from_run(run: Any, source: str = "", damage: Any = (), window_reader: Any = None) -> Recording:
    """Convert one :class:`daq.recording.reader.Run` to a :class:`Recording`.

    Parameters
    ----------
    run : daq.recording.reader.Run
        One run of a loaded recording.
    source : str
        Name for reports (file and run id).
    damage : iterable of daq.recording.mcapfile.Damage
        What the reader skipped: with the run's gaps, it gives the recording's ``damaged_s``.
    window_reader : daq.recording.reader.SpilledWindowReader or SensorWindowReader, optional
        When given (the run was loaded without its samples), the channels are
        :class:`analysis.inputs.streamed.StreamedSignal` objects reading their windows from it.

    Returns
    -------
    Recording
    """
    from daq import wire  # the reader's schema, for the run-state numbers

    def signal(name: str) -> Any:
        ch = run.sensors.get(name)
        if ch is None or ch.block_samples.size == 0:
            return None
        full_scale = max(abs(float(ch.range_min_v)), abs(float(ch.range_max_v))) or None
        if window_reader is not None:
            from analysis.inputs.streamed import StreamedSignal

            last = float(ch.block_t0_s[-1] + ch.block_samples[-1] * ch.sample_periods_s[-1])
            return StreamedSignal(window_reader, name, ch.unit or "V", name, full_scale, float(ch.sample_period_s),
                                  (float(ch.block_t0_s[0]), last))
        return Signal(np.asarray(ch.t_s, dtype=float), np.asarray(ch.values_v, dtype=float), ch.unit or "V", name,
                      full_scale)

    state = None
    if run.state is not None and run.state.t_s.size:
        st = run.state
        state = TunnelStateSeries(
            np.asarray(st.t_s, dtype=float),
            np.asarray(st.speed_set_mps, dtype=float),
            np.asarray(st.speed_mps, dtype=float),
            np.asarray(st.alpha_deg, dtype=float),
            np.asarray(st.run_state) == wire.RunState.RUNNING,
        )
    events = tuple(Event(float(e.t_s), str(e.kind), dict(e.payload)) for e in sorted(run.events, key=lambda e: e.t_s))
    channels = {name: sig for name in run.sensors if (sig := signal(name)) is not None}
    return Recording(
        accelerometer_v=channels.get(_ACCELEROMETER_CHANNEL),
        strain_v=channels.get(_STRAIN_CHANNEL),
        tunnel=state,
        events=events,
        description={**_description(run), "run_info": _run_info(run)},
        source=source or f"{run.rig}/{run.run_id}",
        damaged_s=damaged_spans_s(run, damage),
        channels=channels,
        rig=str(run.rig),
        run_id=str(run.run_id),
    )


def load_recordings(path: str | Path, rig: str | None = None, warn: Any = None, stream: bool = False
                    ) -> list[Recording]:
    """Load every run of an MCAP recording (and its numbered segments) as :class:`Recording` objects.

    ``rig`` keeps only the runs of that rig (a campaign's DAQ may record several rigs in one file). The
    damage the reader skipped is told to ``warn`` (one line each) and marks the runs' ``damaged_s``.

    ``stream``: load the tunnel state, the events and each channel's block accounting only, and give each
    run channels that read their samples window by window from the file
    (:class:`analysis.inputs.streamed.StreamedSignal`): for the per-dwell analyses, whose memory is then
    one dwell's samples whatever the recording's length. The file is decoded once: the samples are spilled
    to a temporary file as they are decoded (:class:`daq.recording.reader.SampleSpill`) and each window is
    read back from it.

    Raises
    ------
    AnalysisInputError
        If the file cannot be read as a recording (the reader's message is kept, e.g. "run daq recover").
    """
    from daq.recording.mcapfile import McapFileError
    from daq.recording.reader import load_recording

    try:
        rec = load_recording(path, include_truth=False, sensor_values=not stream)
        readers: dict[int, Any] = {}
        if stream:
            from daq.recording.reader import window_reader_for

            for r in rec.runs:
                declared = next((ch.declared_block_samples for ch in r.sensors.values()), None)
                reader = window_reader_for(rec, r, declared)
                if reader is None:  # cannot be read by windows: whole, as without stream
                    rec, readers = load_recording(path, include_truth=False), {}
                    break
                readers[id(r)] = reader
    except OSError as exc:
        raise AnalysisInputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except (McapFileError, ValueError) as exc:
        raise AnalysisInputError(f"{path}: {exc}") from None
    for d in rec.damage:
        if warn is not None:
            warn(f"warning: {d.message()}")
    for r in rec.runs:
        for ch in r.sensors.values():
            bad = np.asarray(getattr(ch, "malformed_sequence", ()))
            if bad.size and warn is not None:
                lengths = ", ".join(str(int(k)) for k in np.unique(ch.malformed_samples))
                left = ("none left: the channel is not analysed" if ch.block_samples.size == 0 else
                        "kept out of the analysis (dwells that touch them are skipped)")
                warn(f"warning: {path}: run {r.run_id}: {bad.size} {ch.name} block(s) of {lengths} samples, not the "
                     f"run's declared {ch.declared_block_samples}: {left}")
    runs = [r for r in rec.runs if rig is None or r.rig == rig]
    if not runs:
        have = sorted({r.rig for r in rec.runs})
        raise AnalysisInputError(f"{path}: the recording holds no run" + (f" of rig {rig!r} (rigs: {have})" if rig else ""))
    name = Path(path).name
    many = len(runs) > 1
    # the reader's damage spans are simulation times: unambiguous only when the file holds one run (every
    # run's gaps are its own)
    damage = rec.damage if len(rec.runs) == 1 else ()
    return [recording_from_run(r, f"{name}:{r.run_id}" if many else name, damage, readers.get(id(r))) for r in runs]
