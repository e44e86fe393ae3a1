"""The simulator's own LCO waveform (nonlinear time marching) through the rig's accelerometer chain and the analysis.

Not the tunnel node (that end-to-end test belongs to the campaign), but the real physics: the tip deflection of
the coupled nonlinear model at 52 m/s, differentiated to velocity on the DAQ clock, read by the rig's
accelerometer model (AC coupling, noise, 16-bit digitiser), integrated back by the analysis. The analysis'
amplitude, frequency and harmonic ratios must match the simulator's own metrics of the same window.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from analysis.processing.conditioning import velocity_to_displacement, volts_to_velocity
from analysis.processing.lco import response_metrics
from tunnel_sim.config import AccelerometerConfig, DaqConfig, SimConfig
from tunnel_sim.rig.instruments import Accelerometer, digitise

pytestmark = pytest.mark.slow  # builds the structural model and the lattice (cached after the first run)


@pytest.fixture(scope="module")
def setup():
    from tunnel_sim.aeroelastic.options.build import build_setup

    return build_setup(SimConfig())


@pytest.mark.parametrize("alpha_deg", [0.0, 3.0])
def test_simulated_lco_recovered_through_the_accelerometer_chain(setup, alpha_deg):
    from tunnel_sim.aeroelastic.solvers.lco import simulate_lco

    h = setup.cfg.material.thickness_m
    model = setup.model("rom", "zero", 0.04)
    r = simulate_lco(model, setup.tip_mode_values, h, 52.0, np.radians(alpha_deg), 10.0, 4.0, "rest")
    fs = DaqConfig().sample_rate_hz
    t = np.arange(int(r.t_s[0] * fs) + 1, int(r.t_s[-1] * fs)) / fs
    spline = CubicSpline(r.t_s, r.tip_over_h * h)
    volts = digitise(DaqConfig(), Accelerometer(AccelerometerConfig(sensitivity_v_per_mps=0.9), fs, 1).read(spline(t, 1))).volts
    disp = velocity_to_displacement(volts_to_velocity(volts, 0.9), fs, 3.0, 0.3)
    last = t >= t[-1] - 4.0
    m = response_metrics(disp[last], fs, h)
    sim = r.metrics
    assert m.is_lco
    assert m.amplitude_over_h == pytest.approx(sim.amplitude_over_h, rel=2e-3)
    assert m.frequency_hz == pytest.approx(sim.frequency_hz, abs=1e-3)
    assert m.harmonic_ratio_2 == pytest.approx(sim.harmonics[2], abs=1e-3)
    assert m.harmonic_ratio_3 == pytest.approx(sim.harmonics[3], abs=1e-3)
