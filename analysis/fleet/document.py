"""Reading a fleet's ``fleet.json`` (written by ``tunnel-sim fleet``): a file from outside, checked before use.

Only ``fleet.json`` is read, never the members' folders. A missing, oversized, non-UTF-8, non-strict-JSON or
malformed file is an :class:`~analysis.inputs.recording.AnalysisInputError` naming it. The result is one
:class:`ResultRow` per member and angle, the plain records the statistics (:mod:`analysis.fleet.statistics`)
work on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from analysis.inputs.recording import AnalysisInputError
from daq.wire import strict_json

__all__ = ["FleetData", "ResultRow", "Prediction", "load_fleet", "fleet_from_document", "MAX_FLEET_BYTES"]

MAX_FLEET_BYTES = 64 << 20
"""Largest fleet.json read, bytes (10 000 members of a few angles are a few MB)."""

_FLEET_FORMAT = "tunnel-sim-fleet/1"


@dataclass(frozen=True)
class Prediction:
    """One flutter prediction of a member at an angle: speed (m/s, None: no crossing) and its 90 % interval."""

    method: str
    flutter_speed_mps: float | None
    interval_90_mps: tuple[float, float] | None


@dataclass(frozen=True)
class ResultRow:
    """One member's result at one angle.

    Attributes
    ----------
    member : str
        The member's name.
    seed : int
    overrides : dict
        ``{dotted key: value}`` of the member's ``--vary`` values.
    alpha_deg : float
    onset_speed_mps, onset_frequency_hz : float or None
        The measured onset (None: not found).
    model_flutter_speed_mps : float or None
        The model's flutter speed for the member's configuration at this angle.
    predictions : tuple of Prediction
    """

    member: str
    seed: int
    overrides: dict[str, Any]
    alpha_deg: float
    onset_speed_mps: float | None
    onset_frequency_hz: float | None
    model_flutter_speed_mps: float | None
    predictions: tuple[Prediction, ...] = ()


@dataclass
class FleetData:
    """What ``fleet.json`` says: the fleet's ``--vary`` keys, its members' statuses, and the result rows."""

    source: str
    vary_keys: tuple[str, ...]
    model: str
    n_members: int
    statuses: dict[str, int]
    failed: list[tuple[str, str]]
    rows: list[ResultRow] = field(default_factory=list)


def _num(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def _bad(source: str, what: str) -> AnalysisInputError:
    return AnalysisInputError(f"{source}: not a fleet file: {what}")


def _predictions(raw: Any) -> tuple[Prediction, ...]:
    out = []
    for p in raw if isinstance(raw, list) else []:
        if not isinstance(p, dict):
            continue
        iv = p.get("interval_90_mps")
        interval = None
        if isinstance(iv, (list, tuple)) and len(iv) == 2 and _num(iv[0]) is not None and _num(iv[1]) is not None:
            lo, hi = float(iv[0]), float(iv[1])
            interval = (min(lo, hi), max(lo, hi))
        out.append(Prediction(str(p.get("method", "")), _num(p.get("flutter_speed_mps")), interval))
    return tuple(out)


def fleet_from_document(doc: Any, source: str = "fleet.json") -> FleetData:
    """Build :class:`FleetData` from a parsed fleet document (checked: a malformed one raises, naming ``source``)."""
    if not isinstance(doc, dict) or doc.get("format") != _FLEET_FORMAT:
        raise _bad(source, f"no \"format\": \"{_FLEET_FORMAT}\"")
    identity, members = doc.get("identity"), doc.get("members")
    if not isinstance(identity, dict) or not isinstance(members, list):
        raise _bad(source, "no identity or members list")
    vary = identity.get("vary") if isinstance(identity.get("vary"), dict) else {}
    data = FleetData(source, tuple(str(k) for k in vary), str(identity.get("model", "")), len(members), {}, [])
    for i, m in enumerate(members):
        if not isinstance(m, dict) or not isinstance(m.get("name"), str) or not isinstance(m.get("status"), str):
            raise _bad(source, f"member {i} has no name or status")
        status = m["status"]
        data.statuses[status] = data.statuses.get(status, 0) + 1
        if status == "failed":
            data.failed.append((m["name"], str(m.get("reason") or "")))
        if status != "complete":
            continue
        overrides = m.get("overrides") if isinstance(m.get("overrides"), dict) else {}
        seed = m.get("seed")
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise _bad(source, f"member {m['name']!r} has no integer seed")
        for r in m.get("results") or []:
            if not isinstance(r, dict) or _num(r.get("alpha_deg")) is None:
                continue
            data.rows.append(ResultRow(m["name"], seed, dict(overrides), float(r["alpha_deg"]),
                                       _num(r.get("onset_speed_mps")), _num(r.get("onset_frequency_hz")),
                                       _num(r.get("model_flutter_speed_mps")), _predictions(r.get("predictions"))))
    return data


def load_fleet(path: str | Path) -> FleetData:
    """Read ``fleet.json`` (or the fleet folder holding it).

    Raises
    ------
    AnalysisInputError
        Missing, unreadable, too large, not UTF-8, not strict JSON, or not a fleet document.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "fleet.json"
    source = str(p)
    try:
        size = p.stat().st_size
        if size > MAX_FLEET_BYTES:
            raise AnalysisInputError(f"{source}: {size} bytes; at most {MAX_FLEET_BYTES} are read")
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise AnalysisInputError(f"{source}: no such file (is it a fleet folder of tunnel-sim fleet?)") from None
    except OSError as exc:
        raise AnalysisInputError(f"{source}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise AnalysisInputError(f"{source}: not UTF-8 text") from None

    try:  # bounded in size and nesting, no NaN/Infinity, no key twice (daq.wire.strict_json)
        doc = strict_json.loads_bounded(text, str(source), MAX_FLEET_BYTES)
    except strict_json.JsonInputError as exc:
        raise AnalysisInputError(f"{exc} (not strict JSON)") from None
    return fleet_from_document(doc, source)
