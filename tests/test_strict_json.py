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
