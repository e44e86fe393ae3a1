"""``tunnel-sim fleet --clearance``: every member flies the clearance plan, fleet.json carries its final predictions.

The plan is the member's own (``tunnel-sim campaign --clearance``, with the fleet's ``--clearance-config`` table
written into each member's folder); the fleet's results per angle are the plan's ``final_predictions`` and the
speeds it flew, read back from the member's ``clearance.json``.
"""

from __future__ import annotations

import json

import pytest

from tunnel_sim.cli import main as tunnel_sim_main
from tunnel_sim.fleet import FleetError, FleetSpec
from tunnel_sim.fleet.results import member_results
from support.dask_cluster import fleet_processes

BASE = ["--model", "rom", "--alphas", "0", "--no-theory", "--no-replay"]

SHORT_PLAN = """[clearance]
start_speed_mps = 34.0
blind_step_mps = 3.0
blind_dwells = 3
dwell_s = 24.0
max_dwell_s = 24.0
max_extensions = 0
max_minutes_per_angle = 1.3
"""
"""A clearance plan of three 24 s dwells (at most 78 simulated seconds at the angle) for the default suite."""


@pytest.mark.parametrize("extra, says", [
    (["--clearance", "--speeds", "30:40:2"], "--speeds does not go with --clearance"),
    (["--clearance", "--dwell", "12"], "--dwell does not go with --clearance"),
    (["--clearance-config", "C"], "--clearance-config needs --clearance"),
    (["--clearance", "--clearance-config", "/nonexistent/c.toml"], "cannot read"),
    (["--clearance", "--campaign-arg=--clearance"], "the fleet sets that itself"),
    (["--campaign-arg=--speeds=30,32"], "the fleet sets that itself"),
])
def test_bad_clearance_fleet_input_is_one_line_exit_2(tmp_path, capsys, extra, says):
    cfg = tmp_path / "c.toml"
    cfg.write_text(SHORT_PLAN)
    extra = [str(cfg) if a == "C" else a for a in extra]
    code = tunnel_sim_main(["fleet", "--seeds", "1", "--out", str(tmp_path / "f")] + BASE + extra)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and says in err[-1], err
    assert "Traceback" not in "\n".join(err) and not (tmp_path / "f").exists()


def test_a_bad_clearance_table_names_its_key_before_anything_starts(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[clearance]\nbound_fraction = 2.0\n")
    code = tunnel_sim_main(["fleet", "--seeds", "1", "--clearance", "--clearance-config", str(cfg),
                            "--out", str(tmp_path / "f")] + BASE)
    assert code == 2 and "clearance.bound_fraction" in capsys.readouterr().err
    assert not (tmp_path / "f").exists()


def test_a_clearance_fleet_is_another_fleet_than_a_speed_sweep():
    """The fleet's identity says which plan its members fly: ``--resume`` never mixes the two."""
    sweep = FleetSpec(seeds=(1,), model="rom")
    flown = FleetSpec(seeds=(1,), model="rom", clearance=True)
    tuned = FleetSpec(seeds=(1,), model="rom", clearance=True, clearance_toml=SHORT_PLAN)
    assert len({json.dumps(s.identity(), sort_keys=True) for s in (sweep, flown, tuned)}) == 3
    args = flown.campaign_arguments()
    assert "--clearance" in args and "--speeds" not in args and "--dwell" not in args
    with pytest.raises(FleetError, match="needs the clearance plan"):
        FleetSpec(seeds=(1,), clearance_toml=SHORT_PLAN)


def test_member_results_of_a_clearance_member_are_the_plans_final_predictions(tmp_path):
    summary = {"summary": [{"rig": "default", "alpha_deg": 0.0, "onset_speed_mps": None, "onset_frequency_hz": None,
                            "predictions": [{"method": "arma_jury", "flutter_speed_mps": 99.0}]}]}
    flown = {"angles": [{"alpha_deg": 0.0, "simulated_s": 250.0, "stop_reason": "margin below 5 %",
                         "dwells": [{"speed_mps": 16.0, "duration_s": 30.0}, {"speed_mps": 20.0, "duration_s": 30.0}],
                         "final_predictions": [{"method": "arma_jury", "flutter_speed_mps": 44.0,
                                                "interval_90_mps": [43.0, 45.5], "lower_bound_90_mps": 43.2,
                                                "dwells_used": [16.0, 20.0], "note": "x"}]}]}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    (tmp_path / "clearance.json").write_text(json.dumps(flown))
    (a0,) = member_results(tmp_path)
    assert a0["predictions"] == [{"method": "arma_jury", "flutter_speed_mps": 44.0, "interval_90_mps": [43.0, 45.5],
                                  "lower_bound_90_mps": 43.2}]
    assert a0["clearance"] == {"speeds_flown_mps": [16.0, 20.0], "simulated_s": 250.0,
                               "stop_reason": "margin below 5 %"}


@pytest.mark.e2e
def test_a_clearance_fleet_flies_the_plan_and_reports_what_it_flew(tmp_path):
    """One short ROM member on a one-worker LocalCluster (about 40 s on two idle cores): it flies the clearance
    plan with the fleet's table, and fleet.json holds the plan's final predictions and speeds as the member's
    own ``clearance.json`` has them."""
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT_PLAN)
    out = tmp_path / "fleet"
    code = tunnel_sim_main(["fleet", "--seeds", "3", "--workers", "1", "--no-model-flutter", "--clearance",
                            "--clearance-config", str(cfg), "--out", str(out)] + BASE)
    doc = json.loads((out / "fleet.json").read_text())
    (m,) = doc["members"]
    assert code == 0 and m["status"] == "complete", m
    folder = out / m["directory"]
    assert (folder / "clearance.toml").read_text() == SHORT_PLAN
    record = json.loads((folder / "member.json").read_text())
    assert "--clearance" in record["command"] and "--speeds" not in record["command"]
    plan = json.loads((folder / "clearance.json").read_text())
    (angle,) = plan["angles"]
    assert plan["config"]["dwell_s"] == 24.0 and plan["config"]["start_speed_mps"] == 34.0
    (res,) = m["results"]
    flown = [d["speed_mps"] for d in angle["dwells"]]
    assert res["clearance"]["speeds_flown_mps"] == flown and flown[0] == 34.0
    assert res["clearance"]["simulated_s"] == pytest.approx(angle["simulated_s"])
    assert [p["method"] for p in res["predictions"]] == [p["method"] for p in angle["final_predictions"]]
    assert all(p["method"] for p in res["predictions"])
    left = fleet_processes(out)
    assert not left, left
