"""The public API: what each package exports resolves, stays cheap to import, and is the one docs/API.md shows.

The examples of docs/API.md that read the sample recording are run as written.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = (ROOT / "docs" / "API.md").read_text(encoding="utf-8")
PACKAGES = ("analysis", "tunnel_sim", "daq")


@pytest.mark.parametrize("package", PACKAGES)
def test_every_exported_name_resolves_and_is_documented(package):
    mod = importlib.import_module(package)
    assert mod.__all__, package
    for name in mod.__all__:
        assert getattr(mod, name) is not None, f"{package}.{name}"
        assert re.search(rf"\b{re.escape(name)}\b", API), f"{package}.{name} is exported but not in docs/API.md"
    with pytest.raises(AttributeError):
        mod.no_such_name  # noqa: B018


def test_importing_the_packages_loads_nothing_heavy():
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    code = ("import analysis, tunnel_sim, daq, json, sys\n"
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    loaded = set(json.loads(out.stdout))
    assert not loaded & {"numpy", "scipy", "matplotlib", "zenoh", "google", "numba", "pandas"}, loaded


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", API, flags=re.S)


def test_the_api_page_examples_on_the_sample_recording_run(monkeypatch):
    monkeypatch.chdir(ROOT)
    ran = 0
    for code in _blocks():
        if "recordings/samples/alpha0-onset" in code:
            exec(compile(code, "docs/API.md", "exec"), {"__name__": "api_example"})
            ran += 1
    assert ran >= 2
