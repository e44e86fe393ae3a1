"""The clearance campaign's analysis process (``python -m analysis.clearance.service``): every bad request is
one line ``{"ok": false, "error": ...}`` and the process goes on; a real record round trip is in
``tests/test_clearance_campaign.py``."""

from __future__ import annotations

import io
import json

import numpy as np

from analysis.clearance.records import load_record
from analysis.clearance.service import ClearanceAnalyst, serve
from analysis.inputs.recording import AnalysisInputError


def test_bad_requests_are_one_line_errors(tmp_path):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"not a zip")
    partial = tmp_path / "partial.npz"
    np.savez(partial, accelerometer_t=np.arange(3.0))
    a = ClearanceAnalyst()
    cases = [
        ("not json", "not JSON"),
        ("[1, 2]", '"op"'),
        ('{"op": "fly"}', "unknown op"),
        ('{"op": "identify", "record": "x.npz", "key": "k"}', "identify before calibrate"),
        ('{"op": "calibrate"}', "'record'"),
        (json.dumps({"op": "calibrate", "record": str(tmp_path / "missing.npz")}), "not a readable"),
        (json.dumps({"op": "calibrate", "record": str(garbage)}), "not a readable"),
        (json.dumps({"op": "calibrate", "record": str(partial)}), "missing"),
        ('{"op": "predict", "alpha_deg": NaN}', "alpha_deg"),
        ('{"op": "predict", "alpha_deg": 0}', "no identified dwell"),
        ("x" * 5000, "at most"),
    ]
    for line, says in cases:
        reply = a.handle(line)
        assert reply is not None and reply["ok"] is False and says in reply["error"], (line[:40], reply)
        assert "\n" not in reply["error"]


def test_serve_answers_in_order_and_quits():
    out = io.StringIO()
    serve(io.StringIO('{"op": "fly"}\n\n{"op": "predict", "alpha_deg": 0}\n{"op": "quit"}\n{"op": "fly"}\n'), out)
    replies = [json.loads(x) for x in out.getvalue().splitlines()]
    assert len(replies) == 2 and not replies[0]["ok"] and "no identified dwell" in replies[1]["error"]


def test_a_record_with_mismatched_arrays_is_refused(tmp_path):
    p = tmp_path / "r.npz"
    arrays = {k: np.zeros(0) for k in ("accelerometer_t", "accelerometer_v", "strain_t", "strain_v", "state_speed_set",
                                       "state_speed", "state_alpha", "state_running")}
    arrays.update(state_t=np.arange(3.0), state_rho=np.ones(2), full_scale_v=np.float64(10.0),
                  events_json=np.array("[]"), config_toml=np.array(""), run_info_json=np.array("{}"))
    np.savez(p, **arrays)
    try:
        load_record(p)
    except AnalysisInputError as exc:
        assert str(p) in str(exc)
    else:
        raise AssertionError("a record with 3 state times and 0 speeds loaded")
