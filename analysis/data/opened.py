"""Opening a recording from Python: :func:`open_recording` gives one :class:`RecordingFile`.

A :class:`RecordingFile` holds the file's runs, each a :class:`~analysis.inputs.recording.Recording` (the
object the whole analysis takes: its channels, tunnel state, events and the run's configuration as
recorded, turbulence and instruments included), and gives the dwells and every sample as a table, a pandas
DataFrame or an xarray Dataset. The DAQ's reader (:mod:`daq.recording.reader`) is the decoding layer
underneath; a user never needs it.

Example
-------
>>> from analysis import open_recording, load_calibration          # doctest: +SKIP
>>> rec = open_recording("recordings/samples/alpha0-onset/recording.mcap")
>>> run = rec.run()                                  # the only run (or rec.run("run-id"))
>>> run.turbulence["intensity"], run.instruments["accelerometer"]["x_m"]
>>> df = rec.to_pandas(load_calibration("recordings/samples/alpha0-onset/calibration.json"))
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from analysis.calibration.factors import Calibration
from analysis.data.frames import table_to_pandas, table_to_xarray
from analysis.data.samples import SampleTable, concat_tables, sample_table
from analysis.inputs.recording import AnalysisInputError, Event, Recording
from analysis.processing.segmentation import Dwell, find_dwells

__all__ = ["RecordingFile", "open_recording"]


@dataclass(frozen=True)
class RecordingFile:
    """A recording file (and its numbered segments), opened.

    Attributes
    ----------
    path : Path
    runs : tuple of Recording
        One per run (rig, run id) in order of first appearance; the simulator's truth is not loaded.
    warnings : tuple of str
        What the reader skipped (damaged chunks, invalid messages), one line each.
    """

    path: Path
    runs: tuple[Recording, ...]
    warnings: tuple[str, ...] = ()

    def run(self, run_id: str | None = None, rig: str | None = None) -> Recording:
        """The run ``run_id`` (or the only one, optionally of ``rig``).

        Raises
        ------
        AnalysisInputError
            If none or several match (the message lists the runs).
        """
        found = [r for r in self.runs if (run_id is None or r.run_id == run_id) and (rig is None or r.rig == rig)]
        if len(found) == 1:
            return found[0]
        have = [f"{r.rig}/{r.run_id}" for r in self.runs]
        what = "no run matches" if not found else f"{len(found)} runs match"
        raise AnalysisInputError(f"{self.path}: {what} (run_id={run_id!r}, rig={rig!r}); runs: {have}")

    @property
    def run_ids(self) -> list[str]:
        """The runs' ids."""
        return [r.run_id for r in self.runs]

    @property
    def channels(self) -> list[str]:
        """Every instrument channel name over the runs."""
        return sorted({name for r in self.runs for name in r.channels})

    @property
    def events(self) -> list[tuple[str, Event]]:
        """Every event as ``(run_id, event)``, in run order then time order."""
        return [(r.run_id, e) for r in self.runs for e in r.events]

    def dwells(self, settle_s: float = 5.0, min_duration_s: float = 4.0) -> list[tuple[str, Dwell]]:
        """Every settled dwell as ``(run_id, dwell)`` (the analysis' segmentation; runs without a tunnel
        state, e.g. calibration-only, give none)."""
        out = []
        for r in self.runs:
            if r.tunnel is not None and r.tunnel.times_s.size:
                out += [(r.run_id, d) for d in find_dwells(r.tunnel, r.events, settle_s, min_duration_s=min_duration_s)]
        return out

    def table(self, calibration: Calibration | None = None, run_id: str | None = None, settle_s: float = 5.0
              ) -> SampleTable:
        """Every sample of every run (or of ``run_id``) as a :class:`~analysis.data.samples.SampleTable`."""
        runs: Sequence[Recording] = self.runs if run_id is None else (self.run(run_id),)
        return concat_tables([sample_table(r, calibration, settle_s) for r in runs if r.channels])

    def to_pandas(self, calibration: Calibration | None = None, run_id: str | None = None) -> Any:
        """Every sample as a ``pandas.DataFrame`` (units and run ids in ``.attrs``; needs ``.[data]``)."""
        return table_to_pandas(self.table(calibration, run_id))

    def to_xarray(self, calibration: Calibration | None = None, run_id: str | None = None) -> Any:
        """Every sample as an ``xarray.Dataset`` (units per variable, run ids in ``.attrs``; needs ``.[data]``)."""
        return table_to_xarray(self.table(calibration, run_id))


def open_recording(path: str | Path, rig: str | None = None) -> RecordingFile:
    """Open an MCAP recording (and its numbered segments) for analysis from Python.

    Parameters
    ----------
    path : str or Path
        The recording's (first) file.
    rig : str, optional
        Keep only that rig's runs (a DAQ may record several rigs into one file).

    Returns
    -------
    RecordingFile

    Raises
    ------
    AnalysisInputError
        The file is missing, not a recording, truncated (run ``daq recover``), of a newer schema, or holds no
        run (of ``rig``).
    """
    from analysis.inputs.daq_input import load_recordings

    p = Path(path)
    if not p.exists():
        raise AnalysisInputError(f"{p}: no such file")
    lines: list[str] = []
    runs = load_recordings(p, rig, warn=lines.append)
    return RecordingFile(p, tuple(runs), tuple(lines))
