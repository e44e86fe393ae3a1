"""The model's flutter speed for a member's configuration: ``tunnel-sim flutter --json``, once per distinct
configuration, aerodynamic model and angle (a task of its own on the cluster, like the members)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["model_flutter"]


def model_flutter(config_toml: str, model: str, alpha_deg: float, timeout_s: float = 1800.0,
                  python: str | None = None) -> dict[str, Any]:
    """``{"flutter_speed_mps", "flutter_frequency_hz", "status"}`` of the configuration at ``alpha_deg``.

    ``status`` is the search's (``found``, ``stable``...) or ``failed: <why>``; the speed is None unless found.
    """
    with tempfile.TemporaryDirectory(prefix="tsfleet-flutter-") as tmp:
        cfg = Path(tmp) / "config.toml"
        cfg.write_text(config_toml, encoding="utf-8")
        cmd = [python or sys.executable, "-m", "tunnel_sim.cli", "flutter", "--json", "--model", model,
               "--alpha", repr(float(alpha_deg)), "--config", str(cfg)]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL)
        except subprocess.TimeoutExpired:
            return {"flutter_speed_mps": None, "flutter_frequency_hz": None, "status": "failed: timed out"}
    try:
        doc = json.loads(proc.stdout)
    except ValueError:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {"flutter_speed_mps": None, "flutter_frequency_hz": None,
                "status": f"failed: exit {proc.returncode}: {last[:200]}"}
    speed = doc.get("flutter_speed_mps")
    found = doc.get("status") == "found" and isinstance(speed, (int, float)) and math.isfinite(speed)
    return {"flutter_speed_mps": float(speed) if found else None,
            "flutter_frequency_hz": doc.get("flutter_frequency_hz") if found else None,
            "status": str(doc.get("status"))}
