"""The tested dependency ranges: what pyproject.toml declares is what the code is written for.

Rerun's Python API and its .rrd format change with each minor release (0.46 removed the blueprint's
``TimePanel(play_state=...)`` that 0.41 had), so rerun-sdk is pinned to one minor line and the replay refuses
any other with one line that names the fix.
"""

from __future__ import annotations

import tomllib
from importlib.metadata import version
from pathlib import Path

import pytest

from viewer.replay.convert import SUPPORTED_RERUN_LINE, check_rerun_version

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"
BOUNDED = ("rerun-sdk", "eclipse-zenoh", "protobuf", "mcap", "mcap-protobuf-support", "numba", "scikit-fem")


def _requirements() -> dict[str, str]:
    deps = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["project"]["dependencies"]
    out = {}
    for dep in deps:
        name = dep.split(">")[0].split("<")[0].split("=")[0].split("[")[0].strip()
        out[name] = dep
    return out


def test_every_fast_moving_dependency_has_an_upper_bound():
    reqs = _requirements()
    for name in BOUNDED:
        assert "<" in reqs[name], f"{name} has no upper bound in pyproject.toml: {reqs[name]!r}"


def test_rerun_is_pinned_to_the_line_the_replay_is_written_for():
    req = _requirements()["rerun-sdk"]
    major, minor = (int(x) for x in SUPPORTED_RERUN_LINE.split("."))
    assert f">={SUPPORTED_RERUN_LINE}" in req and f"<{major}.{minor + 1}" in req, req
    # and the installed SDK is of that line (what pip resolved is what this suite tests)
    assert check_rerun_version() == version("rerun-sdk")


@pytest.mark.parametrize("other", ["0.41.0", "0.47.0", "1.0.0"])
def test_another_rerun_line_is_refused_with_the_fix(other):
    with pytest.raises(RuntimeError, match=rf"rerun-sdk {other} is installed.*{SUPPORTED_RERUN_LINE}"):
        check_rerun_version(other)
