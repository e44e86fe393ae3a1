"""``analysis fleet``: the statistics of a fleet document against numbers known by construction, the report's
files, and every malformed fleet.json as a one-line error."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from analysis.cli import main as analysis_main
from analysis.fleet import analyse_fleet, coverage, distributions, load_fleet, sensitivity, wilson_interval
from analysis.fleet.document import fleet_from_document
from analysis.inputs.recording import AnalysisInputError

DAMPINGS = (0.02, 0.04, 0.08)
SEEDS = (1, 2, 3, 4, 5)


def _onset(zeta: float, seed: int) -> float:
    """A synthetic onset: linear in the damping (slope 100 m/s per unit), plus a seed offset of mean 0."""
    return 40.0 + 100.0 * zeta + (seed - 3) * 0.5


def _model(zeta: float) -> float:
    return 41.0 + 100.0 * zeta


def _doc(with_predictions: bool = True) -> dict:
    members = []
    for zeta in DAMPINGS:
        for seed in SEEDS:
            res = {"alpha_deg": 0.0, "onset_speed_mps": _onset(zeta, seed), "onset_frequency_hz": 24.0,
                   "model_flutter_speed_mps": _model(zeta)}
            if with_predictions:
                # an interval of half-width 1.5 centred on the onset: holds the model's speed for seeds 2..5
                # (|onset - model| = |(seed - 3) * 0.5 - 1| <= 1.5), misses seed 1 (2.0)
                res["predictions"] = [{"method": "damping_extrapolation", "flutter_speed_mps": res["onset_speed_mps"],
                                       "interval_90_mps": [res["onset_speed_mps"] - 1.5, res["onset_speed_mps"] + 1.5],
                                       "lower_bound_90_mps": res["onset_speed_mps"] - 1.2}]
            members.append({"name": f"seed{seed}_z{zeta}", "seed": seed,
                            "overrides": {"structure.modal_damping": zeta}, "status": "complete", "results": [res]})
    members.append({"name": "seed6_z0.02", "seed": 6, "overrides": {"structure.modal_damping": 0.02},
                    "status": "failed", "reason": "its worker died during each of 2 attempts", "results": []})
    return {"format": "tunnel-sim-fleet/1", "members": members,
            "identity": {"vary": {"structure.modal_damping": list(DAMPINGS)}, "model": "rom", "seeds": list(SEEDS)}}


def test_distributions_over_the_seeds():
    data = fleet_from_document(_doc())
    assert data.statuses == {"complete": 15, "failed": 1}
    assert data.failed == [("seed6_z0.02", "its worker died during each of 2 attempts")]
    dists = distributions(data.rows, data.vary_keys)
    assert len(dists) == 3
    for d in dists:
        zeta = d["overrides"]["structure.modal_damping"]
        values = [_onset(zeta, s) for s in SEEDS]
        u = d["onset_speed_mps"]
        assert d["seeds"] == list(SEEDS)
        assert u["n"] == 5 and u["mean"] == pytest.approx(np.mean(values))
        assert u["sd"] == pytest.approx(np.std(values, ddof=1))
        assert (u["min"], u["max"]) == (min(values), max(values))
        assert d["model_flutter_speed_mps"]["mean"] == pytest.approx(_model(zeta))


def test_sensitivity_recovers_the_slope_of_a_linear_dependence():
    data = fleet_from_document(_doc())
    sens = {s["quantity"]: s for s in sensitivity(data.rows, data.vary_keys)}
    onset = sens["onset_speed_mps"]
    assert onset["slope"] == pytest.approx(100.0)
    # the seed offsets are the residuals: their standard error, by hand
    x = np.repeat(DAMPINGS, len(SEEDS))
    resid = np.tile([(s - 3) * 0.5 for s in SEEDS], len(DAMPINGS))
    se = math.sqrt(np.sum(resid ** 2) / (x.size - 2) / np.sum((x - x.mean()) ** 2))
    assert onset["slope_se"] == pytest.approx(se)
    assert onset["range"] == pytest.approx(100.0 * (DAMPINGS[-1] - DAMPINGS[0]))
    assert [b["value"] for b in onset["by_value"]] == list(DAMPINGS)
    assert sens["onset_frequency_hz"]["slope"] == pytest.approx(0.0, abs=1e-9)


def test_coverage_counts_the_intervals_that_hold_the_models_speed():
    data = fleet_from_document(_doc())
    (c,) = coverage(data.rows)
    assert c["method"] == "damping_extrapolation"
    assert (c["n"], c["covered"]) == (15, 12)
    assert c["fraction"] == pytest.approx(0.8)
    assert c["mean_half_width_mps"] == pytest.approx(1.5)
    lo, hi = c["fraction_interval_90"]
    assert lo < 0.8 < hi
    assert coverage(fleet_from_document(_doc(with_predictions=False)).rows) == []


def test_wilson_interval_against_its_formula():
    # k = 9 of n = 10 at z = 1.96 (95 %): the textbook numbers 0.5958 .. 0.9821
    lo, hi = wilson_interval(9, 10, z=1.959963984540054)
    assert lo == pytest.approx(0.5958, abs=1e-4) and hi == pytest.approx(0.9821, abs=1e-4)
    assert wilson_interval(0, 0) is None


def test_the_report_writes_the_page_the_figures_and_strict_json(tmp_path, capsys):
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    (fleet / "fleet.json").write_text(json.dumps(_doc()))
    assert analysis_main(["fleet", str(fleet)]) == 0
    out = fleet / "report"
    page = (out / "fleet.md").read_text()
    assert "15 complete" in page and "1 failed" in page and "seed6_z0.02" in page
    assert "| damping_extrapolation | 15 | 12 | 0.80 |" in page
    for name in ("onset_alpha0.png", "sensitivity_structure.modal_damping.png", "coverage.png"):
        assert (out / name).stat().st_size > 1000 and name in page
    summary = json.loads((out / "fleet_analysis.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    _, same = analyse_fleet(fleet)
    assert summary == json.loads(json.dumps(same))


@pytest.mark.parametrize("content, says", [
    (None, "no such file"),
    (b"\xff\xfe", "not UTF-8"),
    (b'{"format": "tunnel-sim-fleet/1", "members": [], "identity": {}, "x": NaN}', "not strict JSON"),
    (b"[1, 2]", "not a fleet file"),
    (b'{"format": "tunnel-sim-fleet/1", "identity": {}, "members": [{"name": "a"}]}', "no name or status"),
    (b'{"format": "tunnel-sim-fleet/1", "identity": {}, "members": [{"name": "a", "status": "complete", '
     b'"seed": "one"}]}', "no integer seed"),
    (b"[" * 100000 + b"]" * 100000, "not"),
])
def test_a_malformed_fleet_file_is_one_line_exit_2(tmp_path, capsys, content, says):
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    if content is not None:
        (fleet / "fleet.json").write_bytes(content)
    with pytest.raises(AnalysisInputError, match=says):
        load_fleet(fleet)
    assert analysis_main(["fleet", str(fleet)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]
