"""Frozen gust field: spectra (theory and generated), variance, seeding, convection, speed changes."""

import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy import integrate, signal

from tunnel_sim.config import TurbulenceConfig
from tunnel_sim.rig.turbulence import (
    VON_KARMAN_B,
    FrozenGustField,
    gust_correlation,
    gust_correlation_2d,
    gust_kernel,
    gust_kernel_2d,
    gust_psd_one_sided,
    gust_psd_sampled_one_sided,
    gust_psd_temporal_one_sided,
)

D = 0.381 / 15  # lattice panel, m
CASES = [(s, c) for s in ("dryden", "von_karman") for c in ("vertical", "streamwise")]


def _record(cfg, seed, n, component="vertical"):
    """Normalised field seen at one fixed collocation point over n aero steps."""
    field = FrozenGustField(cfg, seed, D, x_origin_m=0.75 * D, x_min_m=0.0, x_max_m=0.381)
    x = np.array([0.75 * D])  # x only: these configurations are spanwise="correlated"
    out = np.empty(n)
    for k in range(n):
        out[k] = field.normalised(component, x)[0]
        field.advance()
    return out


def _record_bulk(cfg, seed, n, component="vertical"):
    """The same sequence read in one call: n grid points over a (long) plate at step 0, upstream first."""
    field = FrozenGustField(cfg, seed, D, x_origin_m=0.0, x_min_m=0.0, x_max_m=(n - 1) * D)
    return field.normalised(component, D * np.arange(n))[::-1]


C1 = TurbulenceConfig(spanwise="correlated")


def test_bulk_read_is_the_stepped_sequence():
    cfg = C1
    stepped = _record(cfg, 5, 3000)
    field = FrozenGustField(cfg, 5, D, x_origin_m=0.75 * D, x_min_m=0.0, x_max_m=0.381)
    # At step 0 the point at 0.75 d sees field sample 0; after k steps, sample k, which at step 0 lies
    # k panels upstream. Read samples 0..14 (on the plate at step 0) and compare the overlap.
    on_plate = field.normalised("vertical", 0.75 * D + D * np.arange(15))
    assert np.array_equal(on_plate[0], stepped[0])
    field.advance(2999)
    later = field.normalised("vertical", 0.75 * D + D * np.arange(15))
    assert np.array_equal(later[0], stepped[-1])
    assert np.array_equal(later[::-1][-15:], stepped[-15:])


def test_von_karman_constant():
    assert VON_KARMAN_B == pytest.approx(1.339, abs=5e-4)


@pytest.mark.parametrize("spectrum,component", CASES)
def test_theoretical_psd_integrates_to_the_variance_and_is_the_transform_of_the_correlation(spectrum, component):
    L = 0.5
    total = integrate.quad(lambda k: gust_psd_one_sided(k, 1.0, L, spectrum, component), 0, np.inf, limit=500)[0]
    assert total == pytest.approx(1.0, rel=1e-8)
    # One-sided PSD (cycles/m) = 4 int_0^inf R(xi) cos(2 pi kappa xi) dxi.
    for kappa in (0.0, 0.3, 2.0):
        phi = 4.0 * integrate.quad(lambda x: gust_correlation(x, L, spectrum, component), 0, 80 * L,
                                   weight="cos", wvar=2 * math.pi * kappa, limit=2000)[0]
        assert gust_psd_one_sided(kappa, 1.0, L, spectrum, component) == pytest.approx(phi, rel=1e-6)
    # Integral scale: L along x for u, L/2 for w (isotropy).
    scale = integrate.quad(lambda x: gust_correlation(x, L, spectrum, component), 0, 80 * L, limit=500)[0]
    assert scale == pytest.approx(L if component == "streamwise" else L / 2, rel=1e-6)


def test_temporal_psd_is_the_spatial_one_convected():
    U, I, L = 40.0, 0.01, 0.5
    f = np.array([0.5, 5.0, 50.0])
    s_t = gust_psd_temporal_one_sided(f, U, I, L, "dryden", "vertical")
    assert np.allclose(s_t, gust_psd_one_sided(f / U, I * U, L, "dryden", "vertical") / U, rtol=1e-15)
    total = integrate.quad(lambda ff: gust_psd_temporal_one_sided(ff, U, I, L, "von_karman", "streamwise"),
                           0, np.inf, limit=500)[0]
    assert total == pytest.approx((I * U) ** 2, rel=1e-7)


@pytest.mark.parametrize("spectrum,component", CASES)
def test_kernel_reproduces_the_sampled_correlation(spectrum, component):
    h = gust_kernel(D, 0.5, spectrum, component)
    assert np.sum(h**2) == pytest.approx(1.0, rel=1e-14)
    lags = np.arange(0, 60)
    auto = np.array([np.dot(h[: h.size - k], h[k:]) for k in lags])
    assert np.allclose(auto, gust_correlation(lags * D, 0.5, spectrum, component), atol=2e-5)


@pytest.mark.parametrize("spectrum,component", CASES)
def test_generated_field_psd_and_variance(spectrum, component):
    """Welch PSD of 2^17 samples vs the sampled-field PSD, in 16 bands from 2 bins to Nyquist: within 8 %.

    Also vs the continuous PSD in the band where the folding (aliasing) changes it by less than 1 %.
    """
    cfg = TurbulenceConfig(spectrum=spectrum, length_scale_m=0.5, spanwise="correlated")
    n = 2**17
    g = _record_bulk(cfg, 7, n, component)
    # Variance of a correlated record: standard error ~ sqrt(2 sum rho^2 / n) ~ 1.7 %; 4 sigma.
    assert np.var(g) == pytest.approx(1.0, rel=0.07)
    kappa, p = signal.welch(g, fs=1.0 / D, nperseg=1024)
    s_sampled = gust_psd_sampled_one_sided(kappa, 1.0, 0.5, spectrum, component, D)
    bands = np.array_split(np.arange(2, kappa.size), 16)
    for b in bands:
        assert np.mean(p[b]) / np.mean(s_sampled[b]) == pytest.approx(1.0, abs=0.08), kappa[b[0]]
    s_cont = gust_psd_one_sided(kappa, 1.0, 0.5, spectrum, component)
    good = np.abs(s_sampled / s_cont - 1.0) < 0.01
    good[:2] = False
    assert good.sum() >= 20  # a real band (low wavenumbers), not an empty check
    assert np.mean(p[good]) / np.mean(s_cont[good]) == pytest.approx(1.0, abs=0.08)


def test_sampled_psd_tends_to_the_continuous_one_as_the_grid_refines():
    kappa = np.array([0.1, 1.0, 3.0])
    cont = gust_psd_one_sided(kappa, 1.0, 0.5, "von_karman", "vertical")
    err = [np.max(np.abs(gust_psd_sampled_one_sided(kappa, 1.0, 0.5, "von_karman", "vertical", d) / cont - 1))
           for d in (D, D / 4)]
    assert err[1] < err[0] / 4


def test_seed_repeats_exactly_and_differs_between_seeds():
    cfg = C1
    a = _record(cfg, 3, 9000)
    b = _record(cfg, 3, 9000)
    c = _record(cfg, 4, 9000)
    assert np.array_equal(a, b)
    assert abs(np.corrcoef(a, c)[0, 1]) < 0.1


def test_components_are_independent_and_switchable():
    cfg = TurbulenceConfig(spectrum="dryden", spanwise="correlated")
    w = _record_bulk(cfg, 5, 2**15, "vertical")
    u = _record_bulk(cfg, 5, 2**15, "streamwise")
    assert abs(np.corrcoef(w, u)[0, 1]) < 0.05
    off = FrozenGustField(TurbulenceConfig(vertical=False, spanwise="correlated"), 5, D, 0.75 * D)
    s = off.sample([0.1, 0.2], 30.0)
    assert np.all(s.w_mps == 0.0) and np.any(s.u_mps != 0.0)


def test_frozen_convection_one_panel_per_step():
    """What a point sees now, the point one panel downstream sees one step later."""
    field = FrozenGustField(C1, 11, D, x_origin_m=0.75 * D)
    x = 0.75 * D + D * np.arange(15)
    g0 = field.normalised("vertical", x)
    field.advance()
    g1 = field.normalised("vertical", x)
    assert np.array_equal(g1[1:], g0[:-1])
    # Off-grid points interpolate linearly between the two neighbours.
    mid = field.normalised("vertical", x[:-1] + 0.3 * D)
    assert np.allclose(mid, 0.7 * g1[:-1] + 0.3 * g1[1:], rtol=1e-14)


def test_amplitude_scales_with_speed_and_a_speed_change_does_not_jump_the_field():
    cfg = TurbulenceConfig(intensity=0.01)  # isotropic: (x, y) points
    x = np.column_stack([0.75 * D + D * np.arange(15), 0.5 * D + D * np.arange(15)])
    steady = FrozenGustField(cfg, 2, D, 0.75 * D)
    varying = FrozenGustField(cfg, 2, D, 0.75 * D)
    speeds = np.concatenate([np.full(500, 20.0), np.linspace(20.0, 45.0, 500)])
    for u in speeds:
        a = steady.sample(x, 30.0)
        b = varying.sample(x, u)
        # The same spatial field; only the physical amplitude intensity * U differs.
        assert np.allclose(b.w_mps * 30.0, a.w_mps * u, rtol=1e-13, atol=0)
        steady.advance()
        varying.advance()


def test_field_does_not_depend_on_how_calls_are_batched():
    cfg = TurbulenceConfig(spectrum="von_karman")
    x = np.array([[0.75 * D, 0.5 * D], [0.2, 0.1], [0.3, 0.37]])
    f1 = FrozenGustField(cfg, 9, D, 0.75 * D, page_samples=4096)
    f2 = FrozenGustField(cfg, 9, D, 0.75 * D, page_samples=4096)
    r1, r2 = [], []
    for _ in range(6000):
        r1.append(f1.normalised("vertical", x))
        f1.advance()
    k = 0
    while k < 6000:
        r2.append(f2.normalised("vertical", x))
        f2.advance(1)
        k += 1
        if k % 7 == 0 and k < 6000:  # an occasional extra query must not disturb the stream
            f2.normalised("streamwise", x)
    assert np.array_equal(np.array(r1), np.array(r2))


class _ConcatenatingStream:
    """The paged generator as it was before its buffers (every page concatenated onto the kept window): the
    oracle of the buffered one, whose values must be the same bits for any sequence of calls."""

    def __init__(self, stream):
        self.s = stream  # a fresh GustStream: its kernel spectrum, page, taps and generator are borrowed
        self.noise = np.empty((stream._n_lines, 0))
        self.noise_start = stream._noise_start
        self.values = np.empty((stream._n_lines, 0))
        self.start = stream._start

    def window(self, hi):
        s, m, page = self.s, self.s._m, self.s._page
        while self.start + self.values.shape[1] <= hi:
            s0 = self.start + self.values.shape[1]
            while self.noise_start + self.noise.shape[1] < s0 + page + m:
                self.noise = np.concatenate([self.noise, s._rng.standard_normal((s._n_lines, page))], axis=1)
            i0 = s0 - m - self.noise_start
            seg_hat = np.fft.rfft(self.noise[:, i0 : i0 + page + 2 * m], n=s._nfft, axis=1)
            parts = np.stack([seg_hat.real.T, seg_hat.imag.T], axis=-1)
            prod = np.matmul(s._kernel_hat, parts)
            full = np.fft.irfft((prod[:, :, 0] + 1j * prod[:, :, 1]).T, n=s._nfft, axis=1)
            self.values = np.concatenate([self.values, full[:, m : m + page]], axis=1)
        return self.values, self.start

    def discard_before(self, index):
        drop = index - self.start
        if drop > 4 * self.s._page:
            self.values = self.values[:, drop:].copy()
            self.start = index
            keep = index - self.s._m - self.noise_start
            self.noise = self.noise[:, keep:]
            self.noise_start += keep


@pytest.mark.parametrize("page", [64, 4096])
@pytest.mark.parametrize("prefetch", [False, True], ids=["in-place", "pages-ahead-on-a-thread"])
def test_buffered_stream_is_the_concatenating_one_bit_for_bit(page, prefetch):
    """Reads of random lengths, long stretches advanced without a read (a tunnel off) and jumps past what was
    generated: the buffers, reused, shifted and grown, give the same values as concatenating every page; so
    do pages computed ahead on another thread (taken where they fit, their noise queued where not)."""
    cfg = TurbulenceConfig()  # isotropic: 2-D kernel on several lines
    ref_field = FrozenGustField(cfg, 11, D, 0.75 * D, 0.0, 0.381, 0.5 * D, 0.0, 0.381, page_samples=page)
    field = FrozenGustField(cfg, 11, D, 0.75 * D, 0.0, 0.381, 0.5 * D, 0.0, 0.381, page_samples=page)
    ref = _ConcatenatingStream(ref_field._streams["vertical"])
    stream = field._streams["vertical"]
    with ThreadPoolExecutor(max_workers=1) as pages:
        if prefetch:
            field.prefetch_with(pages)
        _read_like_a_tunnel(stream, ref, page)
    if prefetch:  # the thread's pages were used (not only the fallback), and not every time (jumps)
        assert 0 < stream.pages_taken_ahead
    else:
        assert stream.pages_taken_ahead == 0


@pytest.mark.parametrize("page", [64, 4096])
def test_a_page_ahead_cancelled_with_its_executor_costs_nothing(page):
    # the node shuts its executor down with cancel_futures: a page still queued then never runs (and draws
    # no noise); the stream goes on computing in place, and the field is the same
    cfg = TurbulenceConfig()
    fields = [FrozenGustField(cfg, 3, D, 0.75 * D, 0.0, 0.381, 0.5 * D, 0.0, 0.381, page_samples=page) for _ in range(2)]
    ref, stream = (f._streams["vertical"] for f in fields)
    blocker = ThreadPoolExecutor(max_workers=1)
    gate = threading.Event()
    blocker.submit(gate.wait)  # the executor's one worker is busy: the page ahead waits in its queue
    fields[1].prefetch_with(blocker)
    values, start = stream.window(0, 10)
    first = values[:, -start : 11 - start].copy()
    assert stream._ahead is not None and not stream._ahead.done()
    blocker.shutdown(wait=False, cancel_futures=True)
    gate.set()
    fields[1].prefetch_with(None)
    hi = 3 * stream._page
    values, start = stream.window(0, hi)
    ref_values, ref_start = ref.window(0, hi)
    assert np.array_equal(first, ref_values[:, -ref_start : 11 - ref_start])
    assert np.array_equal(values[:, -start : hi + 1 - start], ref_values[:, -ref_start : hi + 1 - ref_start])
    assert stream.pages_taken_ahead == 0


def _read_like_a_tunnel(stream, ref, page: int) -> None:
    rng = np.random.default_rng(0)
    index = 0
    for k in range(300):
        n = int(rng.integers(1, 40 * page // 64))
        if k % 40 < 8:  # tunnel off: advanced, never read; sometimes a jump of many pages
            index += n * (6 if k % 40 == 7 else 1)
        else:
            lo, hi = index, index + n
            values, start = stream.window(lo, hi)
            ref_values, ref_start = ref.window(hi)
            assert np.array_equal(values[:, lo - start : hi + 1 - start], ref_values[:, lo - ref_start : hi + 1 - ref_start])
            index += n
        stream.discard_before(index - 20)
        ref.discard_before(index - 20)
        if k % 7 == 3:
            time.sleep(0.002)  # sometimes the page ahead is ready when it is needed, sometimes not
    with pytest.raises(ValueError, match="already been discarded"):
        stream.window(stream._start - 1, stream._start + 5)


def test_bad_input():
    with pytest.raises(ValueError, match="seed"):
        FrozenGustField(TurbulenceConfig(), -1, D)
    f = FrozenGustField(TurbulenceConfig(), 1, D, 0.75 * D, 0.0, 0.381, 0.5 * D, 0.0, 0.381)
    with pytest.raises(ValueError, match=r"x must lie in \[0, 0.381\]"):
        f.sample([[0.5, 0.1]], 20.0)
    with pytest.raises(ValueError, match=r"y must lie in"):
        f.sample([[0.1, 0.4]], 20.0)
    with pytest.raises(ValueError, match=r"shape \(p, 2\)"):
        f.sample([0.1], 20.0)
    with pytest.raises(ValueError, match="speed"):
        f.sample([[0.1, 0.1]], float("nan"))


# ---------------------------------------------------------------- spanwise="isotropic" (default)

LINES = 0.5 * D + D * np.arange(15)  # strip mid-lines of the lattice


@pytest.mark.parametrize("component", ["vertical", "streamwise"])
def test_isotropic_kernel_reproduces_the_2d_correlation(component):
    """sum_m sum_k H[m, j, k] H[m + lag, j', k] = R(lag d, (j' - j) d) of isotropic turbulence."""
    h = gust_kernel_2d(D, 0.5, "von_karman", component, 15)
    for dj, lag in ((0, 0), (0, 4), (3, 0), (6, 5), (14, 1), (14, 20)):
        a, b = h[: h.shape[0] - lag, 0, :], h[lag:, dj, :]
        assert np.sum(a * b) == pytest.approx(gust_correlation_2d(lag * D, dj * D, 0.5, "von_karman", component),
                                              abs=2e-5)


def test_2d_correlation_limits():
    # Along x the 2-D correlations are the 1-D ones; for w they depend on r only.
    xi = np.array([0.0, 0.1, 0.7])
    for c in ("vertical", "streamwise"):
        assert np.allclose(gust_correlation_2d(xi, 0.0, 0.5, "dryden", c), gust_correlation(xi, 0.5, "dryden", c))
    assert np.allclose(gust_correlation_2d(0.0, xi, 0.5, "dryden", "vertical"),
                       gust_correlation_2d(xi, 0.0, 0.5, "dryden", "vertical"))
    # u across the stream is transverse: g.
    assert np.allclose(gust_correlation_2d(0.0, xi, 0.5, "dryden", "streamwise"), gust_correlation(xi, 0.5, "dryden", "vertical"))


def test_isotropic_field_statistics_across_the_span():
    """Generated strips: each has the 1-D spectrum; their correlation follows g(dy) (Dryden, w)."""
    cfg = TurbulenceConfig(spectrum="dryden", spanwise="isotropic")
    n = 2**16
    field = FrozenGustField(cfg, 21, D, x_origin_m=0.0, x_min_m=0.0, x_max_m=(n - 1) * D,
                            y_origin_m=0.5 * D, y_min_m=0.0, y_max_m=0.381)
    x = D * np.arange(n)
    lines = np.array([field.normalised("vertical", np.column_stack([x, np.full(n, y)])) for y in LINES[[0, 3, 14]]])
    kappa, p = signal.welch(lines[2], fs=1.0 / D, nperseg=1024)
    s = gust_psd_sampled_one_sided(kappa, 1.0, 0.5, "dryden", "vertical", D)
    for b in np.array_split(np.arange(2, kappa.size), 8):
        assert np.mean(p[b]) / np.mean(s[b]) == pytest.approx(1.0, abs=0.1)
    for j, dy in ((1, 3 * D), (2, 14 * D)):
        r_est = np.mean(lines[0] * lines[j])
        # Standard error of a correlation estimate over ~n d / L independent lengths: < 0.03 here.
        assert r_est == pytest.approx(float(gust_correlation_2d(0.0, dy, 0.5, "dryden", "vertical")), abs=0.06)
    assert np.var(lines[1]) == pytest.approx(1.0, rel=0.1)


def test_isotropic_field_on_the_lattice_points_and_convection():
    from tunnel_sim.aero.lattice import build_lattice
    from tunnel_sim.config import SimConfig

    sim = SimConfig()
    coll = build_lattice(sim.planform, sim.aero).collocation_m
    field = FrozenGustField(TurbulenceConfig(), 4, D, 0.75 * D, 0.0, 0.381, 0.5 * D, 0.0, 0.381)
    g0 = field.sample(coll, 30.0)
    assert g0.w_mps.shape == (coll.shape[0],) and np.all(np.isfinite(g0.w_mps))
    field.advance()
    g1 = field.sample(coll + np.array([D, 0.0]) * (coll[:, :1] + D <= 0.381), 30.0)
    moved = coll[:, 0] + D <= 0.381
    # Frozen: one panel downstream per step; exact on the grid, to rounding for the interpolated
    # (triangular-cell) points.
    assert np.allclose(g1.w_mps[moved], g0.w_mps[moved], rtol=1e-12, atol=1e-15)
    assert np.allclose(g1.u_mps[moved], g0.u_mps[moved], rtol=1e-12, atol=1e-15)
    squares = moved & np.isclose(coll[:, 0] / D % 1.0, 0.75)
    assert squares.sum() > 90 and np.array_equal(g1.w_mps[squares], g0.w_mps[squares])
    # A probe gives the same values as the points.
    probe = field.probe(coll)
    assert np.array_equal(field.sample(probe, 30.0).w_mps, field.sample(coll, 30.0).w_mps)


def test_gust_in_time_at_a_fixed_point_has_the_convected_spectrum():
    """What the plate feels: the sequence at one point, one sample per aero step dt = d / U, has the
    one-sided temporal PSD Phi(f / U) / U with sigma = intensity U (physical units), here at 40 m/s,
    in 8 bands from 1 Hz up to where the folding at f_Nyq = U / 2d = 787 Hz changes it by 2 % (63 Hz for
    von Karman, computed): within 8 %."""
    u, intensity = 40.0, 0.01
    cfg = TurbulenceConfig(intensity=intensity, spectrum="von_karman", spanwise="correlated")
    w = intensity * u * _record_bulk(cfg, 17, 2**18)
    f, p = signal.welch(w, fs=u / D, nperseg=2048)  # 255 averages: ~2 % per band of 10 bins
    theory = gust_psd_temporal_one_sided(f, u, intensity, 0.5, "von_karman", "vertical")
    folded = gust_psd_sampled_one_sided(f / u, intensity * u, 0.5, "von_karman", "vertical", D) / u
    band = (f >= 1.0) & (np.abs(folded / theory - 1) < 0.02) & (f < 0.5 * u / D)
    assert band.sum() > 60 and f[band].max() > 50.0  # covers the flutter modes (7.5-35 Hz) with margin
    for b in np.array_split(np.flatnonzero(band), 8):
        assert np.mean(p[b]) / np.mean(theory[b]) == pytest.approx(1.0, abs=0.08), f[b[0]]


@pytest.mark.parametrize("spanwise", ["isotropic", "correlated"])
def test_block_of_future_steps_equals_stepping(spanwise):
    from tunnel_sim.aero.lattice import build_lattice
    from tunnel_sim.config import SimConfig

    sim = SimConfig()
    coll = build_lattice(sim.planform, sim.aero).collocation_m
    cfg = TurbulenceConfig(spanwise=spanwise)
    a = FrozenGustField(cfg, 6, D, 0.75 * D, 0.0, 0.381, 0.5 * D, 0.0, 0.381)
    b = FrozenGustField(cfg, 6, D, 0.75 * D, 0.0, 0.381, 0.5 * D, 0.0, 0.381)
    a.advance(5000)  # across a page boundary
    b.advance(5000)
    block = a.probe(coll).normalised_block("vertical", 300)
    probe_b = b.probe(coll)
    for i in range(300):
        assert np.array_equal(block[i], b.normalised("vertical", probe_b))
        b.advance()
    scale = 0.04 * 52.2  # the node's intensity * U: scaled in the gather, the same bits as scaled after it
    assert np.array_equal(a.probe(coll).normalised_block("vertical", 300, scale), scale * block)
    assert np.array_equal(a.probe(coll).normalised_block("streamwise", 300, scale),
                          scale * a.probe(coll).normalised_block("streamwise", 300))
