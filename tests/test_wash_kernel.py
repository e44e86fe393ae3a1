"""The compiled wash of a march against the array expression it replaced, bit for bit, in every layout."""

import numpy as np
import pytest

from tunnel_sim.aeroelastic.marchers.wash_kernel import wash_rows


def _array_expression(alpha0_rad, speed_mps, gw, gu, n, p):
    """The external input as the stepper computed it before (numpy, broadcast)."""
    w = np.full((n, p), -float(alpha0_rad))
    if gu is not None:
        w = w * (1.0 + 2.0 * gu.reshape(n, -1) / speed_mps)
    if gw is not None:
        w = w - gw.reshape(n, -1) / speed_mps
    return w


@pytest.mark.parametrize("w_cols", [None, 1, 120])
@pytest.mark.parametrize("u_cols", [None, 1, 120])
def test_wash_rows_equal_the_array_expression_bit_for_bit(w_cols, u_cols):
    rng = np.random.default_rng(4)
    n, p, alpha, speed = 37, 120, np.radians(3.0), 52.2
    gw = None if w_cols is None else 0.6 * rng.standard_normal((n, w_cols))
    gu = None if u_cols is None else 0.6 * rng.standard_normal((n, u_cols))
    out = np.empty((n, p))
    absent = np.empty((n, 0))
    wash_rows(alpha, speed, absent if gw is None else gw, absent if gu is None else gu, out)
    assert np.array_equal(out, _array_expression(alpha, speed, gw, gu, n, p))


def test_stepper_names_a_gust_of_the_wrong_width():
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.marchers.stepper import AeroelasticStepper
    from tunnel_sim.config import SimConfig

    setup = build_setup(SimConfig())
    model = setup.model("rom")
    stepper = AeroelasticStepper(model, 5.0, 0.25)
    system = model.at_speed(40.0)
    with pytest.raises(ValueError, match="gust_w_mps has 7 columns per step; expected 1 or 120"):
        stepper.external_input(system, 0.05, 3, np.zeros((3, 7)), None)
    with pytest.raises(ValueError, match="gust_u_mps has 0 columns"):
        stepper.external_input(system, 0.05, 3, None, np.zeros((3, 0)))
    w = stepper.external_input(system, 0.05, 3, np.ones((3, 1)), np.zeros(3))  # one column: every point
    assert np.array_equal(w, np.full((3, 120), -0.05 - 1.0 / 40.0))
