"""A member's results, read from its campaign folder (``summary.json``, and ``flutter.json`` for predictions).

Per angle: the measured onset (``onset_speed_mps``, ``onset_frequency_hz``, its uncertainty) and, when the
member's analysis made them, the flutter predictions with their 90 % intervals (``predictions``: the
``analysis predict-flutter`` form, ``{"method", "flutter_speed_mps", "interval_90_mps", "lower_bound_90_mps"}``,
taken from the summary row or from the onset document's angle when either holds them; absent otherwise).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from daq.wire import strict_json

__all__ = ["member_results", "first_failure"]


def _number(x: Any) -> float | None:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def _predictions(*sources: Any) -> list[dict[str, Any]] | None:
    for src in sources:
        if not isinstance(src, dict):
            continue
        preds = src.get("predictions")
        if not isinstance(preds, list):
            continue
        out = []
        for p in preds:
            if not isinstance(p, dict):
                continue
            interval = p.get("interval_90_mps")
            lo_hi = ([_number(interval[0]), _number(interval[1])]
                     if isinstance(interval, (list, tuple)) and len(interval) == 2 else None)
            if lo_hi is not None and None in lo_hi:
                lo_hi = None
            out.append({"method": str(p.get("method", "")), "flutter_speed_mps": _number(p.get("flutter_speed_mps")),
                        "interval_90_mps": lo_hi, "lower_bound_90_mps": _number(p.get("lower_bound_90_mps"))})
        return out
    return None


def _read(path: Path) -> Any:
    try:
        return strict_json.load_file(path, "member result")
    except (OSError, ValueError):
        return None


def member_results(folder: Path) -> list[dict[str, Any]]:
    """Per angle of the member's campaign (and rig), its results; empty if the summary is not there."""
    summary = _read(folder / "summary.json")
    onset = _read(folder / "flutter.json")
    onset_angles = onset.get("angles", []) if isinstance(onset, dict) else []
    rows = summary.get("summary", []) if isinstance(summary, dict) else []
    out = []
    for row in rows:
        if not isinstance(row, dict) or _number(row.get("alpha_deg")) is None:
            continue
        alpha = float(row["alpha_deg"])
        angle = next((a for a in onset_angles if isinstance(a, dict) and _number(a.get("alpha_deg")) is not None
                      and abs(float(a["alpha_deg"]) - alpha) < 1e-9), None)
        result = {"rig": row.get("rig"), "alpha_deg": alpha,
                  "onset_speed_mps": _number(row.get("onset_speed_mps")),
                  "onset_uncertainty_mps": _number(row.get("onset_uncertainty_mps")),
                  "onset_frequency_hz": _number(row.get("onset_frequency_hz"))}
        preds = _predictions(row, angle)
        if preds is not None:
            result["predictions"] = preds
        out.append(result)
    return out


def first_failure(log_path: Path, prefix: str = "tunnel-sim") -> str:
    """The first line of a member's log that reports a failure (the campaign's one-line error), else its last."""
    try:
        lines = [ln.strip() for ln in log_path.read_text(encoding="utf-8", errors="replace").splitlines() if ln.strip()]
    except OSError:
        return "(no log)"
    for ln in lines:
        if ln.startswith(prefix + " campaign:") or ln.startswith(prefix + ":") or "FAILED" in ln:
            return ln[:300]
    return lines[-1][:300] if lines else "(empty log)"
