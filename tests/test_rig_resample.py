"""Streaming cubic-Hermite resampler: exactness for cubics, error bound on a sinusoid, no-gap streaming."""

import math

import numpy as np
import pytest

from tunnel_sim.rig.resample import DaqResampler, hermite_cubic

D = 0.381 / 15
FS = 2000.0


def _aero_times(speeds, t0=0.0):
    """Aero step times for a sequence of per-step speeds (dt = d / U)."""
    return t0 + np.concatenate([[0.0], np.cumsum(D / np.asarray(speeds))])


def _push_all(res, t, q, qd, chunks):
    out = []
    for idx in np.array_split(np.arange(t.size), chunks):
        if idx.size:
            out.append(res.push(t[idx], q[idx], qd[idx]))
    return out


def test_exact_for_a_cubic():
    t = _aero_times(np.linspace(10.0, 52.0, 400))
    c = np.array([0.3, -1.2, 4.0, 7.5])
    q = np.polyval(c, t)[:, None]
    qd = np.polyval(np.polyder(c), t)[:, None]
    res = DaqResampler(FS, 0.0, 1)
    blocks = _push_all(res, t, q, qd, 13)
    tj = np.concatenate([b.times_s for b in blocks])
    assert np.allclose(np.concatenate([b.q for b in blocks])[:, 0], np.polyval(c, tj), rtol=0, atol=1e-13)
    assert np.allclose(np.concatenate([b.qdot for b in blocks])[:, 0], np.polyval(np.polyder(c), tj), atol=1e-12)


@pytest.mark.parametrize("speed", [10.0, 52.2])
def test_sinusoid_error_within_the_hermite_bound(speed):
    """q = sin(w t) at 187 Hz (the 10th mode): |e| <= h^4 w^4 / 384, |e'| <= sqrt(3) h^3 w^4 / 216."""
    w = 2 * math.pi * 186.56
    h = D / speed
    t = np.arange(0, 0.5, h)
    res = DaqResampler(FS, 0.0, 1)
    blocks = _push_all(res, t, np.sin(w * t)[:, None], (w * np.cos(w * t))[:, None], 5)
    tj = np.concatenate([b.times_s for b in blocks])
    err = np.abs(np.concatenate([b.q for b in blocks])[:, 0] - np.sin(w * tj))
    derr = np.abs(np.concatenate([b.qdot for b in blocks])[:, 0] - w * np.cos(w * tj))
    bound = h**4 * w**4 / 384
    dbound = math.sqrt(3) * h**3 * w**4 / 216
    assert err.max() <= bound
    assert derr.max() <= dbound
    # ...and the bounds are not vacuous: the worst sample reaches a good fraction of them.
    assert err.max() > 0.3 * bound and derr.max() > 0.3 * dbound


def test_every_daq_sample_exactly_once_through_speed_changes():
    rng = np.random.default_rng(4)
    speeds = np.concatenate([np.full(3000, 10.0), np.linspace(10.0, 52.2, 4000), rng.uniform(9.0, 55.0, 3000)])
    t = _aero_times(speeds, t0=0.125)
    q = np.column_stack([np.sin(3 * t), np.cos(5 * t)])
    qd = np.column_stack([3 * np.cos(3 * t), -5 * np.sin(5 * t)])
    res = DaqResampler(FS, 0.125, 2)
    blocks = []
    k = 0
    while k < t.size:  # ragged pushes, sometimes a single step, sometimes none in a block
        n = int(rng.integers(1, 40))
        blocks.append(res.push(t[k : k + n], q[k : k + n], qd[k : k + n]))
        k += n
    idx = np.concatenate([b.first_index + np.arange(b.times_s.size) for b in blocks])
    assert np.array_equal(idx, np.arange(idx.size))  # no gap, no repeat, in order
    expected = int(math.floor((t[-1] - 0.125) * FS)) + 1
    assert idx.size == expected
    tj = np.concatenate([b.times_s for b in blocks])
    assert np.array_equal(tj, 0.125 + np.arange(expected) / FS)
    # Block-independent, bitwise: the same result as one push (fast and real-time modes batch differently).
    one = DaqResampler(FS, 0.125, 2).push(t, q, qd)
    assert np.array_equal(np.concatenate([b.q for b in blocks]), one.q)
    assert np.array_equal(np.concatenate([b.qdot for b in blocks]), one.qdot)


def test_sample_on_an_aero_node_takes_the_node_value():
    res = DaqResampler(1000.0, 0.0, 1)
    b = res.push([0.0, 0.001, 0.002], [[1.0], [2.0], [5.0]], [[0.0], [0.0], [0.0]])
    assert list(b.q[:, 0]) == [1.0, 2.0, 5.0]


def test_bad_input():
    res = DaqResampler(FS, 1.0, 1)
    with pytest.raises(ValueError, match="before the first state"):
        res.push([1.5], [[0.0]], [[0.0]])
    res = DaqResampler(FS, 0.0, 2)
    with pytest.raises(ValueError, match=r"\(k, 2\)"):
        res.push([0.0, 0.1], [[0.0], [1.0]], [[0.0], [1.0]])
    res.push([0.0, 0.1], np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="increasing"):
        res.push([0.05], np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="finite"):
        res.push([0.2], [[np.nan, 0.0]], np.zeros((1, 2)))
    with pytest.raises(ValueError, match="increasing"):  # a repeated time inside one push
        res.push([0.2, 0.3, 0.3], np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="increasing"):
        DaqResampler(FS, 0.0, 1).push([0.0, 0.2, 0.1], np.zeros((3, 1)), np.zeros((3, 1)))
    res.push([0.2, 0.3, 0.4], np.zeros((3, 2)), np.zeros((3, 2)))  # the refused pushes left no trace


def test_hermite_reproduces_end_values_and_slopes():
    qa, qb = np.array([[1.0, -2.0]]), np.array([[3.0, 0.5]])
    da, db = np.array([[0.7, 1.0]]), np.array([[-4.0, 2.0]])
    for t, qv, dv in ((0.0, qa, da), (0.2, qb, db)):
        q, qd = hermite_cubic(np.array([0.0]), np.array([0.2]), qa, da, qb, db, np.array([t]))
        assert np.allclose(q, qv) and np.allclose(qd, dv)


def test_one_state_per_push_equals_one_batch():
    """The node pushes one aero state per step; that path must give the batch's samples, none lost."""
    speeds = np.concatenate([np.full(500, 52.2), np.linspace(52.2, 10.0, 700), np.full(300, 10.0)])
    t = _aero_times(speeds)
    w = 2 * np.pi * np.array([7.5, 23.0, 186.0])
    q = np.sin(np.outer(t, w))
    qd = w * np.cos(np.outer(t, w))
    single = DaqResampler(FS, 0.0, 3)
    blocks = [single.push(t[i : i + 1], q[i], qd[i]) for i in range(t.size)]
    batch = DaqResampler(FS, 0.0, 3).push(t, q, qd)
    idx = np.concatenate([b.first_index + np.arange(b.times_s.size) for b in blocks])
    assert np.array_equal(idx, np.arange(batch.times_s.size))
    assert np.array_equal(np.concatenate([b.q for b in blocks]), batch.q)
    assert np.array_equal(np.concatenate([b.qdot for b in blocks]), batch.qdot)
    # ...and it is the textbook Hermite interpolant (vectorised form) to rounding.
    i = np.searchsorted(t, batch.times_s, side="left") - 1
    i = np.clip(i, 0, t.size - 2)
    qv, _ = hermite_cubic(t[i], t[i + 1], q[i], qd[i], q[i + 1], qd[i + 1], batch.times_s)
    assert np.allclose(batch.q, qv, rtol=0, atol=1e-14)
