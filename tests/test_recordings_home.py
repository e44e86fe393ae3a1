"""``recordings/`` as the default home: names by date, rig and run, never an existing one, ``--out`` unchanged."""

from __future__ import annotations

import datetime as dt
import re
import subprocess
import sys

import pytest

import support.fixtures_publisher as fx
from daq.cli import build_parser
from daq.recording.reader import load_recording
from daq.recording.home import (RECORDINGS_DIR, campaign_name, claim_directory, free_file_path, record_name,
                                 recording_name, safe_component)

DAY = dt.date(2026, 12, 16)


def test_names_say_date_rig_and_run_and_are_one_path_component():
    assert recording_name(DAY, "lab1", "campaign-seed3") == "2026-12-16_lab1_campaign-seed3"
    # separators and path characters cannot leak into a component
    assert safe_component("lab_1/../x y") == "lab-1-..-x-y"
    assert "/" not in recording_name(DAY, "../../etc", "a/b") and recording_name(DAY, "", "") == "2026-12-16_unnamed_unnamed"
    assert campaign_name(("rigA", "rigB"), 1, DAY) == "2026-12-16_rigA+rigB_campaign-seed1"
    assert record_name("lab1", dt.datetime(2026, 12, 16, 4, 5, 6)) == "2026-12-16_lab1_040506"
    assert record_name(None, dt.datetime(2026, 1, 2, 23, 59, 0)) == "2026-01-02_all_235900"


def test_claim_directory_never_returns_an_existing_folder(tmp_path):
    first = claim_directory(tmp_path / "recordings", "x")
    (first / "recording.mcap").write_bytes(b"precious")
    second = claim_directory(tmp_path / "recordings", "x")
    third = claim_directory(tmp_path / "recordings", "x")
    assert [p.name for p in (first, second, third)] == ["x", "x_2", "x_3"]
    assert all(p.is_dir() for p in (first, second, third))
    assert (first / "recording.mcap").read_bytes() == b"precious"


def test_free_file_path_skips_files_and_their_segments(tmp_path):
    assert free_file_path(tmp_path, "r") == tmp_path / "r.mcap"
    (tmp_path / "r.mcap").write_bytes(b"")
    assert free_file_path(tmp_path, "r") == tmp_path / "r_2.mcap"
    (tmp_path / "r_2.001.mcap").write_bytes(b"")  # a later segment alone also takes the name
    assert free_file_path(tmp_path, "r") == tmp_path / "r_3.mcap"


def test_campaign_defaults_to_a_new_folder_under_recordings(tmp_path, monkeypatch):
    from tunnel_sim.commands.campaign import _default_out_dir

    monkeypatch.chdir(tmp_path)
    today = dt.date.today()
    a = _default_out_dir(("default",), 1)
    b = _default_out_dir(("default",), 1)
    assert a == RECORDINGS_DIR / f"{today:%Y-%m-%d}_default_campaign-seed1"
    assert b == RECORDINGS_DIR / f"{today:%Y-%m-%d}_default_campaign-seed1_2"
    assert (tmp_path / a).is_dir() and (tmp_path / b).is_dir()


def test_out_is_kept_as_given():
    import argparse

    from tunnel_sim.commands import campaign

    p = argparse.ArgumentParser()
    campaign.add_parser(p.add_subparsers())
    assert p.parse_args(["campaign"]).out is None
    assert p.parse_args(["campaign", "--out", "out/campaign"]).out == "out/campaign"
    assert build_parser().parse_args(["record"]).out is None
    assert build_parser().parse_args(["record", "--out", "x.mcap"]).out == "x.mcap"


@pytest.mark.e2e
def test_daq_record_without_out_writes_new_files_under_recordings(tmp_path):
    endpoint = fx.free_tcp_endpoint()
    cmd = [sys.executable, "-m", "daq.cli", "record", "--rig", "lab1", "--listen", endpoint, "--duration", "0.2"]
    for _ in range(2):
        proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
    files = sorted((tmp_path / "recordings").iterdir())
    assert len(files) == 2, files  # the second run did not overwrite the first
    pattern = re.compile(r"^\d{4}-\d{2}-\d{2}_lab1_\d{6}(_2)?\.mcap$")
    assert all(pattern.match(f.name) for f in files), [f.name for f in files]
    for f in files:
        assert load_recording(f).runs == []  # valid, complete (empty) recordings
