"""Calibration files: a :class:`~analysis.calibration.factors.Calibration` as JSON, with a format tag and checks.

The file is a JSON object ``{"format": "vwt-calibration", "version": 1, "calibration": {...}}`` whose inner
object holds the :class:`Calibration` fields by name (SI units in the names). Unknown or missing fields and
wrong types are reported with the field's name.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from analysis.calibration.factors import Calibration
from analysis.inputs.recording import AnalysisInputError
from daq.wire import strict_json

__all__ = ["FORMAT", "VERSION", "calibration_to_dict", "calibration_from_dict", "save_calibration", "load_calibration"]

FORMAT = "vwt-calibration"
VERSION = 1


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
        return Calibration(**body)
    except AnalysisInputError as exc:
        raise AnalysisInputError(f"{origin}: {exc}") from None
    except TypeError as exc:
        raise AnalysisInputError(f"{origin}: {exc}") from None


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
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise AnalysisInputError(f"{path}: cannot read calibration file: {exc.strerror}") from None
    try:
        data = strict_json.loads(text)
    except ValueError as exc:  # bad syntax, a key twice, NaN
        raise AnalysisInputError(f"{path}: not valid JSON: {exc}") from None
    return calibration_from_dict(data, str(path))
