"""A campaign's theory carries the model's V-g and V-f curves (root sweeps) at the plan's speeds and angles."""

from __future__ import annotations

import numpy as np

from tunnel_sim.aeroelastic.model.roots import root_sweep
from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.campaign.postprocess import compute_theory
from tunnel_sim.config import SimConfig


def test_the_campaign_theory_tracks_the_roots_over_the_plans_speeds_with_the_flutter_model():
    speeds = (20.0, 30.0, 40.0)
    data = compute_theory(None, (2.0,), speeds, "rom", "rom")
    (sweep,) = data["root_sweeps"]
    assert sweep["alpha_deg"] == 2.0 and sweep["model"] == "rom"
    assert sweep["sweep"]["speeds_mps"] == list(speeds)
    direct = root_sweep(build_setup(SimConfig()).model("rom", None), np.asarray(speeds), np.radians(2.0))
    # the same roots as the solver's own sweep at the same speeds and angle (like with like)
    assert np.allclose(np.asarray(sweep["sweep"]["damping_ratio"], dtype=float), direct.damping_ratio, atol=1e-9)
    assert np.allclose(np.asarray(sweep["sweep"]["frequency_hz"], dtype=float), direct.frequency_hz,
                       rtol=1e-9)
