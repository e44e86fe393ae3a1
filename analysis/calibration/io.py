"""Calibration files: a :class:`~analysis.calibration.factors.Calibration` as JSON, with a format tag and checks.

The file is a JSON object ``{"format": "vwt-calibration", "version": 1, "calibration": {...}}`` whose inner
object holds the :class:`Calibration` fields by name (SI units in the names). Unknown or missing fields and
wrong types are reported with the field's name.

The file is an input from outside: it is read only if it is a regular file of at most
:data:`MAX_CALIBRATION_BYTES`, nested at most :data:`MAX_CALIBRATION_DEPTH` deep (strict JSON,
:func:`daq.wire.strict_json.load_file`), and its factors must be plausible (:func:`check_plausible`): finite,
the sensitivity and the strain factor non-zero and within a factor :data:`PLAUSIBLE_FACTOR` of the rig's
nominal values (:data:`NOMINAL`), their uncertainties below the values themselves, the AC-coupling corner
and the baseline within the instruments' ranges. A file that fails is refused with a one-line message naming
the file and the field ("bad calibration file").
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import AnalysisInputError
from daq.wire import strict_json

__all__ = ["FORMAT", "VERSION", "calibration_to_dict", "calibration_from_dict", "save_calibration", "load_calibration",
           "check_plausible", "NOMINAL", "PLAUSIBLE_FACTOR", "MAX_CALIBRATION_BYTES", "MAX_CALIBRATION_DEPTH"]

FORMAT = "vwt-calibration"
VERSION = 1

MAX_CALIBRATION_BYTES = 1024 * 1024
"""Largest calibration file read, bytes (a real one is under 1 kB)."""

MAX_CALIBRATION_DEPTH = 8
"""Deepest nesting of a calibration file read (a real one has 2)."""

NOMINAL = {"accelerometer_sensitivity_v_per_mps": 1.0, "strain_factor_m_per_v": 0.0363}
"""Magnitudes of the rig's nominal factors: the accelerometer's 1 V/(m/s) and the strain gauge's tip factor
(2.39 mm plate, gauge factor 2, 5 V bridge, gain 1000) of the calibration fixture, -0.0363 m/V measured."""

PLAUSIBLE_FACTOR = 1000.0
"""A factor's magnitude must lie within ``[nominal / F, nominal * F]``: three decades of amplifier gain or
sensor either way, beyond which the file is a mistake (wrong units, a corrupted value), not a rig."""

_AC_COUPLING_MAX_HZ = 50.0
"""Largest AC-coupling corner accepted, Hz (the instrument configuration's bound)."""

_BASELINE_MAX_V = 1000.0
"""Largest unloaded strain reading accepted in magnitude, V (the digitiser's largest range)."""


def check_plausible(cal: Calibration, origin: str = "calibration") -> Calibration:
    """``cal`` if its factors are plausible for the rig (see the module's description), else an error.

    Raises
    ------
    AnalysisInputError
        ``"<origin>: bad calibration file: calibration.<field> ..."`` for the first implausible field.
    """
    def bad(name: str, why: str) -> AnalysisInputError:
        return AnalysisInputError(f"{origin}: bad calibration file: calibration.{name} = {getattr(cal, name)!r} {why}")

    for name, nominal in NOMINAL.items():
        value = abs(getattr(cal, name))
        if not nominal / PLAUSIBLE_FACTOR <= value <= nominal * PLAUSIBLE_FACTOR:
            raise bad(name, f"is not within a factor {PLAUSIBLE_FACTOR:g} of the nominal magnitude {nominal:g}")
        unc_name = name.replace("_v_per_mps", "_uncertainty_v_per_mps").replace("_m_per_v", "_uncertainty_m_per_v")
        unc = getattr(cal, unc_name)
        if not (math.isfinite(unc) and 0.0 <= unc < value):
            raise bad(unc_name, f"must be >= 0 and below |{name}| = {value:g}")
    if not 0.0 <= cal.accelerometer_ac_coupling_hz <= _AC_COUPLING_MAX_HZ:
        raise bad("accelerometer_ac_coupling_hz", f"must lie in [0, {_AC_COUPLING_MAX_HZ:g}] Hz")
    if not abs(cal.strain_baseline_v) <= _BASELINE_MAX_V:
        raise bad("strain_baseline_v", f"must lie within +/- {_BASELINE_MAX_V:g} V")
    return cal


def calibration_to_dict(cal: Calibration) -> dict[str, Any]:
    """The file's JSON object for ``cal``."""
    return {"format": FORMAT, "version": VERSION, "calibration": dataclasses.asdict(cal)}


def calibration_from_dict(data: Any, origin: str = "calibration") -> Calibration:
    """Parse the file's JSON object.

    Raises
    ------
    AnalysisInputError
        If the format tag, version or a field is wrong; the message names ``origin`` and the field.
    """
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise AnalysisInputError(f"{origin}: not a calibration file (expected \"format\": \"{FORMAT}\")")
    if data.get("version") != VERSION:
        raise AnalysisInputError(f"{origin}: unsupported calibration version {data.get('version')!r} (expected {VERSION})")
    body = data.get("calibration")
    if not isinstance(body, dict):
        raise AnalysisInputError(f"{origin}: \"calibration\" must be an object")
    known = {f.name: f for f in dataclasses.fields(Calibration)}
    unknown = sorted(set(body) - set(known))
    if unknown:
        raise AnalysisInputError(f"{origin}: unknown calibration field(s) {', '.join(unknown)}")
    required = [n for n, f in known.items() if f.default is dataclasses.MISSING]
    missing = [n for n in required if n not in body]
    if missing:
        raise AnalysisInputError(f"{origin}: missing calibration field(s) {', '.join(missing)}")
    try:
        cal = Calibration(**body)
    except AnalysisInputError as exc:
        raise AnalysisInputError(f"{origin}: bad calibration file: {exc}") from None
    except TypeError as exc:
        raise AnalysisInputError(f"{origin}: bad calibration file: {exc}") from None
    return check_plausible(cal, origin)


def save_calibration(cal: Calibration, path: str | Path) -> None:
    """Write ``cal`` to ``path`` as JSON (overwrites)."""
    Path(path).write_text(strict_json.dumps(calibration_to_dict(cal), indent=2) + "\n", encoding="utf-8")


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file.

    Raises
    ------
    AnalysisInputError
        If the file cannot be read, is not JSON, or is not a valid calibration.
    """
    path = Path(path)
    try:
        data = strict_json.load_file(path, "bad calibration file", MAX_CALIBRATION_BYTES, MAX_CALIBRATION_DEPTH)
    except FileNotFoundError:
        raise AnalysisInputError(f"{path}: cannot read calibration file: no such file") from None
    except strict_json.JsonInputError as exc:
        raise AnalysisInputError(str(exc)) from None
    return calibration_from_dict(data, str(path))
