"""Strict JSON: no NaN/Infinity token in anything the project writes (daq.wire.strict_json and its callers)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from daq.wire import strict_json


def _reject_constant(name: str):
    raise ValueError(f"non-standard JSON token {name}")


def strict_loads(text: str):
    """``json.loads`` that fails on NaN/Infinity/-Infinity, as parsers in other languages do."""
    return json.loads(text, parse_constant=_reject_constant)


def _sanitised(obj):
    """The expected round trip: non-finite floats -> None, tuples -> lists, keys -> str."""
    if isinstance(obj, dict):
        return {str(k): _sanitised(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_sanitised(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


scalars = st.floats(allow_nan=True, allow_infinity=True) | st.integers() | st.booleans() | st.none() | st.text(max_size=5)
nested = st.recursive(
    scalars,
    lambda kids: st.lists(kids, max_size=4) | st.tuples(kids, kids) | st.dictionaries(st.text(max_size=4), kids, max_size=4),
    max_leaves=30,
)


@given(nested)
def test_dumps_of_arbitrary_nested_values_is_strict_json_and_round_trips(obj):
    text = strict_json.dumps(obj)
    assert strict_loads(text) == _sanitised(obj)


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), max_size=20))
def test_numpy_arrays_and_scalars_round_trip_with_non_finite_as_null(values):
    arr = np.asarray(values, dtype=np.float64)
    back = strict_loads(strict_json.dumps({"a": arr, "scalars": [np.float64(v) for v in values], "n": np.int64(3)}))
    expected = [v if math.isfinite(v) else None for v in values]
    assert back == {"a": expected, "scalars": expected, "n": 3}


def test_dataclasses_become_dicts_and_complex_becomes_pair():
    @dataclasses.dataclass(frozen=True)
    class Point:
        speed_mps: float
        status: str

    text = strict_json.dumps([Point(float("nan"), "stable"), 1 + 2j, np.array([[1.0, np.inf]])])
    assert strict_loads(text) == [{"speed_mps": None, "status": "stable"}, [1.0, 2.0], [[1.0, None]]]


def test_unknown_objects_still_raise_and_default_is_honoured():
    with pytest.raises(TypeError):
        strict_json.dumps({"x": object()})
    assert strict_loads(strict_json.dumps({"x": object()}, default=lambda o: "obj")) == {"x": "obj"}


def test_dump_to_stream_is_strict(tmp_path):
    path = tmp_path / "x.json"
    with path.open("w", encoding="utf-8") as fh:
        strict_json.dump({"g": [float("-inf"), 1.5]}, fh, indent=1)
    assert strict_loads(path.read_text(encoding="utf-8")) == {"g": [None, 1.5]}


def test_a_key_twice_is_refused_naming_the_key():
    from daq.wire.strict_json import DuplicateKeyError, loads

    assert loads('{"a": 1, "b": {"c": 2}}') == {"a": 1, "b": {"c": 2}}
    with pytest.raises(DuplicateKeyError, match="'speed_mps' appears twice"):
        loads('[{"t_s": 0, "speed_mps": 30, "speed_mps": 40}]')
    with pytest.raises(ValueError, match="NaN"):
        loads('{"a": NaN}')


def test_files_with_a_key_twice_are_refused_with_one_line(tmp_path, capsys):
    import json as _json

    from analysis.calibration.io import calibration_to_dict, load_calibration
    from analysis.calibration.factors import Calibration
    from analysis.inputs.recording import AnalysisInputError
    from analysis.report.theory import load_theory
    from tunnel_sim.node.commands import ScriptError, load_script

    text = _json.dumps(calibration_to_dict(Calibration(0.9, 0.001, 0.3, 0.025, 1e-4, 0.05, 0.00239)), indent=1)
    cal = tmp_path / "cal.json"
    line = next(ln for ln in text.splitlines() if '"strain_baseline_v"' in ln)
    cal.write_text(text.replace(line, line.rstrip(",") + ",\n" + line.rstrip(",") + ",", 1))  # the key, twice
    with pytest.raises(AnalysisInputError, match="'strain_baseline_v' appears twice"):
        load_calibration(cal)
    theory = tmp_path / "theory.json"
    theory.write_text('{"alpha_deg": 0, "flutter_speed_mps": 44.0, "flutter_speed_mps": 46.0}')
    with pytest.raises(AnalysisInputError, match="'flutter_speed_mps' appears twice"):
        load_theory(theory)
    script = tmp_path / "script.json"
    script.write_text('[{"t_s": 0, "action": "set_speed", "speed_mps": 30, "action": "start"}]')
    with pytest.raises(ScriptError, match="'action' appears twice"):
        load_script(script)
    from analysis.cli import main

    assert main(["lco", str(tmp_path / "x.mcap"), "--calibration", str(cal)]) == 2
    err = capsys.readouterr().err
    assert "appears twice" in err or "no such file" in err
