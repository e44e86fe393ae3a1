"""The analysis reads which aerodynamic options a recording and a theory were made with, and says when they
differ (like with like): the names agree with the simulator's keys, and any configuration text is read
without an exception."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.inputs.aero_options import (AERO_OPTION_KEYS, aero_options_from_toml, aero_options_of,
                                          describe_aero_options)
from analysis.report.theory import TheoryData, theory_from_objects
from tunnel_sim.aeroelastic.options.aero_options import active_options
from tunnel_sim.config import SimConfig
from tunnel_sim.config_toml import dump_toml


def test_the_option_keys_are_the_simulators():
    base = SimConfig()
    every = dataclasses.replace(base.aero, **{k: True for k in AERO_OPTION_KEYS})
    assert tuple(active_options(every)) == AERO_OPTION_KEYS


def test_options_read_from_the_configuration_the_node_and_theory_write():
    base = SimConfig()
    assert aero_options_from_toml(dump_toml(base)) == ()
    lev = base.replace(aero=dataclasses.replace(base.aero, leading_edge_vortex=True))
    assert aero_options_from_toml(dump_toml(lev)) == ("leading_edge_vortex",)
    spread = lev.replace(aero=dataclasses.replace(lev.aero, vortex_lift_application="strip_loading"))
    assert aero_options_from_toml(dump_toml(spread)) == ("leading_edge_vortex(strip_loading)",)
    assert describe_aero_options(()) == "none (the linear lattice)"
    assert describe_aero_options(None) == "not recorded"
    theory = theory_from_objects([{"config_toml": dump_toml(lev), "flutter": [
        {"alpha_deg": 0.0, "flutter_speed_mps": 43.0, "flutter_frequency_hz": 23.0}]}])
    assert theory.aero_options == ("leading_edge_vortex",)
    assert theory_from_objects([{"flutter": [{"alpha_deg": 0.0, "flutter_speed_mps": 43.0}]}]).aero_options is None


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(), st.binary().map(lambda b: b.decode("latin-1")), st.none(), st.integers(),
                 st.dictionaries(st.text(), st.one_of(st.booleans(), st.text(), st.integers()))))
def test_any_configuration_text_reads_without_an_exception(value):
    got = aero_options_from_toml(value)
    assert got is None or (isinstance(got, tuple) and all(isinstance(k, str) for k in got))
    got = aero_options_of(value)
    assert got is None or isinstance(got, tuple)


def test_report_row_says_when_theory_and_recording_options_differ():
    row = _comparison(TheoryData(aero_options=()), ("leading_edge_vortex",))
    assert row["same_aero_options"] is False
    assert row["recording_aero_options"] == ["leading_edge_vortex"] and row["theory_aero_options"] == []
    assert ("aerodynamic options none (the linear lattice), the recording with leading_edge_vortex"
            in row["theory_note"])
    row = _comparison(TheoryData(aero_options=("leading_edge_vortex",)), ("leading_edge_vortex",))
    assert row["same_aero_options"] is True and "options" not in row["theory_note"]
    assert _comparison(TheoryData(), ("leading_edge_vortex",))["same_aero_options"] is None


def _comparison(theory: TheoryData, recording_options: tuple[str, ...]) -> dict:
    """theory_comparison of a short 25 Hz dwell (no theory LCO at it: only the model notes matter here)."""
    from analysis.processing.lco import response_metrics
    from analysis.processing.segmentation import Dwell
    from analysis.report.pipeline import DwellResult

    fs = 2000.0
    t = np.arange(0.0, 4.0, 1.0 / fs)
    metrics = response_metrics(1e-3 * np.sin(2 * np.pi * 25.0 * t), fs, 2.39e-3)
    dwell = Dwell(0.0, 4.0, 50.0, 50.0, 0.1, 3.0, 0.0)
    return DwellResult(dwell, metrics, float("nan"), "none", 2.39e-3, aero_model="full",
                       aero_options=recording_options).theory_comparison(theory)
