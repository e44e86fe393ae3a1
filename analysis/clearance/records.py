"""A clearance campaign's dwell record (``.npz`` from :mod:`tunnel_sim.campaign.clearance.link`) as a
:class:`~analysis.inputs.recording.Recording`, and its settled dwell.

The record is a trust boundary: a file that is not such a record, lacks an array or holds the wrong shapes
raises :class:`~analysis.inputs.recording.AnalysisInputError` naming the file and what is wrong.
"""

from __future__ import annotations

import json
import tomllib
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.inputs.recording import AnalysisInputError, Event, Recording, Signal, TunnelStateSeries
from analysis.processing.segmentation import Dwell, find_dwells

__all__ = ["DwellRecord", "load_record", "last_dwell"]

_ARRAYS = ("accelerometer_t", "accelerometer_v", "strain_t", "strain_v", "state_t", "state_speed_set",
           "state_speed", "state_alpha", "state_rho", "state_running", "events_json", "config_toml", "run_info_json",
           "full_scale_v")


@dataclass(frozen=True)
class DwellRecord:
    """A record: the recording-like view and the air density series (kg/m^3, one per state sample)."""

    recording: Recording
    air_density_kg_m3: np.ndarray


def load_record(path: str | Path) -> DwellRecord:
    """Read a record written by the campaign's link.

    Raises
    ------
    AnalysisInputError
        Not a readable record (the message names the file).
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            missing = [k for k in _ARRAYS if k not in z.files]
            if missing:
                raise AnalysisInputError(f"{p}: not a clearance record (missing {', '.join(missing)})")
            a = {k: z[k] for k in _ARRAYS}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise AnalysisInputError(f"{p}: not a readable clearance record ({type(exc).__name__}: {str(exc)[:120]})") \
            from None
    try:
        events_doc = json.loads(str(a["events_json"]))
        run_info = json.loads(str(a["run_info_json"]))
        description = tomllib.loads(str(a["config_toml"])) if str(a["config_toml"]) else {}
        events = tuple(Event(float(e["t_s"]), str(e["kind"]), dict(e.get("payload") or {})) for e in events_doc)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError, KeyError, TypeError, ValueError) as exc:
        raise AnalysisInputError(f"{p}: its events, run info or configuration do not decode ({str(exc)[:120]})") \
            from None
    try:
        return _record(p, a, events, description, run_info)
    except AnalysisInputError as exc:
        raise AnalysisInputError(f"{p}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise AnalysisInputError(f"{p}: an array of the record cannot be used ({str(exc)[:120]})") from None


def _record(p: Path, a: dict, events: tuple, description: dict, run_info: dict) -> DwellRecord:
    full_scale = float(a["full_scale_v"]) or None

    def signal(name: str) -> Signal | None:
        t, v = a[f"{name}_t"], a[f"{name}_v"]
        return Signal(t, v, "V", name, full_scale) if t.size else None

    state = None
    if a["state_t"].size:
        state = TunnelStateSeries(a["state_t"], a["state_speed_set"], a["state_speed"], a["state_alpha"],
                                  a["state_running"].astype(bool))
    rho = np.asarray(a["state_rho"], dtype=float)
    if rho.shape != a["state_t"].shape:
        raise AnalysisInputError(f"{rho.size} air densities for {a['state_t'].size} state samples")
    rec = Recording(accelerometer_v=signal("accelerometer"), strain_v=signal("strain"), tunnel=state, events=events,
                    description={**description, "run_info": run_info}, source=str(p))
    return DwellRecord(rec, rho)


def last_dwell(record: DwellRecord, settle_s: float = 5.0) -> Dwell:
    """The record's last settled dwell (the segmentation of ``analysis report``).

    Raises
    ------
    AnalysisInputError
        No tunnel state, or no settled dwell in the record.
    """
    rec = record.recording
    if rec.tunnel is None:
        raise AnalysisInputError(f"{rec.source}: the record has no tunnel state")
    dwells = find_dwells(rec.tunnel, rec.events, settle_s=settle_s)
    if not dwells:
        raise AnalysisInputError(f"{rec.source}: no settled dwell (the fan did not reach its set point, or the "
                                 f"dwell is shorter than the settling time)")
    return dwells[-1]
