"""The clearance campaign's analysis process: JSON lines in on stdin, JSON lines out on stdout.

``python -m analysis.clearance.service`` answers one line per request line, in order:

- ``{"op": "calibrate", "record": PATH}`` -> ``{"ok": true, "calibration": {...}}``: the calibration records
  (piston, static load) as ``analysis calibrate`` does it (:func:`analysis.calibration.records.calibrate_recording`);
- ``{"op": "identify", "record": PATH, "key": K}`` -> ``{"ok": true, "identification": {...}, "settled_s":
  [t0, t1]}``: the record's settled dwell (the segmentation of ``analysis report``), calibrated, both
  channels, identified; kept under ``K`` (a later record with
  the same key, the dwell extended, replaces it) — :func:`analysis.prediction.recording.identify_recording`,
  the identification of ``analysis predict-flutter``;
- ``{"op": "predict", "alpha_deg": A}`` -> ``{"ok": true, "predictions": [...]}``: every method of
  :func:`analysis.prediction.predict_flutter` on the dwells kept at that angle;
- ``{"op": "quit"}`` ends the process.

Anything wrong (a request that is not such an object, a record that does not load, a dwell that cannot be
identified, nothing to predict from) is ``{"ok": false, "error": "<one line>"}``; the process goes on. The
requests come from the campaign that started it, but are checked like any input.
"""

from __future__ import annotations

import json
import math
import sys
from typing import IO, Any

from analysis.calibration.factors import Calibration
from analysis.calibration.io import calibration_to_dict
from analysis.calibration.records import calibrate_recording
from analysis.clearance.records import last_dwell, load_record
from analysis.inputs.recording import AnalysisInputError

__all__ = ["ClearanceAnalyst", "serve", "main", "MAX_REQUEST_CHARS"]

MAX_REQUEST_CHARS = 4096
"""Longest request line read, characters."""


def _finite_or_none(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite_or_none(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite_or_none(v) for v in x]
    return x


def _prediction_to_json(p: Any) -> dict[str, Any]:
    """One :class:`analysis.prediction.FlutterPrediction` as the plan reads it."""
    interval = p.interval_90_mps
    return {"method": p.method, "flutter_speed_mps": p.flutter_speed_mps,
            "interval_90_mps": None if interval is None else [float(interval[0]), float(interval[1])],
            "lower_bound_90_mps": p.lower_bound_90_mps, "dwells_used": [float(u) for u in p.dwells_used],
            "note": p.note}


class ClearanceAnalyst:
    """The state of the analysis between requests: the calibration and the identified dwells per angle."""

    def __init__(self) -> None:
        self.calibration: Calibration | None = None
        self.dwells: dict[str, Any] = {}

    def calibrate(self, record: str) -> dict[str, Any]:
        rec = load_record(record)
        self.calibration = calibrate_recording(rec.recording).calibration
        return {"calibration": calibration_to_dict(self.calibration)}

    def identify(self, record: str, key: str) -> dict[str, Any]:
        from analysis.prediction.recording import identify_recording

        if self.calibration is None:
            raise AnalysisInputError("identify before calibrate: the dwells are identified from calibrated signals")
        rec = load_record(record)
        dwell = last_dwell(rec)
        self.dwells.pop(key, None)
        # the identification of ``analysis predict-flutter``: the same segmentation, channels and settings
        found, skipped = identify_recording(rec.recording, self.calibration)
        mine = [d for d in found if abs(d.speed_mps - dwell.speed_set_mps) < 1e-6]
        if not mine:
            why = "; ".join(s.reason for s in skipped) or "no dwell identified"
            raise AnalysisInputError(f"dwell at {dwell.speed_set_mps:g} m/s not identified: {why}")
        self.dwells[key] = mine[-1]
        return {"identification": mine[-1].to_json(), "settled_s": [dwell.start_s, dwell.end_s]}

    def predict(self, alpha_deg: float) -> dict[str, Any]:
        from analysis.prediction import predict_flutter

        at = sorted((d for d in self.dwells.values() if abs(d.alpha_deg - alpha_deg) < 0.05),
                    key=lambda d: d.speed_mps)
        if not at:
            raise AnalysisInputError(f"no identified dwell at {alpha_deg:g} deg to predict from")
        return {"predictions": [_prediction_to_json(p) for p in predict_flutter(at)]}

    def handle(self, line: str) -> dict[str, Any] | None:
        """One request line -> its reply (None for ``quit``)."""
        if len(line) > MAX_REQUEST_CHARS:
            return {"ok": False, "error": f"request of {len(line)} characters; at most {MAX_REQUEST_CHARS}"}
        try:
            req = json.loads(line)
        except (json.JSONDecodeError, RecursionError, ValueError) as exc:
            return {"ok": False, "error": f"request is not JSON: {str(exc)[:120]}"}
        if not isinstance(req, dict) or not isinstance(req.get("op"), str):
            return {"ok": False, "error": 'request must be a JSON object with a string "op"'}
        op = req["op"]
        try:
            if op == "quit":
                return None
            if op == "calibrate":
                out = self.calibrate(_string(req, "record"))
            elif op == "identify":
                out = self.identify(_string(req, "record"), _string(req, "key"))
            elif op == "predict":
                a = req.get("alpha_deg")
                if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
                    raise AnalysisInputError("predict needs a finite number alpha_deg")
                out = self.predict(float(a))
            else:
                return {"ok": False, "error": f"unknown op {op[:40]!r} (calibrate, identify, predict, quit)"}
        except AnalysisInputError as exc:
            return {"ok": False, "error": str(exc).splitlines()[0][:400] if str(exc) else "input error"}
        except Exception as exc:  # noqa: BLE001 - one bad dwell must not end the campaign's analysis
            return {"ok": False, "error": f"{type(exc).__name__} in {op}: {str(exc).splitlines()[0][:300] if str(exc) else ''}"}
        return {"ok": True, **_finite_or_none(out)}


def _string(req: dict[str, Any], name: str) -> str:
    v = req.get(name)
    if not isinstance(v, str) or not v:
        raise AnalysisInputError(f"request needs a string {name!r}")
    return v


def serve(stdin: IO[str], stdout: IO[str]) -> int:
    """Answer request lines until ``quit`` or the end of input; 0."""
    analyst = ClearanceAnalyst()
    for line in stdin:
        if not line.strip():
            continue
        reply = analyst.handle(line.strip())
        if reply is None:
            break
        stdout.write(json.dumps(reply, allow_nan=False) + "\n")
        stdout.flush()
    return 0


def main() -> int:
    return serve(sys.stdin, sys.stdout)


if __name__ == "__main__":
    raise SystemExit(main())
