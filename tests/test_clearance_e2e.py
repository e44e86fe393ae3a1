"""``tunnel-sim campaign --clearance`` end to end (the real identification and prediction in the loop), and its
bad input. The truth (the model's flutter speed, ``tunnel-sim flutter --json``) is used only to check."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(*args: str, timeout_s: float = 900.0) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "tunnel_sim.cli", *args], capture_output=True, text=True,
                          env=env, timeout=timeout_s, cwd=REPO)


@pytest.mark.parametrize("extra, says", [
    (["--paper"], "--paper does not go with --clearance"),
    (["--speeds", "30:40:2"], "--speeds does not go with --clearance"),
    (["--realtime"], "--realtime does not go with --clearance"),
    (["--workers", "2"], "--workers does not go with --clearance"),
    (["--rigs", "a,b"], "one rig"),
    (["--clearance-config", "/nonexistent.toml"], "cannot read"),
    (["--alphas", "40"], "outside the allowed range"),  # the shared range parser, before the mount's check
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, extra, says):
    proc = _run("campaign", "--clearance", "--out", str(tmp_path / "x"), *extra, timeout_s=60)
    assert proc.returncode == 2, proc.stderr
    assert says in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x" / "recording.mcap").exists()


def test_clearance_config_needs_clearance(tmp_path):
    proc = _run("campaign", "--clearance-config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "x"), timeout_s=60)
    assert proc.returncode == 2 and "needs --clearance" in proc.stderr


def test_bad_clearance_table_names_the_key(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[clearance]\nbound_fraction = 2.0\n")
    proc = _run("campaign", "--clearance", "--clearance-config", str(cfg), "--out", str(tmp_path / "x"), timeout_s=60)
    assert proc.returncode == 2 and "clearance.bound_fraction" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_clearance_campaign_rom_stays_below_the_model_flutter_speed(tmp_path):
    """A one-angle ROM clearance campaign on loopback (about a minute on two idle cores; run with
    ``pytest -m slow tests/test_clearance_e2e.py``): it ends by itself, never having flown at or above the
    model's flutter speed, with the recording, calibration, plan table and report at the top of ``--out``."""
    truth = _run("flutter", "--json", "--model", "rom", "--alpha", "0", timeout_s=120)
    u_f = json.loads(truth.stdout)["flutter_speed_mps"]
    out = tmp_path / "c"
    proc = _run("campaign", "--clearance", "--model", "rom", "--alphas", "0", "--seed", "3", "--no-theory",
                "--no-replay", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    for name in ("recording.mcap", "calibration.json", "clearance.json", "summary.json"):
        assert (out / name).exists(), name
    doc = json.loads((out / "clearance.json").read_text())
    (angle,) = doc["angles"]
    flown = [d["speed_mps"] for d in angle["dwells"]]
    assert angle["rows"][-1]["action"] == "stop" and angle["stop_reason"]
    assert max(flown) < u_f, (flown, u_f, angle["stop_reason"])
    assert "## Clearance plan" in (out / "report" / "report.md").read_text()
    # every flown dwell was identified from both channels, and predicted from
    assert all(r.get("identified") for r in angle["rows"] if r["action"] != "stop")
