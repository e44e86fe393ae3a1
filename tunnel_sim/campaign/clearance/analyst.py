"""The predictor of the clearance loop: calibration, identification and prediction after each dwell.

The loop takes any object with the :class:`Predictor` methods (tests pass their own). The real one,
:class:`ServicePredictor`, runs the analysis (``python -m analysis.clearance.service``: the same code as
``analysis calibrate`` and ``analysis predict-flutter``) in its own process and talks to it in JSON lines, as
the campaign runs the other analysis steps as processes: the tunnel package never imports the analysis.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any, Protocol

from tunnel_sim.campaign.clearance.planner import MethodPrediction
from tunnel_sim.campaign.options import CampaignError
from tunnel_sim.campaign.processes import python_module_command

__all__ = ["Predictor", "PredictorError", "ServicePredictor", "method_predictions"]


class PredictorError(RuntimeError):
    """One request could not be answered (a dwell that cannot be identified, nothing to predict from)."""


class Predictor(Protocol):
    """What the clearance loop asks after each dwell (records: :mod:`tunnel_sim.campaign.clearance.link`)."""

    def calibrate(self, record: Path) -> dict[str, Any]:
        """Calibrate from the calibration record; the calibration as a dict."""
        ...

    def identify(self, record: Path, key: str) -> dict[str, Any]:
        """Identify the record's dwell (kept under ``key``, replacing an earlier one); ``{"identification":
        {"speed_mps", "modes": [...]}, "settled_s": [t0, t1]}``. Raises :class:`PredictorError`."""
        ...

    def predict(self, alpha_deg: float) -> list[dict[str, Any]]:
        """Every method's prediction from the dwells kept at ``alpha_deg`` (``FlutterPrediction`` fields).
        Raises :class:`PredictorError`."""
        ...

    def close(self) -> None:
        ...


def method_predictions(docs: list[dict[str, Any]]) -> list[MethodPrediction]:
    """The planner's view of the predictions (entries that do not have the fields are skipped)."""
    out = []
    for d in docs:
        try:
            interval = d.get("interval_90_mps")
            out.append(MethodPrediction(str(d["method"]), d.get("flutter_speed_mps"),
                                        None if interval is None else (float(interval[0]), float(interval[1])),
                                        d.get("lower_bound_90_mps"), str(d.get("note", ""))))
        except (KeyError, TypeError, ValueError, IndexError):
            continue
    return out


class ServicePredictor:
    """:mod:`analysis.clearance.service` in its own process (its stderr in ``log``)."""

    def __init__(self, log: Path) -> None:
        self.log = log
        self._log_fh = log.open("w", encoding="utf-8")
        self.proc = subprocess.Popen(python_module_command("analysis.clearance.service"), stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self._log_fh, text=True, bufsize=1)

    def _ask(self, request: dict[str, Any]) -> dict[str, Any]:
        assert self.proc.stdin is not None and self.proc.stdout is not None
        try:
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
            line = self.proc.stdout.readline()
        except (BrokenPipeError, OSError):
            line = ""
        if not line:
            tail = self.log.read_text(encoding="utf-8", errors="replace").strip().splitlines()[-5:]
            raise CampaignError(f"the clearance analysis process ended (exit {self.proc.poll()}); {self.log}:\n    "
                                + "\n    ".join(tail))
        try:
            reply = json.loads(line)
        except json.JSONDecodeError:
            raise CampaignError(f"the clearance analysis process answered something that is not JSON: {line[:80]!r}") \
                from None
        if not reply.get("ok"):
            raise PredictorError(str(reply.get("error", "no error text")))
        return reply

    def calibrate(self, record: Path) -> dict[str, Any]:
        try:
            return self._ask({"op": "calibrate", "record": str(record)})["calibration"]
        except PredictorError as exc:
            raise CampaignError(f"the calibration from the campaign's calibration record failed: {exc}") from None

    def identify(self, record: Path, key: str) -> dict[str, Any]:
        return self._ask({"op": "identify", "record": str(record), "key": key})

    def predict(self, alpha_deg: float) -> list[dict[str, Any]]:
        return list(self._ask({"op": "predict", "alpha_deg": float(alpha_deg)})["predictions"])

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.write(json.dumps({"op": "quit"}) + "\n")
                self.proc.stdin.close()
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired, ValueError):
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log_fh.close()
