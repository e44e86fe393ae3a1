"""A clearance campaign's dwell record (``.npz`` from :mod:`tunnel_sim.campaign.clearance.link`) as a
:class:`~analysis.inputs.recording.Recording`, and a dwell's calibrated channels for the identification.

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

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import AnalysisInputError, Event, Recording, Signal, TunnelStateSeries
from analysis.processing.conditioning import strain_to_tip_deflection, volts_to_velocity
from analysis.processing.segmentation import find_dwells

__all__ = ["DwellRecord", "load_record", "dwell_channels", "DwellChannels"]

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
        raise AnalysisInputError(f"{p}: {rho.size} air densities for {a['state_t'].size} state samples")
    rec = Recording(accelerometer_v=signal("accelerometer"), strain_v=signal("strain"), tunnel=state, events=events,
                    description={**description, "run_info": run_info}, source=str(p))
    return DwellRecord(rec, rho)


@dataclass(frozen=True)
class DwellChannels:
    """A dwell's calibrated channels for :func:`analysis.prediction.identify_dwell`.

    Attributes
    ----------
    signals : ndarray, shape (n, 2)
        Accelerometer velocity (m/s) and strain-gauge tip deflection (m), settled part only.
    sample_rate_hz : float
    speed_mps, alpha_deg, air_density_kg_m3 : float
        Mean actual speed, angle and mean air density of the settled part.
    start_s, end_s : float
        The settled interval, s.
    """

    signals: np.ndarray
    sample_rate_hz: float
    speed_mps: float
    alpha_deg: float
    air_density_kg_m3: float
    start_s: float
    end_s: float


def dwell_channels(record: DwellRecord, calibration: Calibration, settle_s: float = 5.0) -> DwellChannels:
    """The last settled dwell of a record (the segmentation of ``analysis report``), calibrated.

    Raises
    ------
    AnalysisInputError
        No settled dwell, a missing channel, a gap.
    """
    rec = record.recording
    if rec.tunnel is None or rec.accelerometer_v is None or rec.strain_v is None:
        raise AnalysisInputError(f"{rec.source}: the record lacks a channel or the tunnel state")
    dwells = find_dwells(rec.tunnel, rec.events, settle_s=settle_s)
    if not dwells:
        raise AnalysisInputError(f"{rec.source}: no settled dwell (the fan did not reach its set point, or the "
                                 f"dwell is shorter than the settling time)")
    d = dwells[-1]
    acc, fs = rec.accelerometer_v.between(d.start_s, d.end_s).uniform_values()
    strain, fs2 = rec.strain_v.between(d.start_s, d.end_s).uniform_values()
    n = min(acc.size, strain.size)
    if abs(fs - fs2) > 1e-6 * fs or n < 16:
        raise AnalysisInputError(f"{rec.source}: the two channels disagree in rate or are too short")
    velocity = volts_to_velocity(acc[:n], calibration.accelerometer_sensitivity_v_per_mps)
    tip = np.asarray(strain_to_tip_deflection(strain[:n], calibration.strain_baseline_v,
                                              calibration.strain_factor_m_per_v))
    t = rec.tunnel.times_s
    inside = (t >= d.start_s) & (t < d.end_s)
    rho = float(np.mean(record.air_density_kg_m3[inside])) if np.any(inside) else float(record.air_density_kg_m3[-1])
    return DwellChannels(np.column_stack([velocity, tip]), fs, d.speed_mean_mps, d.alpha_deg, rho, d.start_s,
                         d.end_s)
