"""From a recording to identified dwells, and the ``analysis predict-flutter`` document.

One concept: the shell between the recorded channels and the pure identification. For each settled wind-on
dwell of each run (:func:`analysis.processing.segmentation.find_dwells`, the settling time already dropped):
the accelerometer volts over the dwell become velocity (m/s) with the calibrated sensitivity and the strain volts
become the tip-deflection estimate (m) with the strain factor; both channels, resampled onto one time base if
their clocks differ, go to :func:`analysis.prediction.identify.identify_dwell` (which high-passes, decimates to
about 200 Hz and scales them). A dwell that touches lost data, or cannot be identified (too short, a constant or
non-finite channel), is listed with the reason instead. The air density is the run description's
``flow.air_density_kg_m3`` (else 1.225 kg/m^3, the paper's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import AnalysisInputError, Recording
from analysis.prediction.identify import DwellIdentification, identify_dwell
from analysis.prediction.predict import AnglePrediction, predict_angle
from analysis.processing.segmentation import Dwell, find_dwells

__all__ = ["DEFAULT_AIR_DENSITY_KG_M3", "SkippedDwell", "DwellIdentifier", "dwell_channels", "identify_recording", "predict_from_recording",
           "prediction_document", "predict_angles", "group_by_alpha"]

DEFAULT_AIR_DENSITY_KG_M3 = 1.225


@dataclass(frozen=True)
class SkippedDwell:
    """A dwell that could not be identified: its speed (m/s), angle (deg) and why."""

    speed_mps: float
    alpha_deg: float
    reason: str

    def to_json(self) -> dict:
        return {"speed_mps": self.speed_mps, "alpha_deg": self.alpha_deg, "reason": self.reason}


def dwell_channels(recording: Recording, calibration: Calibration, dwell: Dwell) -> tuple[np.ndarray, float]:
    """The dwell's calibrated channels: (n, 2) [accelerometer velocity m/s, strain tip deflection m] and the rate.

    Raises
    ------
    AnalysisInputError
        No accelerometer or strain channel, or no samples in the dwell.
    """
    acc, strain = recording.accelerometer_v, recording.strain_v
    if acc is None or strain is None:
        raise AnalysisInputError("the recording needs both the accelerometer and the strain-gauge channel")
    a = acc.between(dwell.start_s, dwell.end_s)
    s = strain.between(dwell.start_s, dwell.end_s)
    if a.values.size < 16 or s.values.size < 16:
        raise AnalysisInputError(f"dwell at {dwell.speed_set_mps:g} m/s: fewer than 16 samples")
    va, fs = a.uniform_values()
    sens = calibration.accelerometer_sensitivity_v_per_mps
    if not (math.isfinite(sens) and sens != 0.0 and math.isfinite(calibration.strain_factor_m_per_v)):
        raise AnalysisInputError("calibration: accelerometer sensitivity and strain factor must be finite, non-zero")
    vs = np.interp(a.times_s, s.times_s, s.values) if (s.values.size != a.values.size or not np.allclose(
        s.times_s, a.times_s)) else s.values
    return np.column_stack([va / sens, vs * calibration.strain_factor_m_per_v]), fs


def identify_recording(recording: Recording, calibration: Calibration, settle_s: float = 5.0,
                       min_duration_s: float = 4.0, warn: Callable[[str], None] | None = None, jobs: int = 1,
                       **options) -> tuple[list[DwellIdentification], list[SkippedDwell]]:
    """Identify every settled wind-on dwell of a run (module docstring).

    ``jobs`` > 1 identifies the dwells in that many processes at once (each with one BLAS thread): the same
    identifications, in the same order (each dwell's is a pure function of its samples), in less wall time
    where cores are free -- a campaign split over a cluster analyses every angle's recording at the end.
    """
    prepared, calls = _prepare(recording, calibration, settle_s, min_duration_s)
    return _collect(prepared, iter(_identify_all(calls, options, jobs)), warn)


_Prepared = list[tuple[Dwell, "tuple[np.ndarray, float] | str"]]


def _prepare(recording: Recording, calibration: Calibration, settle_s: float, min_duration_s: float
             ) -> tuple[_Prepared, list[tuple[Any, ...]]]:
    """The run's dwells, each with its calibrated channels or the reason it has none, and the identification
    calls of those that have them (in the dwells' order)."""
    if recording.tunnel is None:
        raise AnalysisInputError("the recording has no tunnel-state channel: cannot find the dwells")
    dwells = find_dwells(recording.tunnel, recording.events, settle_s, min_duration_s=min_duration_s)
    rho = recording.described("flow.air_density_kg_m3")
    rho = float(rho) if isinstance(rho, (int, float)) and math.isfinite(rho) and rho > 0 else DEFAULT_AIR_DENSITY_KG_M3
    prepared: _Prepared = []
    for d in dwells:
        if d.speed_set_mps <= 0.0:
            continue
        if recording.damage_touching(d.start_s, d.end_s):
            prepared.append((d, "data lost"))
            continue
        try:
            prepared.append((d, dwell_channels(recording, calibration, d)))
        except AnalysisInputError as exc:
            prepared.append((d, f"!{exc}"))
    calls = [(y_fs[0], y_fs[1], d.speed_set_mps, d.alpha_deg, rho) for d, y_fs in prepared if not isinstance(y_fs, str)]
    return prepared, calls


def _collect(prepared: _Prepared, outcomes: Iterator[DwellIdentification | str],
             warn: Callable[[str], None] | None) -> tuple[list[DwellIdentification], list[SkippedDwell]]:
    """The identified dwells and the skipped ones, from :func:`_prepare`'s list and the calls' outcomes."""
    out, skipped = [], []
    for d, y_fs in prepared:
        if y_fs == "data lost":
            skipped.append(SkippedDwell(d.speed_set_mps, d.alpha_deg, "data lost"))
            continue
        outcome = y_fs[1:] if isinstance(y_fs, str) else next(outcomes)
        if isinstance(outcome, DwellIdentification):
            out.append(outcome)
            continue
        skipped.append(SkippedDwell(d.speed_set_mps, d.alpha_deg, str(outcome)))
        if warn is not None:
            warn(f"dwell at {d.speed_set_mps:g} m/s, alpha {d.alpha_deg:g} deg not identified: {outcome}")
    return out, skipped


class DwellIdentifier:
    """:func:`identify_recording` of several recordings, each submitted as soon as it is read: with ``jobs`` > 1
    its dwells are identified in a pool of that many processes while the caller goes on (reads and analyses
    the next recording), and :meth:`results` has them all in the order submitted -- the same identifications,
    field for field, as :func:`identify_recording` of each in turn.

    A context manager: leaving it closes the pool (what was not collected is cancelled).

    Parameters
    ----------
    jobs : int
        Identification processes (1: each recording identified in :meth:`submit`, in this process).
    **options
        :func:`analysis.prediction.identify.identify_dwell`'s options.
    """

    def __init__(self, jobs: int = 1, **options: Any) -> None:
        self.jobs = max(1, int(jobs))
        self.options = options
        self._pool: Any = None
        # per recording: its dwells, its calls' outcomes (jobs 1) or futures (a pool), and its warn
        self._pending: list[tuple[_Prepared, list[Any], bool, Callable[[str], None] | None]] = []

    def __enter__(self) -> "DwellIdentifier":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def submit(self, recording: Recording, calibration: Calibration, settle_s: float = 5.0,
               min_duration_s: float = 4.0, warn: Callable[[str], None] | None = None) -> None:
        """Queue the recording's dwells (:func:`identify_recording`'s arguments; ``warn`` is called from
        :meth:`results`)."""
        import functools

        prepared, calls = _prepare(recording, calibration, settle_s, min_duration_s)
        if self.jobs == 1 or len(calls) < 2:
            self._pending.append((prepared, [_identify_one(c, self.options) for c in calls], False, warn))
        else:
            if self._pool is None:
                import multiprocessing
                from concurrent.futures import ProcessPoolExecutor

                self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=multiprocessing.get_context("fork"),
                                                 initializer=_one_blas_thread)
            one = functools.partial(_identify_one, options=self.options)
            self._pending.append((prepared, [self._pool.submit(one, c) for c in calls], True, warn))

    def discard_last(self) -> None:
        """Drop the recording submitted last (the caller found it has nothing to analyse)."""
        if self._pending:
            _, futures, pooled, _ = self._pending.pop()
            for f in futures if pooled else ():
                f.cancel()

    def results(self) -> tuple[list[DwellIdentification], list[SkippedDwell]]:
        """Every submitted recording's identified and skipped dwells, in the order submitted."""
        found: list[DwellIdentification] = []
        skipped: list[SkippedDwell] = []
        for prepared, outcomes, pooled, warn in self._pending:
            a, b = _collect(prepared, iter([f.result() for f in outcomes] if pooled else outcomes), warn)
            found += a
            skipped += b
        self._pending = []
        return found, skipped

    def close(self) -> None:
        """End the pool (pending identifications are cancelled)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        self._pending = []


def _identify_one(call: tuple[Any, ...], options: dict[str, Any]) -> DwellIdentification | str:
    """:func:`identify_dwell` of one dwell, or the reason it cannot be identified."""
    try:
        return identify_dwell(*call, **options)
    except AnalysisInputError as exc:
        return str(exc)


def _one_blas_thread() -> None:
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")


def _identify_all(calls: list[tuple[Any, ...]], options: dict[str, Any], jobs: int) -> list[DwellIdentification | str]:
    """Every call's outcome, in order; in ``jobs`` processes when there is more than one call."""
    jobs = max(1, min(int(jobs), len(calls)))
    if jobs == 1:
        return [_identify_one(c, options) for c in calls]
    import functools
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # fork: the children start with this process's modules (no re-import), and only the samples cross over
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("fork"),
                             initializer=_one_blas_thread) as pool:
        return list(pool.map(functools.partial(_identify_one, options=options), calls))


def group_by_alpha(dwells: Sequence[DwellIdentification], tol: float = 0.05) -> list[list[DwellIdentification]]:
    groups: list[list[DwellIdentification]] = []
    for d in sorted(dwells, key=lambda d: d.alpha_deg):
        if groups and abs(groups[-1][0].alpha_deg - d.alpha_deg) < tol:
            groups[-1].append(d)
        else:
            groups.append([d])
    return [sorted(g, key=lambda d: d.speed_mps) for g in groups]


def prediction_document(dwells: Sequence[DwellIdentification], skipped: Sequence[SkippedDwell] = (),
                        below_mps: float | None = None, below_fraction: float | None = None) -> dict[str, Any]:
    """The ``analysis predict-flutter --json`` document of identified dwells (grouped by angle).

    ``below_fraction`` F uses the dwells below F times the angle's highest dwell speed.
    """
    angles = [a.to_json() for a in predict_angles(dwells, below_mps, below_fraction)]
    return {"angles": angles, "skipped_dwells": [s.to_json() for s in skipped]}


def predict_angles(dwells: Sequence[DwellIdentification], below_mps: float | None = None,
                   below_fraction: float | None = None, band_hz: tuple[float, float] = (15.0, 40.0)
                   ) -> list[AnglePrediction]:
    """:func:`analysis.prediction.predict.predict_angle` per angle of the dwells (grouped within 0.05 deg)."""
    out = []
    for group in group_by_alpha(dwells):
        below = below_mps
        if below_fraction is not None:
            below = below_fraction * max(d.speed_mps for d in group)
        out.append(predict_angle(group, below_mps=below, band_hz=band_hz))
    return out


def predict_from_recording(recording: str | Path, calibration, *, below_mps: float | None = None,
                           below_fraction: float | None = None, rig: str | None = None, settle_s: float = 5.0,
                           warn: Callable[[str], None] | None = None) -> dict[str, Any]:
    """The ``analysis predict-flutter --json`` document of a recording file.

    Parameters
    ----------
    recording : str or Path
        MCAP recording of the DAQ.
    calibration : Calibration or str or Path
        The calibration, or its file (``analysis calibrate``).
    below_mps : float, optional
        Use the dwells below this speed, m/s.
    below_fraction : float, optional
        Or those below this fraction of each angle's highest dwell speed (0 < F <= 1).
    rig : str, optional
        Only this rig's runs.

    Returns
    -------
    dict
        ``{"angles": [{"alpha_deg", "below_mps", "predictions": [{"method", "flutter_speed_mps",
        "interval_90_mps", "lower_bound_90_mps", "dwells_used", "note"}], "identified": [{"speed_mps",
        "modes": [{"frequency_hz", "damping_ratio", "damping_ratio_sd", "frequency_hz_sd"}], ...}]}],
        "skipped_dwells": [...]}``.

    Raises
    ------
    AnalysisInputError
        A missing or unreadable file, both or a bad ``below_*``, no dwell identified, ``below_mps`` under every
        dwell.
    """
    from analysis.calibration.io import load_calibration
    from analysis.inputs.daq_input import load_recordings

    if below_mps is not None and below_fraction is not None:
        raise AnalysisInputError("give --below or --below-fraction, not both")
    if below_mps is not None and not (math.isfinite(below_mps) and below_mps > 0.0):
        raise AnalysisInputError(f"--below must be a positive speed in m/s, got {below_mps!r}")
    if below_fraction is not None and not (math.isfinite(below_fraction) and 0.0 < below_fraction <= 1.0):
        raise AnalysisInputError(f"--below-fraction must be in (0, 1], got {below_fraction!r}")
    cal = calibration if isinstance(calibration, Calibration) else load_calibration(calibration)
    path = Path(recording)
    if not path.exists():
        raise AnalysisInputError(f"{recording}: no such file")
    dwells: list[DwellIdentification] = []
    skipped: list[SkippedDwell] = []
    for rec in load_recordings(str(path), rig, warn=warn):
        if rec.tunnel is None or rec.accelerometer_v is None:
            continue
        d, s = identify_recording(rec, cal, settle_s=settle_s, warn=warn)
        dwells += d
        skipped += s
    if not dwells:
        reasons = "; ".join(f"{s.speed_mps:g} m/s: {s.reason}" for s in skipped) or "no settled wind-on dwell"
        raise AnalysisInputError(f"{recording}: no dwell could be identified ({reasons})")
    if below_mps is not None and all(d.speed_mps >= below_mps for d in dwells):
        raise AnalysisInputError(f"--below {below_mps:g} m/s is under every dwell ("
                                 + ", ".join(f"{d.speed_mps:g}" for d in sorted(dwells, key=lambda d: d.speed_mps))
                                 + " m/s): nothing to predict from")
    return prediction_document(dwells, skipped, below_mps, below_fraction)
