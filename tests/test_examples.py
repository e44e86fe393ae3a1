"""Every script in examples/ runs, in a fresh temporary directory, and writes what its docstring says.

Run as a user would: ``python examples/<name>.py`` with the current directory elsewhere (outputs go there),
the package importable. The campaign example takes up to two minutes on a fresh install: marked slow
(``pytest -m slow tests/test_examples.py``).
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _run(name: str, cwd: Path, timeout_s: float = 300.0) -> str:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, str(EXAMPLES / name)], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout_s)
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def test_every_example_is_tested():
    tested = set(re.findall(r'_run\("([a-z_]+\.py)"', Path(__file__).read_text()))
    assert {p.name for p in EXAMPLES.glob("*.py")} <= tested, "an example without a test"
    assert len(list(EXAMPLES.glob("*.py"))) >= 6


def test_modes_and_vg(tmp_path):
    out = _run("modes_and_vg.py", tmp_path)
    freqs = [float(x) for x in re.search(r"in-vacuo frequencies \(Hz\): (.*)", out).group(1).split(",")]
    assert 7.0 < freqs[0] < 9.0 and freqs == sorted(freqs)  # first bending near the paper's 7.5 Hz
    u = float(re.search(r"flutter at alpha 0 deg: ([\d.]+) m/s", out).group(1))
    assert 40.0 < u < 50.0
    assert (tmp_path / "vg_default_wing.png").stat().st_size > 10_000


def test_calibrate_and_analyse_sample(tmp_path):
    out = _run("calibrate_and_analyse_sample.py", tmp_path)
    assert (tmp_path / "sample-calibration.json").exists()
    assert "onset at alpha 0 deg: first LCO dwell 48.0 m/s, last stable 46.0 m/s" in out


def test_theory_vs_experiment(tmp_path):
    out = _run("theory_vs_experiment.py", tmp_path)
    rows = re.findall(r"^\s+(\d+\.\d)\s+([\d.]+)\s+([\d.]+)\s+([+-][\d.]+) %", out, flags=re.M)
    assert len(rows) == 3  # the sample's three LCO dwells, 48-52 m/s
    for _, measured, model, _ in rows:
        assert float(measured) == pytest.approx(float(model), rel=0.10)  # like with like: same point, same model


@pytest.mark.skipif(importlib.util.find_spec("pandas") is None, reason="pandas not installed: pip install '.[data]'")
def test_export_to_pandas(tmp_path):
    out = _run("export_to_pandas.py", tmp_path)
    assert "282000 samples" in out
    assert (tmp_path / "dwell.png").exists() and (tmp_path / "sample.csv").stat().st_size > 1_000_000


@pytest.mark.e2e
def test_node_and_recorder(tmp_path):
    out = _run("node_and_recorder.py", tmp_path)
    assert "8000 accelerometer samples at 2000 Hz" in out  # 4 s at 2 kHz, every block recorded
    assert (tmp_path / "loopback.mcap").exists()


@pytest.mark.slow
@pytest.mark.e2e
def test_campaign_from_python(tmp_path):
    """Up to two minutes on two cores (``pytest -m slow tests/test_examples.py -k campaign``)."""
    out = _run("campaign_from_python.py", tmp_path, timeout_s=900.0)
    assert "alpha 0 deg: measured onset" in out and "failed" not in out  # the theory step too
    assert (tmp_path / "campaign-out" / "report" / "report.md").exists()
    assert "intensity = 0.002" in (tmp_path / "campaign-out" / "config.toml").read_text()


def test_drive_the_rig(tmp_path):
    """Its own node (real time, ROM): the calibrations, the angle interlock, the latched e-stop, reset, run end."""
    out = _run("drive_the_rig.py", tmp_path, timeout_s=180.0)
    lines = out.splitlines()
    assert lines[0].startswith("status: idle, fan 0.0 m/s (set 0)")
    assert lines[1].startswith("piston: calibrating") and "fixture piston" in lines[1]
    assert lines[3].startswith("static load: calibrating") and "fixture static_load" in lines[3]
    assert "refused by interlock alpha_speed: refused: set_alpha: interlock alpha_speed" in out
    assert "refused by interlock emergency_stop" in out and "E-STOP LATCHED" in out
    assert any(line.startswith("reset: stopped, fan 0.0 m/s (set 0)") for line in lines)
    assert lines[-1].startswith("end: stopped") and "run ended" in lines[-1]
