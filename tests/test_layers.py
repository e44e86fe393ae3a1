"""The import direction seen from a fresh interpreter: recording does not load the physics.

``lint-imports`` (pyproject.toml) checks the layers statically; this test checks what a ``daq record`` process
really loads, so that a module-level import hidden behind a plugin or a package ``__init__`` cannot slip by.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PHYSICS = ("skfem", "numba", "scipy", "matplotlib", "tunnel_sim", "analysis")


def _loaded_after(code: str) -> set[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_recorder_and_reader_load_no_physics():
    loaded = _loaded_after("import daq.recorder.recorder, daq.recording.reader, daq.recording.recover, daq.recording.info")
    assert "daq" in loaded and "zenoh" in loaded  # the probe did import the recorder
    assert not loaded & set(PHYSICS), sorted(loaded & set(PHYSICS))


def test_daq_record_command_line_loads_no_physics():
    # the whole `daq` parser (record, info, recover and replay's arguments) is built before `record` runs
    loaded = _loaded_after("import daq.cli\ndaq.cli.build_parser()")
    assert not loaded & {"skfem", "numba", "tunnel_sim", "analysis"}, sorted(loaded & set(PHYSICS))


def test_flutter_search_loads_neither_the_marcher_nor_the_wire():
    # `tunnel-sim flutter` is a start-up-bound command: numba (the marcher's compiler) and protobuf (the node's
    # wire) cost it a fifth of a second and it uses neither
    loaded = _loaded_after("import tunnel_sim.cli\ntunnel_sim.cli.build_parser()\n"
                           "import tunnel_sim.aeroelastic.options.build, tunnel_sim.aeroelastic.solvers.theory, "
                           "tunnel_sim.aeroelastic.solvers.flutter, tunnel_sim.aero.rom_cache")
    assert {"tunnel_sim", "scipy"} <= loaded  # the probe did import the search
    assert not loaded & {"numba", "llvmlite", "google", "matplotlib"}, sorted(loaded & {"numba", "llvmlite", "google", "matplotlib"})


def test_old_import_paths_name_the_new_one():
    # the policy for the flat layout's paths (docs/ARCHITECTURE.md, "Old import paths"): a named failure, and
    # every new path it names exists
    import importlib
    import importlib.util

    import pytest

    import daq
    import tunnel_sim

    moved = {**daq._MOVED_MODULES, **tunnel_sim._MOVED_MODULES}
    assert "daq.reader" in moved and "tunnel_sim.aeroelastic.marching" in moved
    for old, new in moved.items():
        assert importlib.util.find_spec(new) is not None, new
        with pytest.raises(ModuleNotFoundError, match=f"^{old} moved to {new} "):
            importlib.import_module(old)
    with pytest.raises(ImportError, match="daq.recorder.Recorder moved to daq.recorder.recorder.Recorder"):
        from daq.recorder import Recorder  # noqa: F401
    # a script's `from daq.reader import ...` in a fresh interpreter: one line naming the new module
    out = subprocess.run([sys.executable, "-c", "from daq.reader import open_recording"], cwd=ROOT,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert out.stderr.strip().splitlines()[-1] == (
        "ModuleNotFoundError: daq.reader moved to daq.recording.reader (see docs/ARCHITECTURE.md)")


def test_rooms_stay_small():
    # docs/ARCHITECTURE.md: every folder of the four packages is a room of at most 14 modules (its __init__ and
    # __main__ aside); the one-module-per-subcommand shell is the exception
    exempt = {ROOT / "tunnel_sim" / "commands"}
    for package in ("daq", "tunnel_sim", "analysis", "viewer"):
        for folder in [ROOT / package, *(p for p in (ROOT / package).rglob("*") if p.is_dir())]:
            if folder in exempt or "__pycache__" in folder.parts:
                continue
            modules = [p for p in folder.glob("*.py") if p.name not in ("__init__.py", "__main__.py")]
            assert len(modules) <= 14, (folder.relative_to(ROOT), len(modules))


def test_the_daq_command_line_has_the_viewers_subcommands():
    # replay and monitor come through the daq.subcommands entry points, not an import of the viewer
    import daq.cli

    text = daq.cli.build_parser().format_help()
    for command in ("record", "info", "recover", "replay", "monitor"):
        assert command in text, command
