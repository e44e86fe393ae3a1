"""Every sample of a run as one table of columns: time, run, dwell, tunnel state, volts, calibrated values.

Pure: a :class:`~analysis.inputs.recording.Recording` (and optionally a
:class:`~analysis.calibration.factors.Calibration`) in, a :class:`SampleTable` of numpy columns out, with the
unit and a one-line description of each column. :mod:`analysis.data.frames` turns it into a pandas
DataFrame or an xarray Dataset, :mod:`analysis.data.export` writes it as CSV, Parquet or netCDF.

One row per sample time of the run's instrument channels (the rig's channels share one clock, so the rows
are the samples of each channel; a channel without a sample at a row's time reads NaN there).

==============================  ======  ==================================================================
column                          unit    what
==============================  ======  ==================================================================
``run_id``, ``rig``             -       which run (a file may hold several)
``time_s``                      s       simulation time of the sample
``dwell``                       -       index of the settled dwell the sample is in (0, 1, ...), -1 outside
``speed_set_mps``               m/s     tunnel speed set point (the last state message at or before)
``speed_mps``                   m/s     actual test-section speed (idem)
``alpha_deg``                   deg     root angle of attack (idem)
``running``                     -       the tunnel was running (not stopped or tripped)
``<channel>_v``                 V       the channel as digitised (``accelerometer_v``, ``strain_v``...)
``accelerometer_velocity_mps``  m/s     volts / calibrated sensitivity (AC coupling not undone)
``strain_tip_deflection_m``     m       (volts - calibration baseline) x strain factor: the static-load
                                        calibration's tip deflection (a tip-load shape; see the report)
==============================  ======  ==================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import AnalysisInputError, Recording
from analysis.processing.segmentation import Dwell, find_dwells

__all__ = ["SampleTable", "sample_table", "concat_tables", "COLUMN_UNITS"]

COLUMN_UNITS: dict[str, tuple[str, str]] = {
    "run_id": ("", "run id"),
    "rig": ("", "rig name"),
    "time_s": ("s", "simulation time of the sample"),
    "dwell": ("", "index of the settled dwell the sample is in, -1 outside any"),
    "speed_set_mps": ("m/s", "tunnel speed set point"),
    "speed_mps": ("m/s", "actual test-section speed"),
    "alpha_deg": ("deg", "root angle of attack"),
    "running": ("", "the tunnel was running (not stopped or tripped)"),
    "accelerometer_velocity_mps": ("m/s", "accelerometer volts / calibrated sensitivity (AC coupling not undone)"),
    "strain_tip_deflection_m": ("m", "(strain volts - calibration baseline) x strain factor: tip deflection of "
                                     "the static-load calibration's shape"),
}
"""Column name -> (unit, description) of the fixed columns; channel columns are ``<name>_v`` in volts."""


@dataclass(frozen=True)
class SampleTable:
    """Columns of equal length, their units and descriptions, and the table's metadata.

    Attributes
    ----------
    columns : dict of str to ndarray, each shape (n,)
        In display order (see the module docstring).
    units, descriptions : dict of str to str
        Per column.
    attrs : dict
        ``run_ids``, ``rigs``, ``sources``, ``calibration`` (its source, or None), ``dwells`` (per run, the
        dwells' set points and times).
    """

    columns: dict[str, np.ndarray]
    units: dict[str, str]
    descriptions: dict[str, str]
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def n_rows(self) -> int:
        """Number of rows (samples)."""
        return int(next(iter(self.columns.values())).size) if self.columns else 0


def _state_at(times_s: np.ndarray, state_t_s: np.ndarray) -> np.ndarray:
    """Index of the last state message at or before each time (the first one before it starts)."""
    return np.clip(np.searchsorted(state_t_s, times_s, side="right") - 1, 0, max(state_t_s.size - 1, 0))


def _dwell_index(times_s: np.ndarray, dwells: Sequence[Dwell]) -> np.ndarray:
    out = np.full(times_s.size, -1, dtype=np.int64)
    for k, d in enumerate(dwells):
        i0, i1 = np.searchsorted(times_s, [d.start_s, d.end_s], side="left")
        out[i0:i1] = k
    return out


def sample_table(recording: Recording, calibration: Calibration | None = None, settle_s: float = 5.0,
                 min_duration_s: float = 4.0) -> SampleTable:
    """Every sample of one run as columns (module docstring).

    Parameters
    ----------
    recording : Recording
        One run.
    calibration : Calibration, optional
        Adds the calibrated columns ``accelerometer_velocity_mps`` and ``strain_tip_deflection_m``.
    settle_s, min_duration_s : float
        The dwell segmentation's settling time and shortest dwell, s (as in the analysis).

    Returns
    -------
    SampleTable

    Raises
    ------
    AnalysisInputError
        If the run has no instrument channel.
    """
    if not recording.channels:
        raise AnalysisInputError(f"{recording.source or 'recording'}: no instrument channel to tabulate")
    times = [sig.times_s for sig in recording.channels.values()]
    t = times[0] if all(np.array_equal(times[0], x) for x in times[1:]) else np.unique(np.concatenate(times))
    n = t.size
    cols: dict[str, np.ndarray] = {
        "run_id": np.full(n, recording.run_id or recording.source, dtype=object),
        "rig": np.full(n, recording.rig, dtype=object),
        "time_s": t,
    }
    units = {k: COLUMN_UNITS[k][0] for k in cols}
    desc = {k: COLUMN_UNITS[k][1] for k in cols}
    dwells: list[Dwell] = []
    st = recording.tunnel
    if st is not None and st.times_s.size:
        dwells = find_dwells(st, recording.events, settle_s, min_duration_s=min_duration_s)
        i = _state_at(t, st.times_s)
        cols["dwell"] = _dwell_index(t, dwells)
        cols["speed_set_mps"] = st.speed_set_mps[i]
        cols["speed_mps"] = st.speed_mps[i]
        cols["alpha_deg"] = st.alpha_deg[i]
        assert st.running is not None
        cols["running"] = st.running[i]
    else:
        nan = np.full(n, np.nan)
        cols.update(dwell=np.full(n, -1, dtype=np.int64), speed_set_mps=nan, speed_mps=nan.copy(),
                    alpha_deg=nan.copy(), running=np.zeros(n, dtype=bool))
    for k in ("dwell", "speed_set_mps", "speed_mps", "alpha_deg", "running"):
        units[k], desc[k] = COLUMN_UNITS[k]
    for name, sig in recording.channels.items():
        col = f"{name}_v"
        if sig.times_s is t or np.array_equal(sig.times_s, t):
            cols[col] = sig.values
        else:
            v = np.full(n, np.nan)
            v[np.searchsorted(t, sig.times_s)] = sig.values
            cols[col] = v
        units[col] = sig.units or "V"
        desc[col] = f"{name} as digitised"
    if calibration is not None:
        if "accelerometer_v" in cols:
            cols["accelerometer_velocity_mps"] = cols["accelerometer_v"] / calibration.accelerometer_sensitivity_v_per_mps
        if "strain_v" in cols:
            cols["strain_tip_deflection_m"] = (cols["strain_v"] - calibration.strain_baseline_v) * calibration.strain_factor_m_per_v
        for k in ("accelerometer_velocity_mps", "strain_tip_deflection_m"):
            if k in cols:
                units[k], desc[k] = COLUMN_UNITS[k]
    attrs = {
        "run_ids": [recording.run_id or recording.source],
        "rigs": [recording.rig],
        "sources": [recording.source],
        "calibration": None if calibration is None else (calibration.source or "given"),
        "dwells": {recording.run_id or recording.source: [
            {"index": k, "start_s": d.start_s, "end_s": d.end_s, "speed_set_mps": d.speed_set_mps,
             "alpha_deg": d.alpha_deg} for k, d in enumerate(dwells)]},
    }
    return SampleTable(cols, units, desc, attrs)


def concat_tables(tables: Sequence[SampleTable]) -> SampleTable:
    """Several runs' tables one after the other (columns missing from a run read NaN / -1 / "")."""
    if not tables:
        raise AnalysisInputError("no run to tabulate")
    if len(tables) == 1:
        return tables[0]
    names: list[str] = []
    for tb in tables:
        names += [k for k in tb.columns if k not in names]
    cols = {}
    for k in names:
        parts = []
        for tb in tables:
            if k in tb.columns:
                parts.append(tb.columns[k])
            else:
                like = next(t.columns[k] for t in tables if k in t.columns)
                fill: Any = "" if like.dtype == object else (-1 if like.dtype.kind == "i" else (False if like.dtype == bool else np.nan))
                parts.append(np.full(tb.n_rows, fill, dtype=like.dtype if like.dtype != bool else bool))
        cols[k] = np.concatenate(parts)
    units, desc = {}, {}
    for tb in tables:
        units.update(tb.units)
        desc.update(tb.descriptions)
    attrs: dict[str, Any] = {"run_ids": [], "rigs": [], "sources": [], "dwells": {},
                             "calibration": tables[0].attrs.get("calibration")}
    for tb in tables:
        attrs["run_ids"] += tb.attrs.get("run_ids", [])
        attrs["rigs"] += tb.attrs.get("rigs", [])
        attrs["sources"] += tb.attrs.get("sources", [])
        attrs["dwells"].update(tb.attrs.get("dwells", {}))
    return SampleTable(cols, {k: units[k] for k in names}, {k: desc[k] for k in names}, attrs)
