"""A member's results, read from its campaign folder (``summary.json``, and ``flutter.json`` for predictions).

Per angle: the measured onset (``onset_speed_mps``, ``onset_frequency_hz``, its uncertainty) and, when the
member's analysis made them, the flutter predictions with their 90 % intervals (``predictions``: the
``analysis predict-flutter`` form, ``{"method", "flutter_speed_mps", "interval_90_mps", "lower_bound_90_mps"}``,
taken from the summary row or from the onset document's angle when either holds them; absent otherwise).
A member that flew the clearance plan (``clearance.json``) gives the plan's own final predictions instead, and
``clearance``: the speeds it flew (m/s, in order), its simulated seconds at that angle and why it stopped.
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


def _same_angle(a: Any, alpha: float) -> bool:
    return isinstance(a, dict) and _number(a.get("alpha_deg")) is not None and abs(float(a["alpha_deg"]) - alpha) < 1e-9


def _clearance_outcome(angle: dict[str, Any]) -> dict[str, Any]:
    dwells = angle.get("dwells") if isinstance(angle.get("dwells"), list) else []
    speeds = [_number(d.get("speed_mps")) for d in dwells if isinstance(d, dict)]
    return {"speeds_flown_mps": [u for u in speeds if u is not None],
            "simulated_s": _number(angle.get("simulated_s")), "stop_reason": str(angle.get("stop_reason", ""))[:300]}


def member_results(folder: Path) -> list[dict[str, Any]]:
    """Per angle of the member's campaign (and rig), its results; empty if the summary is not there."""
    summary = _read(folder / "summary.json")
    onset = _read(folder / "flutter.json")
    onset_angles = onset.get("angles", []) if isinstance(onset, dict) else []
    clearance = _read(folder / "clearance.json") if (folder / "clearance.json").exists() else None
    clearance_angles = clearance.get("angles", []) if isinstance(clearance, dict) else []
    rows = summary.get("summary", []) if isinstance(summary, dict) else []
    out = []
    for row in rows:
        if not isinstance(row, dict) or _number(row.get("alpha_deg")) is None:
            continue
        alpha = float(row["alpha_deg"])
        angle = next((a for a in onset_angles if _same_angle(a, alpha)), None)
        flown = next((a for a in clearance_angles if _same_angle(a, alpha)), None)
        result = {"rig": row.get("rig"), "alpha_deg": alpha,
                  "onset_speed_mps": _number(row.get("onset_speed_mps")),
                  "onset_uncertainty_mps": _number(row.get("onset_uncertainty_mps")),
                  "onset_frequency_hz": _number(row.get("onset_frequency_hz"))}
        if flown is not None:
            preds = _predictions({"predictions": flown.get("final_predictions")})
            result["clearance"] = _clearance_outcome(flown)
        else:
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
