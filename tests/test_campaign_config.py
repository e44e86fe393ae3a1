"""A campaign's configuration from Python (a SimConfig object) or from standard input (``--config -``).

The fast tests check the plumbing (stdin is read once, the object becomes the file the nodes and the theory
read); the slow one flies a two-dwell campaign with ``--config -`` and reads the configuration back from the
recording and from the theory's inputs.
"""

from __future__ import annotations

import dataclasses
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tunnel_sim.campaign import CampaignOptions, CampaignPlan
from tunnel_sim.campaign.runner import _with_config_file
from tunnel_sim.config import ConfigError, SimConfig
from tunnel_sim.config_toml import load_config

ROOT = Path(__file__).resolve().parents[1]


def _stdin(monkeypatch, data: bytes) -> None:
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))


def test_config_dash_reads_standard_input(monkeypatch):
    _stdin(monkeypatch, b"[tunnel.turbulence]\nintensity = 0.0123\n")
    cfg = load_config("-")
    assert cfg.tunnel.turbulence.intensity == 0.0123
    _stdin(monkeypatch, b"[tunnel.turbulence\n")
    with pytest.raises(ConfigError, match="<stdin>"):
        load_config("-")


def test_tunnel_sim_config_dash_on_the_command_line():
    out = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "config", "--config", "-", "--dump"], cwd=ROOT,
                         input="[tunnel.turbulence]\nintensity = 0.0042\n", capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "intensity = 0.0042" in out.stdout


def test_a_config_object_becomes_the_file_the_nodes_and_the_theory_read(tmp_path):
    base = SimConfig()
    cfg = dataclasses.replace(base, tunnel=dataclasses.replace(
        base.tunnel, turbulence=dataclasses.replace(base.tunnel.turbulence, intensity=0.0077)))
    opts = CampaignOptions(plan=CampaignPlan(alphas_deg=(0.0,), speeds_mps=(46.0,), dwell_s=8.0),
                           out_dir=tmp_path / "out", config=cfg)
    resolved = _with_config_file(opts)
    assert opts.config is cfg  # the caller's options are not changed
    assert resolved.config == str(tmp_path / "out" / "config.toml")
    assert load_config(resolved.config) == cfg
    assert _with_config_file(resolved) is resolved  # a path stays a path


@pytest.mark.slow
@pytest.mark.e2e
def test_campaign_with_config_from_standard_input(tmp_path):
    """Two 15 s dwells with the ROM (about a minute on two cores; ``pytest -m slow -k standard_input``): the
    configuration piped in is the one the node ran (RunInfo in the recording) and the theory was computed with."""
    from analysis.data import open_recording

    out = tmp_path / "out"
    toml = "[tunnel.turbulence]\nintensity = 0.0021\n"
    proc = subprocess.run([sys.executable, "-m", "tunnel_sim.cli", "campaign", "--alphas", "0", "--speeds", "46,50",
                           "--dwell", "15", "--model", "rom", "--no-replay", "--config", "-", "--out", str(out)],
                          cwd=ROOT, input=toml, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = open_recording(out / "recording.mcap").run()
    assert run.turbulence_intensity == 0.0021
    assert load_config(out / "config.toml").tunnel.turbulence.intensity == 0.0021
    summary = json.loads((out / "summary.json").read_text())
    assert {s["name"]: s["status"] for s in summary["steps"]}["theory"] == "ok"
