"""The compiled wash of a march against the array expression it replaced, bit for bit, in every layout."""

import numpy as np
import pytest

from tunnel_sim.aeroelastic.wash_kernel import wash_rows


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
