"""What a march's response is: the tip (or point) metrics of a record and the LCO result.

The metrics of :func:`tip_response_metrics` (half peak-to-peak amplitude in plate thicknesses, mean,
frequency, harmonic content, whether it settled) and :class:`LcoResult` are shared by the default marcher
(:mod:`tunnel_sim.aeroelastic.solvers.lco`) and the marchers of the aerodynamic options
(:mod:`tunnel_sim.aeroelastic.marchers.option_march`), so both answer in the same terms. Arrays in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tunnel_sim.arrays import Array

if TYPE_CHECKING:
    from tunnel_sim.aeroelastic.marchers.marching import MarchState

__all__ = ["LcoResult", "tip_response_metrics", "TipMetrics", "point_response", "disturb_first_mode",
           "lco_result_of_march"]


@dataclass(frozen=True)
class TipMetrics:
    """Oscillation metrics of a settled tip-deflection record.

    Attributes
    ----------
    amplitude_over_h : float
        Half peak-to-peak of the window, in thicknesses.
    mean_over_h : float
        Time average of the window, in thicknesses.
    frequency_hz : float
        Fundamental (largest spectral peak, interpolated), Hz.
    harmonics : dict int -> float
        Spectral amplitude at 2f and 3f over the amplitude at f.
    settled : bool
        Half peak-to-peak of the two halves of the window agree to ``settle_tolerance``.
    amplitude_drift : float
        Relative change of the half peak-to-peak between the two halves of the window.
    spectrum_hz : ndarray
        Frequencies of the one-sided amplitude spectrum of the window, Hz.
    spectrum_over_h : ndarray
        One-sided amplitude spectrum (Hann window, amplitude-corrected), thicknesses.
    """

    amplitude_over_h: float
    mean_over_h: float
    frequency_hz: float
    harmonics: dict[int, float]
    settled: bool
    amplitude_drift: float
    spectrum_hz: Array
    spectrum_over_h: Array


def _peak_interp(mag: Array, k: int) -> tuple[float, float]:
    """Parabolic interpolation of a spectral peak on log magnitude: (fractional bin, peak magnitude)."""
    if k <= 0 or k >= mag.size - 1:
        return float(k), float(mag[k])
    a, b, c = np.log(np.maximum(mag[k - 1 : k + 2], 1e-300))
    denom = a - 2 * b + c
    delta = 0.5 * (a - c) / denom if denom != 0 else 0.0
    delta = float(np.clip(delta, -0.5, 0.5))
    return k + delta, float(np.exp(b - 0.25 * (a - c) * delta))


def tip_response_metrics(
    t_s: Array, tip_over_h: Array, settle_tolerance: float = 0.02, pad_factor: int = 8
) -> TipMetrics:
    """Amplitude, mean, frequency and harmonics of a uniformly sampled tip record.

    Parameters
    ----------
    t_s : ndarray, shape (m,)
        Uniform sample times, s.
    tip_over_h : ndarray, shape (m,)
        Tip deflection in thicknesses.
    settle_tolerance : float
        Allowed relative change of the half peak-to-peak between the two halves.
    pad_factor : int
        Zero padding of the FFT (finer grid for the peak interpolation).
    """
    x = np.asarray(tip_over_h, dtype=float)
    if x.size < 16:
        raise ValueError(f"record too short for spectral metrics: {x.size} samples")
    dt = float(t_s[1] - t_s[0])
    half = x.size // 2
    a1 = 0.5 * (x[:half].max() - x[:half].min())
    a2 = 0.5 * (x[half:].max() - x[half:].min())
    amp = 0.5 * (x.max() - x.min())
    drift = abs(a2 - a1) / max(a2, 1e-12)
    mean = float(x.mean())
    win = np.hanning(x.size)
    nfft = int(2 ** np.ceil(np.log2(x.size * pad_factor)))
    spec = np.abs(np.fft.rfft((x - mean) * win, nfft)) * 2.0 / win.sum()
    freqs = np.fft.rfftfreq(nfft, dt)
    k = int(np.argmax(spec[1:]) + 1)
    kf, peak = _peak_interp(spec, k)
    f0 = kf * freqs[1]
    harmonics: dict[int, float] = {}
    for order in (2, 3):
        target = order * kf
        lo = int(max(1, np.floor(target - 0.25 * kf)))
        hi = int(min(spec.size - 1, np.ceil(target + 0.25 * kf)))
        if hi <= lo:
            harmonics[order] = float("nan")
            continue
        kk = lo + int(np.argmax(spec[lo:hi]))
        harmonics[order] = _peak_interp(spec, kk)[1] / max(peak, 1e-300)
    # spectrum on the unpadded resolution for plots
    spec_plot = np.abs(np.fft.rfft((x - mean) * win)) * 2.0 / win.sum()
    return TipMetrics(
        float(amp),
        mean,
        float(f0),
        harmonics,
        bool(drift <= settle_tolerance),
        float(drift),
        np.fft.rfftfreq(x.size, dt),
        spec_plot,
    )


@dataclass(frozen=True)
class LcoResult:
    """A time-marched response at fixed speed and angle.

    Attributes
    ----------
    speed_mps, alpha0_deg : float
    metrics : TipMetrics
        Metrics of the analysis window (the last ``window_s`` of the run).
    t_s : ndarray, shape (m,)
        Times of the whole run, s (every aerodynamic step).
    tip_over_h : ndarray, shape (m,)
        Tip deflection of the whole run, thicknesses.
    static_tip_over_h : float
        Tip deflection of the static equilibrium at this speed and angle (nan if none exists).
    final_state : MarchState
    dt_s : float
        Aerodynamic time step, s.
    newton_iterations_mean : float
    point_m : ndarray, shape (2,) or None
        The second point the response was also taken at (x, y), m (None: the tip only).
    point_over_h : ndarray, shape (m,) or None
        Deflection at ``point_m`` over the whole run, thicknesses.
    point_metrics : TipMetrics or None
        Metrics of ``point_over_h`` over the analysis window.
    static_point_over_h : float
        Deflection of the static equilibrium at ``point_m``, thicknesses (nan if none).
    q_mean_window : ndarray, shape (n,) or None
        Mean modal state over the analysis window, m sqrt(kg) (what a slow instrument, e.g. the strain
        gauge averaged over a dwell, sees: the response is linear in q).
    """

    speed_mps: float
    alpha0_deg: float
    metrics: TipMetrics
    t_s: Array
    tip_over_h: Array
    static_tip_over_h: float
    final_state: MarchState
    dt_s: float
    newton_iterations_mean: float
    extra: dict = field(default_factory=dict)
    point_m: Array | None = None
    point_over_h: Array | None = None
    point_metrics: TipMetrics | None = None
    static_point_over_h: float = float("nan")
    q_mean_window: Array | None = None

    @property
    def tip_over_point_amplitude_ratio(self) -> float:
        """Tip amplitude over the amplitude at ``point_m`` (half peak-to-peak ratio; nan without a point)."""
        if self.point_metrics is None or not self.point_metrics.amplitude_over_h > 0.0:
            return float("nan")
        return self.metrics.amplitude_over_h / self.point_metrics.amplitude_over_h


def point_response(t_s: Array, q_history: Array, static_q: Array | None, point_mode_values: Array | None,
                   point_m: Array | None, thickness_m: float, n_window: int) -> dict[str, Any]:
    """The :class:`LcoResult` fields of the response at a second point, from the march's modal history.

    Parameters
    ----------
    t_s : ndarray, shape (m,)
    q_history : ndarray, shape (m, n)
        Modal coordinates of the march.
    static_q : ndarray, shape (n,) or None
        The static equilibrium (None: none found).
    point_mode_values : ndarray, shape (n,) or None
        Mode shapes at the point (None: the tip only).
    point_m : ndarray, shape (2,) or None
    thickness_m : float
    n_window : int
        Samples of the analysis window (the last ``n_window``).

    Returns
    -------
    dict
        ``point_m``, ``point_over_h``, ``point_metrics``, ``static_point_over_h``, ``q_mean_window``.
    """
    out: dict[str, Any] = {"point_m": None if point_m is None else np.asarray(point_m, dtype=float),
                           "point_over_h": None, "point_metrics": None, "static_point_over_h": float("nan"),
                           "q_mean_window": q_history[-n_window:].mean(axis=0)}
    if point_mode_values is not None:
        phi = np.asarray(point_mode_values, dtype=float)
        hist = q_history @ phi / thickness_m
        out["point_over_h"] = hist
        out["point_metrics"] = tip_response_metrics(t_s[-n_window:], hist[-n_window:])
        if static_q is not None:
            out["static_point_over_h"] = float(phi @ static_q) / thickness_m
    return out


def disturb_first_mode(q: Array, tip_mode_values: Array, disturbance_over_h: float, thickness_m: float) -> None:
    """Add the march's initial disturbance in place: along the first mode, ``disturbance_over_h`` thicknesses
    at the tip (a mode with no tip motion is moved by that many metres per unit q instead)."""
    phi_tip_1 = tip_mode_values[0] if abs(tip_mode_values[0]) > 0 else 1.0
    q[0] += disturbance_over_h * thickness_m / phi_tip_1


def lco_result_of_march(speed_mps: float, alpha0_rad: float, t_s: Array, q_history: Array, final_state: "MarchState",
                        dt_s: float, newton_iterations: Array, tip_mode_values: Array, thickness_m: float,
                        static_q: Array | None, static_tip_over_h: float, window_s: float,
                        point_mode_values: Array | None = None, point_m: Array | None = None) -> LcoResult:
    """The :class:`LcoResult` of a march's history (every marcher's common ending).

    Parameters
    ----------
    speed_mps, alpha0_rad : float
    t_s : ndarray (n_steps,)
    q_history : ndarray (n_steps, n)
    final_state : MarchState
    dt_s : float
    newton_iterations : ndarray (n_steps,)
    tip_mode_values : ndarray (n,)
    thickness_m : float
    static_q : ndarray (n,) or None
        The static equilibrium (None if there is none).
    static_tip_over_h : float
    window_s : float
        Length of the final window analysed, s (at least 16 steps).
    point_mode_values, point_m : optional
        A second point's mode values and position (see :func:`point_response`).
    """
    tip = q_history @ tip_mode_values / thickness_m
    n_win = max(16, int(round(window_s / dt_s)))
    metrics = tip_response_metrics(t_s[-n_win:], tip[-n_win:])
    return LcoResult(float(speed_mps), float(np.degrees(alpha0_rad)), metrics, t_s, tip, static_tip_over_h,
                     final_state, dt_s, float(np.mean(newton_iterations)),
                     **point_response(t_s, q_history, static_q, point_mode_values, point_m, thickness_m, n_win))
