"""Free-stream turbulence: a seeded, frozen gust field convected over the plate.

Model
-----
Taylor's frozen-turbulence hypothesis: the gust velocity is a function of the streamwise coordinate in the
frame moving with the air, ``g(x - X(t))``, with ``X(t)`` the distance the air has travelled. The vortex
lattice convects its wake one panel ``d`` per aerodynamic step (``U dt = d``), so the field is generated in
SPACE on a grid of spacing ``d`` and advances exactly one sample per aerodynamic step. The normalised spatial
sequence (unit standard deviation) therefore does not depend on the speed; the physical gust is
``intensity * U * g``. When the speed changes the field simply continues: no jump, no re-seeding.

Components: the vertical (normal, ``w_g``, positive up, the transverse component of isotropic turbulence
along x) and the streamwise (``u_g``, positive downstream, the longitudinal component). For isotropic
turbulence they are uncorrelated along a line in x, so they come from independent noise streams.
``length_scale_m`` is the longitudinal integral scale L (of ``u_g`` along x); the transverse component then
has integral scale L/2. Both components have standard deviation ``intensity * U``.

The spectra, the correlations and the generating kernels are :mod:`tunnel_sim.rig.gust_spectra`; the
seeded, paged generation of the field on its lines is :mod:`tunnel_sim.rig.gust_stream`.

Spanwise treatment (``TurbulenceConfig.spanwise``):

- ``"isotropic"`` (default): the field is generated on spanwise lines ``y = y_origin + k d`` (the strips'
  mid-lines), partially correlated as in isotropic turbulence: with ``r`` the separation in the plate's
  plane, ``R_ww = sigma^2 g(r)`` and ``R_uu = sigma^2 (f(r) dx^2 + g(r) dy^2) / r^2`` (``R_uw = 0``). The
  lines form one vector process in x, generated with the matrix square root of its exact sampled
  cross-spectral matrix. Each line alone has exactly the 1-D statistics above. With L = 0.5 m the root
  and tip strips (0.36 m apart) have a w correlation of only 0.3, so the span is far from coherent.
- ``"correlated"``: a function of x only, fully correlated across the span (the simple standard choice;
  it over-states the coherent, lift-producing part of the buffeting at wavelengths below the span).

Values between grid points (the triangular leading-edge cells' collocation points lie at 0.875 d, off the
squares' 0.75 d) are interpolated (bi)linearly; points on the grid get the exact sample.
"""

from __future__ import annotations

import math
from concurrent.futures import Executor
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from tunnel_sim.config import TurbulenceConfig
from tunnel_sim.rig.gust_stream import GustStream, cached_kernel
from tunnel_sim.rig.gust_spectra import (  # noqa: F401 - the spectra are re-exported with the field
    GUST_COMPONENTS,
    VON_KARMAN_B,
    gust_correlation,
    gust_correlation_2d,
    gust_kernel,
    gust_kernel_2d,
    gust_psd_one_sided,
    gust_psd_sampled_one_sided,
    gust_psd_temporal_one_sided,
)

__all__ = [
    "VON_KARMAN_B",
    "gust_correlation",
    "gust_psd_one_sided",
    "gust_psd_sampled_one_sided",
    "gust_psd_temporal_one_sided",
    "gust_kernel",
    "gust_correlation_2d",
    "gust_kernel_2d",
    "GustSample",
    "GustProbe",
    "FrozenGustField",
]

class GustSample(NamedTuple):
    """Gust velocities at a set of points, m/s.

    Attributes
    ----------
    w_mps : ndarray, shape (p,)
        Vertical (normal, positive up) gust velocity.
    u_mps : ndarray, shape (p,)
        Streamwise (positive downstream) gust velocity.
    """

    w_mps: NDArray[np.float64]
    u_mps: NDArray[np.float64]


class FrozenGustField:
    """Seeded frozen gust field on a grid of spacing d, advancing one sample per aerodynamic step.

    Grid and frames: at aerodynamic step ``n`` (``n = 0`` at construction), field sample ``s`` of line
    ``k`` sits at the plate-frame position ``x = x_origin_m + (n - s) d``, ``y = y_origin_m + k d`` (with
    ``spanwise="correlated"`` there is one line and y is ignored): the field moves downstream by ``d`` per
    step. The samples depend on the seed and on (L, spectrum, spanwise, d, grid) only, never on the speed.

    Parameters
    ----------
    cfg : TurbulenceConfig
        Intensity, integral scale, spectrum, spanwise treatment, which components are on.
    seed : int
        Seed (non-negative). The vertical and streamwise streams are spawned from it independently.
    spacing_m : float
        Grid spacing d, m (the lattice panel, a / 15 = 25.4 mm by default).
    x_origin_m : float
        A grid point in x at step 0, m: 0.75 d puts the grid on the square cells' collocation points.
    x_min_m, x_max_m : float
        Streamwise extent of the points that will be sampled, m (the plate: 0 .. a).
    y_origin_m : float
        A spanwise grid line, m: 0.5 d puts the lines on the strips' mid-lines (the collocation points).
    y_min_m, y_max_m : float
        Spanwise extent of the points that will be sampled, m (the plate: 0 .. b).
    page_samples : int
        Samples generated per FFT page (internal; results do not depend on how ``advance``/``sample``
        are called, only on this fixed value and the seed).
    """

    def __init__(
        self,
        cfg: TurbulenceConfig,
        seed: int,
        spacing_m: float,
        x_origin_m: float = 0.0,
        x_min_m: float = 0.0,
        x_max_m: float = 0.381,
        y_origin_m: float = 0.0,
        y_min_m: float = 0.0,
        y_max_m: float = 0.381,
        page_samples: int = 4096,
    ) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"turbulence: seed must be a non-negative integer, got {seed!r}")
        if not (math.isfinite(spacing_m) and spacing_m > 0.0):
            raise ValueError(f"turbulence: spacing_m must be positive, got {spacing_m!r}")
        for lo, hi, what in ((x_min_m, x_max_m, "x"), (y_min_m, y_max_m, "y")):
            if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
                raise ValueError(f"turbulence: need finite {what}_min_m <= {what}_max_m, got {lo!r}, {hi!r}")
        self.cfg = cfg
        self.spacing_m = float(spacing_m)
        self.x_origin_m = float(x_origin_m)
        self.x_min_m = float(x_min_m)
        self.x_max_m = float(x_max_m)
        self.y_min_m = float(y_min_m)
        self.y_max_m = float(y_max_m)
        self.spanwise = getattr(cfg, "spanwise", "correlated")
        self._step = 0
        first = int(math.floor(-(x_max_m - x_origin_m) / spacing_m)) - 1
        if self.spanwise == "isotropic":
            k_lo = int(math.floor((y_min_m - y_origin_m) / spacing_m + 1e-9))
            k_hi = int(math.ceil((y_max_m - y_origin_m) / spacing_m - 1e-9))
            self._y0 = y_origin_m + k_lo * spacing_m  # y of line 0
            n_lines = k_hi - k_lo + 1
        else:
            self._y0 = 0.0
            n_lines = 1
        self._n_lines = n_lines
        rng_w, rng_u = (np.random.Generator(np.random.PCG64(s)) for s in np.random.SeedSequence(int(seed)).spawn(2))
        self._streams: dict[str, GustStream] = {}
        for component, rng, on in (("vertical", rng_w, cfg.vertical), ("streamwise", rng_u, cfg.streamwise)):
            if on and cfg.intensity > 0.0:
                kernel = cached_kernel(float(spacing_m), float(cfg.length_scale_m), cfg.spectrum, component, n_lines)
                self._streams[component] = GustStream(kernel, rng, first, int(page_samples))

    def prefetch_with(self, executor: Executor | None) -> None:
        """Compute each stream's next page on ``executor`` while the caller goes on (None: here, when needed).

        The field is the same bit for bit (:class:`~tunnel_sim.rig.gust_stream.GustStream`); the executor is
        the caller's (the node's), who shuts it down.
        """
        for stream in self._streams.values():
            stream.prefetch_with(executor)

    @property
    def step_index(self) -> int:
        """Number of aerodynamic steps advanced since construction."""
        return self._step

    @property
    def line_y_m(self) -> NDArray[np.float64]:
        """Spanwise positions of the generated lines, m (one, nominal 0, with ``spanwise="correlated"``)."""
        return self._y0 + self.spacing_m * np.arange(self._n_lines)

    def advance(self, n_steps: int = 1) -> None:
        """Convect the field downstream by ``n_steps`` grid spacings (one per aerodynamic step)."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"turbulence: n_steps must be a non-negative integer, got {n_steps!r}")
        self._step += int(n_steps)
        oldest = self._step + int(math.floor(-(self.x_max_m - self.x_origin_m) / self.spacing_m)) - 1
        for stream in self._streams.values():
            stream.discard_before(oldest)

    def probe(self, points_m: ArrayLike) -> "GustProbe":
        """Prepare a fixed set of points for repeated sampling (the lattice's collocation points).

        Parameters
        ----------
        points_m : array_like, shape (p, 2) or (p,)
            (x, y) in the plate frame, m; x alone (p,) only with ``spanwise="correlated"``.

        Returns
        -------
        GustProbe
            Pass it to :meth:`sample` or :meth:`normalised` instead of the points (same values, faster).
        """
        p = np.asarray(points_m, dtype=float)
        if p.ndim == 0:
            p = p[None]
        if p.ndim == 2 and p.shape[1] == 2:
            x, y = p[:, 0].copy(), p[:, 1].copy()
        elif p.ndim == 1:
            if self.spanwise == "isotropic":
                raise ValueError(
                    "turbulence: with spanwise='isotropic' give (x, y) points of shape (p, 2), "
                    "e.g. the lattice's collocation_m"
                )
            x, y = p.copy(), None
        else:
            raise ValueError(f"turbulence: points must have shape (p, 2) or (p,), got {p.shape}")
        if not (np.all(np.isfinite(x)) and (y is None or np.all(np.isfinite(y)))):
            raise ValueError("turbulence: points must be finite")
        tol = 1e-9 * self.spacing_m
        if x.size and (x.min() < self.x_min_m - tol or x.max() > self.x_max_m + tol):
            raise ValueError(
                f"turbulence: x must lie in [{self.x_min_m:g}, {self.x_max_m:g}] m, got [{x.min():g}, {x.max():g}] m"
            )
        if y is not None and y.size and (y.min() < self.y_min_m - tol or y.max() > self.y_max_m + tol):
            raise ValueError(
                f"turbulence: y must lie in [{self.y_min_m:g}, {self.y_max_m:g}] m, got [{y.min():g}, {y.max():g}] m"
            )
        s_base, s_frac = _split(-(x - self.x_origin_m) / self.spacing_m)
        if self._n_lines == 1 or y is None:
            k0 = np.zeros(x.size, dtype=np.int64)
            k1 = k0
            k_frac = np.zeros(x.size)
        else:
            k0, k_frac = _split((y - self._y0) / self.spacing_m)
            k0 = np.clip(k0, 0, self._n_lines - 1)
            k1 = np.minimum(k0 + 1, self._n_lines - 1)
        return GustProbe(self, s_base, s_frac, k0, k1, k_frac)

    def normalised(self, component: str, points_m: "ArrayLike | GustProbe") -> NDArray[np.float64]:
        """Unit-variance field of one component at plate-frame points, at the current step.

        Parameters
        ----------
        component : {"vertical", "streamwise"}
        points_m : array_like, shape (p, 2) or (p,), or GustProbe
            (x, y) in the plate frame, m; x alone (p,) only with ``spanwise="correlated"``.

        Returns
        -------
        ndarray, shape (p,)
            Normalised gust (zeros if the component is off or the intensity is 0).
        """
        if component not in GUST_COMPONENTS:
            raise ValueError(f"turbulence: component {component!r} is not one of {', '.join(GUST_COMPONENTS)}")
        probe = points_m if isinstance(points_m, GustProbe) else self.probe(points_m)
        if probe.field is not self:
            raise ValueError("turbulence: this probe was prepared for another field")
        return probe._normalised(component)

    def sample(self, points_m: "ArrayLike | GustProbe", speed_mps: float) -> GustSample:
        """Gust velocities at plate-frame points at the current step.

        Parameters
        ----------
        points_m : array_like, shape (p, 2) or (p,), or GustProbe
            (x, y) of the points (the lattice's ``collocation_m``), m; x alone only with
            ``spanwise="correlated"``. For the same points every step, pass ``field.probe(points)``.
        speed_mps : float
            Current tunnel speed U, m/s (>= 0): the physical amplitude is ``intensity * U``.

        Returns
        -------
        GustSample
            ``w_mps`` (vertical, up positive) and ``u_mps`` (streamwise), each shape (p,).
        """
        if not (math.isfinite(speed_mps) and speed_mps >= 0.0):
            raise ValueError(f"turbulence: speed_mps must be finite and >= 0, got {speed_mps!r}")
        scale = self.cfg.intensity * speed_mps
        points_m = points_m if isinstance(points_m, GustProbe) else self.probe(points_m)
        return GustSample(
            w_mps=scale * self.normalised("vertical", points_m),
            u_mps=scale * self.normalised("streamwise", points_m),
        )


def _split(u: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Integer base and fraction of grid coordinates, snapping to the grid within 1e-9."""
    r = np.rint(u)
    on = np.abs(u - r) < 1e-9
    base = np.where(on, r, np.floor(u)).astype(np.int64)
    return base, np.where(on, 0.0, u - base)


class GustProbe:
    """A fixed set of points prepared for sampling a :class:`FrozenGustField` (see ``field.probe``).

    Holds, per point, the field-index offset from the current step and the interpolation weights, so a
    step costs one gather and a few multiply-adds.
    """

    def __init__(self, field: FrozenGustField, s_base: NDArray[np.int64], s_frac: NDArray[np.float64],
                 k0: NDArray[np.int64], k1: NDArray[np.int64], k_frac: NDArray[np.float64]) -> None:
        self.field = field
        self._s_base = s_base
        self._s_frac = s_frac
        self._k0, self._k1, self._k_frac = k0, k1, k_frac
        self._x_interp = bool(np.any(s_frac))
        self._y_interp = bool(np.any(k_frac)) or bool(np.any(k1 != k0))
        self._lo = int(s_base.min()) if s_base.size else 0
        self._hi = int(s_base.max()) + 1 if s_base.size else 0
        # Only the points off the grid need the interpolation: on the grid ``a + 0 * (b - a)`` is ``a``
        # exactly, so interpolating the off-grid columns alone gives the same bits, at a fraction of the cost.
        self._x_cols = np.flatnonzero(s_frac)
        self._y_cols = np.flatnonzero(k_frac)
        self._x_frac_cols = s_frac[self._x_cols]
        self._y_frac_cols = k_frac[self._y_cols]

    @property
    def n_points(self) -> int:
        """Number of points p."""
        return int(self._s_base.size)

    def normalised_block(self, component: str, n_steps: int, scale: float = 1.0) -> NDArray[np.float64]:
        """Unit-variance field at the probe's points for the next ``n_steps`` steps, without advancing.

        Row ``i`` is what :meth:`FrozenGustField.normalised` returns after ``i`` more calls of
        ``advance()`` (bit for bit). The normalised field does not depend on the speed, so the node can
        fetch a block once and scale it by ``intensity * U`` of its steps.

        Parameters
        ----------
        component : {"vertical", "streamwise"}
        n_steps : int
            Number of steps (rows), >= 0.
        scale : float
            Every value is multiplied by it in the same pass (the node's ``intensity * U``, m/s, gives the
            gust in m/s): the same bits as ``scale * normalised_block(component, n_steps)``.

        Returns
        -------
        ndarray, shape (n_steps, p)
        """
        if component not in GUST_COMPONENTS:
            raise ValueError(f"turbulence: component {component!r} is not one of {', '.join(GUST_COMPONENTS)}")
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
            raise ValueError(f"turbulence: n_steps must be a non-negative integer, got {n_steps!r}")
        stream = self.field._streams.get(component)
        if stream is None or self._s_base.size == 0 or n_steps == 0:
            return float(scale) * np.zeros((int(n_steps), self._s_base.size))
        step = self.field._step
        values, start = stream.window(step + self._lo, step + int(n_steps) - 1 + self._hi)
        width = values.shape[1]
        c0 = self._s_base + (step - start)
        out = np.empty((int(n_steps), self._s_base.size))
        # the same operations per element as _normalised's array expressions (compiled without fast-math,
        # so bit for bit the same values), without the (n_steps, p) index and temporary arrays
        _gather_rows(values.reshape(-1), self._k0 * width + c0, self._k1 * width + c0, self._s_frac, self._k_frac,
                     self._x_cols, self._y_cols, float(scale), out)
        return out

    def _normalised(self, component: str, ahead: NDArray[np.int64] | int = 0) -> NDArray[np.float64]:
        f = self.field
        stream = f._streams.get(component)
        shape = np.broadcast_shapes(np.shape(ahead), self._s_base.shape)
        if stream is None or self._s_base.size == 0 or 0 in shape:
            return np.zeros(shape)
        step = f._step
        ahead_max = int(np.max(ahead))
        values, start = stream.window(step + self._lo, step + ahead_max + self._hi)
        width = values.shape[1]
        flat = values.reshape(-1)  # C-contiguous (see GustStream): a view
        c0 = (self._s_base + (step - start)) + ahead  # (..., p) column of each point
        i0 = self._k0 * width + c0
        a = flat[i0]
        xc, yc = self._x_cols, self._y_cols
        if xc.size:
            ax = a[..., xc]
            a[..., xc] = ax + self._x_frac_cols * (flat[i0[..., xc] + 1] - ax)
        if yc.size:
            i1 = self._k1[yc] * width + c0[..., yc]
            b = flat[i1]
            xs = self._s_frac[yc]
            b = b + xs * (flat[i1 + 1] - b)
            ay = a[..., yc]
            a[..., yc] = ay + self._y_frac_cols * (b - ay)
        return a


@numba.njit(cache=True)
def _gather_rows(flat: NDArray[np.float64], i0: NDArray[np.int64], i1: NDArray[np.int64], s_frac: NDArray[np.float64],
                 k_frac: NDArray[np.float64], x_cols: NDArray[np.int64], y_cols: NDArray[np.int64],
                 scale: float, out: NDArray[np.float64]) -> None:
    """Rows r of a probe's block: ``flat[i0 + r]``, interpolated in x on ``x_cols`` and in y on ``y_cols``,
    times ``scale``."""
    for r in range(out.shape[0]):
        for j in range(i0.shape[0]):
            out[r, j] = flat[i0[j] + r]
        for c in x_cols:
            a = out[r, c]
            out[r, c] = a + s_frac[c] * (flat[i0[c] + r + 1] - a)
        for c in y_cols:
            b = flat[i1[c] + r]
            b = b + s_frac[c] * (flat[i1[c] + r + 1] - b)
            a = out[r, c]
            out[r, c] = a + k_frac[c] * (b - a)
        if scale != 1.0:
            for j in range(i0.shape[0]):
                out[r, j] = scale * out[r, j]
