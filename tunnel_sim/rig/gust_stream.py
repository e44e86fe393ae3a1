"""The generator of a frozen gust field: seeded noise filtered by a kernel, page by page, on a set of lines.

One concept: :class:`GustStream`, a unit-variance field on ``n_lines`` parallel lines whose samples are a
fixed function of the seed and the kernel (FFT pages of a fixed length, so the caller's pattern of requests
does not change a bit), kept over a sliding window; :func:`cached_kernel` memoises the generating kernels of
:mod:`tunnel_sim.rig.gust_spectra`. The field that convects it over the plate is
:class:`tunnel_sim.rig.turbulence.FrozenGustField`.
"""

from __future__ import annotations

import collections
import functools
from concurrent.futures import Executor, Future
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.fft import next_fast_len

from tunnel_sim.rig.gust_spectra import gust_kernel, gust_kernel_2d

__all__ = ["GustStream", "cached_kernel"]


#: Largest kernel-spectrum table (complex entries) a 2-D stream may hold before it refuses.
_MAX_TABLE_ENTRIES = 12_000_000


class _PageAhead(NamedTuple):
    """A page computed ahead (:meth:`GustStream.prefetch_with`): valid if the stream is still where it was."""

    first_index: int
    """Field index of the page's first sample."""
    noise_end: int
    """Field index one past the last noise sample the stream held when the page was asked for."""
    draws: list[NDArray[np.float64]]
    """The noise blocks drawn for it, (n_lines, page) each, in the order drawn."""
    values: NDArray[np.float64]
    """The page, (n_lines, page)."""


class GustStream:
    """Unit-variance field on ``n_lines`` lines, generated page by page from its own seeded noise.

    Output ``v[j, s] = sum_m sum_k H[m, j, k] noise[k, s - m]``, computed per page of ``page`` samples by FFT
    (the same arithmetic for a page whatever the caller's pattern, so the stream is reproducible).

    Notes
    -----
    With :meth:`prefetch_with`, the page after the one just made is computed on an executor's thread while
    the caller goes on. It is taken only where the stream would have computed the same page from the same
    noise (same first index, the same noise held before it); otherwise its noise draws are queued and the page
    is computed as without the executor. The noise is drawn in one order either way, so the field is the same
    bit for bit with or without prefetching.
    """

    def __init__(self, kernel: NDArray[np.float64], rng: np.random.Generator, first_index: int, page: int) -> None:
        if kernel.ndim == 1:
            kernel = kernel[:, None, None]
        self._n_lines = kernel.shape[1]
        self._m = (kernel.shape[0] - 1) // 2
        self._rng = rng
        self._page = max(int(page), 2 * self._m)
        self._nfft = next_fast_len(self._page + 4 * self._m + 1, real=True)
        n_freq = self._nfft // 2 + 1
        if n_freq * self._n_lines**2 > _MAX_TABLE_ENTRIES:
            raise ValueError(
                f"turbulence: the integral scale is too long for spanwise='isotropic' on this grid "
                f"(kernel of {kernel.shape[0]} taps x {self._n_lines}^2 lines); use spanwise='correlated' "
                "(with a scale much longer than the span the field is nearly fully correlated anyway)"
            )
        # The kernel is even in the lag (H[-m] = H[m]): placed zero-phase (lag m at index m mod nfft) its
        # spectrum is real, so a page costs a real (J, K) x (K, 2) product per wavenumber, not a complex one.
        m = self._m
        zero_phase = np.zeros((self._nfft,) + kernel.shape[1:])
        zero_phase[: m + 1] = kernel[m:]
        if m:
            zero_phase[-m:] = kernel[:m]
        self._kernel_hat = np.ascontiguousarray(np.fft.rfft(zero_phase, axis=0).real)  # (F, J, K), real
        # Noise and values live in preallocated buffers, a page appended in place (it costs its own samples,
        # not a copy of the whole window); column 0 of a buffer is field index ``*_start`` and ``*_len``
        # columns are filled. discard_before moves the live columns to the front, as rarely as it always did.
        self._noise = np.empty((self._n_lines, 8 * self._page + 4 * self._m))
        self._noise_len = 0
        self._noise_start = first_index - self._m
        self._values = np.empty((self._n_lines, 8 * self._page))
        self._values_len = 0
        self._start = first_index
        self._pending_draws: collections.deque[NDArray[np.float64]] = collections.deque()
        self._executor: Executor | None = None
        self._ahead: Future[_PageAhead] | None = None
        self.pages_taken_ahead = 0
        """Pages taken from the executor (a count for tests and benchmarks)."""

    def prefetch_with(self, executor: Executor | None) -> None:
        """Compute each next page on ``executor`` (one worker is enough) while the caller goes on; None: not.

        The field does not change (see Notes of the class). The executor belongs to the caller, who shuts it
        down; a page still being computed is waited for when it is needed.
        """
        self._executor = executor

    @property
    def n_lines(self) -> int:
        return self._n_lines

    def _ensure(self, last_index: int) -> None:
        made = False
        while self._start + self._values_len <= last_index:
            s0 = self._start + self._values_len
            ahead = self._take_ahead(s0)
            need_end = s0 + self._page + self._m
            while self._noise_start + self._noise_len < need_end:
                self._noise_room(self._page)
                self._noise[:, self._noise_len : self._noise_len + self._page] = self._draw()
                self._noise_len += self._page
            if ahead is None:
                i0 = s0 - self._m - self._noise_start
                page = self._page_values(self._noise[:, i0 : i0 + self._page + 2 * self._m])
            else:
                page = ahead
            self._values_room(self._page)
            self._values[:, self._values_len : self._values_len + self._page] = page
            self._values_len += self._page
            made = True
        if made and self._executor is not None:
            self._ask_ahead()

    def _draw(self) -> NDArray[np.float64]:
        """The next block of noise, (n_lines, page): one drawn ahead for a page not taken, else a fresh one."""
        if self._pending_draws:
            return self._pending_draws.popleft()
        return self._rng.standard_normal((self._n_lines, self._page))

    def _page_values(self, seg: NDArray[np.float64]) -> NDArray[np.float64]:
        """A page of values (n_lines, page) from its noise ``seg`` (n_lines, page + 2 M), noise index s0 - M on."""
        seg_hat = np.fft.rfft(seg, n=self._nfft, axis=1)  # (K, F)
        if self._n_lines == 1:
            out_hat = self._kernel_hat[:, 0, 0][None, :] * seg_hat
        else:
            # one real (J, K) @ (K, 2) product per wavenumber (real and imaginary parts of the noise's
            # spectrum), batched: ~20x faster than an einsum over the complex kernel
            parts = np.stack([seg_hat.real.T, seg_hat.imag.T], axis=-1)  # (F, K, 2)
            prod = np.matmul(self._kernel_hat, parts)  # (F, J, 2)
            out_hat = (prod[:, :, 0] + 1j * prod[:, :, 1]).T
        full = np.fft.irfft(out_hat, n=self._nfft, axis=1)
        # zero-phase kernel: sample s0 + t is full[M + t] (seg[0] is noise index s0 - M); no wrap-around
        return full[:, self._m : self._m + self._page]

    def _ask_ahead(self) -> None:
        """Start computing the page after the last one made, on the executor (its noise drawn there)."""
        if self._ahead is not None or self._pending_draws:
            return  # one at a time, and only when the next draws would be fresh ones
        s0 = self._start + self._values_len
        noise_end = self._noise_start + self._noise_len
        lo = s0 - self._m - self._noise_start
        if lo < 0:
            return
        held = self._noise[:, lo : self._noise_len].copy()
        n_draws = max(0, -(-(s0 + self._page + self._m - noise_end) // self._page))
        try:
            self._ahead = self._executor.submit(self._compute_ahead, s0, noise_end, held, n_draws)  # type: ignore[union-attr]
        except RuntimeError:  # the executor was shut down: compute pages here from now on
            self._executor = None

    def _compute_ahead(self, s0: int, noise_end: int, held: NDArray[np.float64], n_draws: int) -> _PageAhead:
        """On the executor's thread: draw the page's noise and compute it (touches only its own arrays and the
        stream's generator, which nothing else draws from until the page is taken)."""
        draws = [self._rng.standard_normal((self._n_lines, self._page)) for _ in range(n_draws)]
        seg = np.concatenate([held, *draws], axis=1)[:, : self._page + 2 * self._m]
        return _PageAhead(s0, noise_end, draws, self._page_values(seg))

    def _take_ahead(self, s0: int) -> NDArray[np.float64] | None:
        """The page computed ahead if it is the one starting at ``s0`` from the noise held now; else None (its
        noise draws are queued, to be drawn in their turn)."""
        future, self._ahead = self._ahead, None
        if future is None or future.cancelled():  # a cancelled page never ran: it drew nothing
            return None
        ahead = future.result()
        self._pending_draws.extend(ahead.draws)
        same_noise = (ahead.noise_end == self._noise_start + self._noise_len
                      and self._noise_start <= s0 - self._m)
        if ahead.first_index != s0 or not same_noise:
            return None
        self.pages_taken_ahead += 1
        return ahead.values

    def _values_room(self, columns: int) -> None:
        """Grow the value buffer if ``columns`` more do not fit."""
        if self._values_len + columns > self._values.shape[1]:
            grown = np.empty((self._n_lines, 2 * (self._values_len + columns)))
            grown[:, : self._values_len] = self._values[:, : self._values_len]
            self._values = grown

    def _noise_room(self, columns: int) -> None:
        """Grow the noise buffer if ``columns`` more do not fit."""
        if self._noise_len + columns > self._noise.shape[1]:
            grown = np.empty((self._n_lines, 2 * (self._noise_len + columns)))
            grown[:, : self._noise_len] = self._noise[:, : self._noise_len]
            self._noise = grown

    def window(self, lo: int, hi: int) -> tuple[NDArray[np.float64], int]:
        """Values (n_lines, k) covering field indices lo..hi, and the field index of column 0.

        The array is the stream's C-contiguous buffer (its columns past those filled are not values): read
        it at once, flat with the row stride ``k``, and do not keep it across calls.
        """
        if lo < self._start:
            raise ValueError(
                f"turbulence: field sample {lo} has already been discarded (oldest kept: {self._start}); "
                "a point lies downstream of x_max_m"
            )
        self._ensure(hi)
        return self._values, self._start

    def discard_before(self, index: int) -> None:
        """Forget the field before ``index`` once more than four pages of it are kept.

        A jump past what was generated starts the next page at ``index`` (the noise stream continuing where
        it was), exactly as before the buffers: the field is a function of the seed and the sequence of calls.
        """
        drop = index - self._start
        if drop > 4 * self._page:
            self._values_len = _drop_front(self._values, self._values_len, drop)
            self._start = index
            noise_keep = index - self._m - self._noise_start
            self._noise_len = _drop_front(self._noise, self._noise_len, noise_keep)
            self._noise_start += noise_keep


def _drop_front(buffer: NDArray[np.float64], filled: int, drop: int) -> int:
    """Move the filled columns after the first ``drop`` to the front of ``buffer``; the new filled count."""
    if drop >= filled:
        return 0
    if drop > 0:
        buffer[:, : filled - drop] = buffer[:, drop:filled].copy()
    return filled - max(drop, 0)


@functools.lru_cache(maxsize=16)
def cached_kernel(spacing_m: float, length_scale_m: float, spectrum: str, component: str,
                   n_lines: int) -> NDArray[np.float64]:
    """Kernels are pure functions of their arguments: memoise them (read-only) across fields."""
    if n_lines == 1:
        k = gust_kernel(spacing_m, length_scale_m, spectrum, component)
    else:
        k = gust_kernel_2d(spacing_m, length_scale_m, spectrum, component, n_lines)
    k.setflags(write=False)
    return k
