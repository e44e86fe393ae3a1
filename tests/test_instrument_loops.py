"""The instruments' compiled loops against the NumPy/SciPy expressions they replaced, bit for bit."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.signal import lfilter

from tunnel_sim.config import DaqConfig
from tunnel_sim.rig.instrument_loops import first_order_filter, random_walk
from tunnel_sim.rig.instruments import HighPassFOH, digitise, lsb_v

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
samples = arrays(np.float64, st.integers(0, 64), elements=finite)


def _digitise_expression(cfg, v):
    """The digitiser as the array expression it was."""
    q = lsb_v(cfg)
    code_max = 2 ** (cfg.bits - 1) - 1
    code_min = -(2 ** (cfg.bits - 1))
    raw = np.rint(np.clip(v, -cfg.range_v, cfg.range_v) / q)
    clipped = (raw > code_max) | (raw < code_min) | (np.abs(v) > cfg.range_v)
    codes = np.clip(raw, code_min, code_max).astype(np.int64)
    return codes * q, codes, clipped


@settings(max_examples=200, deadline=None)
@given(samples, st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-0.999, 0.999), finite)
def test_first_order_filter_is_lfilter_bit_for_bit(x, b0, b1, a1, z0):
    want, zf = lfilter([b0, b1], [1.0, a1], x, zi=[z0])
    got = np.empty(x.size)
    z = first_order_filter(b0, b1, a1, x, z0, got)
    assert np.array_equal(got, want)
    assert z == zf[0] or x.size == 0


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, st.integers(1, 300), elements=st.floats(-5.0, 5.0)), st.integers(1, 299))
def test_the_high_pass_in_blocks_equals_lfilter_at_once(x, cut):
    hp = HighPassFOH(0.5, 2000.0)
    got = np.concatenate([hp(x[:cut]), hp(x[cut:])])
    want, _ = lfilter(hp._b, hp._a, x, zi=[0.0])
    assert np.array_equal(got, want)


@settings(max_examples=200, deadline=None)
@given(samples, finite)
def test_random_walk_is_the_cumulative_sum(steps, start):
    got = np.empty(steps.size)
    last = random_walk(start, steps, got)
    want = np.cumsum(np.concatenate([[start], steps]))[1:]
    assert np.array_equal(got, want)
    assert last == (want[-1] if steps.size else start)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([(10.0, 16), (1.0, 12), (5.0, 4), (2.5, 24)]),
       arrays(np.float64, st.integers(0, 64), elements=st.floats(-50.0, 50.0)))
def test_digitise_is_the_array_expression_bit_for_bit(range_bits, v):
    cfg = DaqConfig(range_v=range_bits[0], bits=range_bits[1])
    got = digitise(cfg, v)
    want = _digitise_expression(cfg, v)
    for g, w in zip(got, want):
        assert g.dtype == w.dtype and np.array_equal(g, w)


def test_digitise_ties_and_range_edges_as_the_array_expression():
    cfg = DaqConfig(range_v=10.0, bits=16)
    q = lsb_v(cfg)
    k = np.arange(-40, 41)
    edges = [cfg.range_v, -cfg.range_v, np.nextafter(cfg.range_v, 0.0), np.nextafter(cfg.range_v, 20.0),
             -np.nextafter(cfg.range_v, 20.0), (2**15 - 0.5) * q, -(2**15 + 0.5) * q, 0.0, -0.0, 1e300, -1e300]
    v = np.concatenate([(k + 0.5) * q, (k - 0.5) * q, k * q, edges])  # ties round half to even
    got = digitise(cfg, v)
    want = _digitise_expression(cfg, v)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    assert got.clipped[-2:].all() and got.codes[-2] == 2**15 - 1 and got.codes[-1] == -(2**15)
    assert got.codes[np.flatnonzero(v == 0.5 * q)[0]] == 0 and got.codes[np.flatnonzero(v == 1.5 * q)[0]] == 2
