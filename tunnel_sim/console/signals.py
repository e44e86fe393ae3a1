"""The console's signals: volts to physical units, and the oscillation in the last window (or "no oscillation").

Pure functions (arrays in, numbers out). Physical units:

- strain gauge: without a calibration, the gauge strain from the published bridge set-up (gauge factor,
  excitation, gain in RunInfo's configuration: :func:`strain_microstrain`); with an ``analysis calibrate``
  file, the tip deflection, ``factor (V - baseline)`` (m);
- accelerometer: with a calibration file, the velocity ``V / S`` (m/s); without one it stays in volts (the rig
  does not publish its sensitivity: the piston calibration measures it), and the console says so.

:func:`oscillation` decides whether the window holds an oscillation at all before giving an amplitude: a
record counts as oscillating when one spectral line holds most of its power (a limit cycle is a sine; noise
spreads its power over every bin) AND the line's envelope is steady (a limit cycle keeps its amplitude; the
lightly damped random response of the plate to turbulence below flutter is narrow-band too, but its envelope
wanders, Rayleigh-distributed, with a coefficient of variation near 0.52). Otherwise it says "no oscillation"
instead of the amplitude of noise.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from tunnel_sim.rig.instruments import strain_from_quarter_bridge

__all__ = ["CalibrationFileError", "ConsoleCalibration", "Oscillation", "load_calibration_factors", "oscillation",
           "strain_microstrain"]

LINE_POWER_FRACTION = 0.8
"""A window oscillates when the +/- :data:`LINE_HALF_WIDTH_BINS` bins around its spectral peak hold at least this
fraction of its in-band AC power."""

LINE_HALF_WIDTH_BINS = 3
"""Half width of the spectral line, bins (a Hann-windowed sine spreads over +/- 2)."""

MAX_ENVELOPE_CV = 0.25
"""A window oscillates only if the coefficient of variation of the line's envelope (its band, +/- 20 % of its
frequency, as an analytic signal, over the middle 80 % of the window) is at most this (a sine: ~0; a narrow-band
random response: ~0.5)."""

MAX_CALIBRATION_BYTES = 1 << 20


class CalibrationFileError(ValueError):
    """A calibration file that cannot be used (the message names the file and what is wrong)."""


@dataclass(frozen=True)
class ConsoleCalibration:
    """The two factors the console uses from an ``analysis calibrate`` file (format ``vwt-calibration`` v1).

    Attributes
    ----------
    accelerometer_sensitivity_v_per_mps : float
        V/(m/s).
    strain_factor_m_per_v : float
        Tip deflection per strain volt, m/V.
    strain_baseline_v : float
        Unloaded strain reading, V.
    source : str
        The file.
    """

    accelerometer_sensitivity_v_per_mps: float
    strain_factor_m_per_v: float
    strain_baseline_v: float
    source: str


def load_calibration_factors(path: str | Path) -> ConsoleCalibration:
    """Read the factors of a calibration file (``{"format": "vwt-calibration", "version": 1, "calibration": {...}}``).

    Raises
    ------
    CalibrationFileError
        Unreadable, too large, not JSON, not that format or version, or a factor missing, non-finite or
        (sensitivity) not positive.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise CalibrationFileError(f"calibration {str(p)!r}: cannot read it ({exc.strerror})") from None
    if len(data) > MAX_CALIBRATION_BYTES:
        raise CalibrationFileError(f"calibration {str(p)!r}: {len(data)} bytes, more than a calibration file holds")
    try:
        obj: Any = json.loads(data.decode("utf-8"), parse_constant=lambda c: math.nan)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise CalibrationFileError(f"calibration {str(p)!r}: not JSON ({str(exc)[:80]})") from None
    if not isinstance(obj, dict) or obj.get("format") != "vwt-calibration":
        raise CalibrationFileError(f'calibration {str(p)!r}: not a calibration file (expected "format": "vwt-calibration")')
    if obj.get("version") != 1:
        raise CalibrationFileError(f"calibration {str(p)!r}: unsupported version {obj.get('version')!r} (expected 1)")
    body = obj.get("calibration")
    if not isinstance(body, dict):
        raise CalibrationFileError(f'calibration {str(p)!r}: "calibration" must be an object')
    values = {}
    for key in ("accelerometer_sensitivity_v_per_mps", "strain_factor_m_per_v", "strain_baseline_v"):
        v = body.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CalibrationFileError(f"calibration {str(p)!r}: {key} must be a finite number, got {str(v)[:40]!r}")
        values[key] = float(v)
    if values["accelerometer_sensitivity_v_per_mps"] <= 0.0:
        raise CalibrationFileError(f"calibration {str(p)!r}: accelerometer_sensitivity_v_per_mps must be positive")
    return ConsoleCalibration(**values, source=str(p))


def strain_microstrain(volts: ArrayLike, gauge_factor: float, excitation_v: float, gain: float) -> np.ndarray:
    """Gauge strain of the quarter bridge's amplified output, microstrain.

    Parameters
    ----------
    volts : array_like, shape (n,)
        Amplifier output, V.
    gauge_factor, excitation_v, gain : float
        The bridge: gauge factor, excitation (V), amplifier gain.
    """
    ratio = np.asarray(volts, dtype=float) / (gain * excitation_v)
    return 1e6 * strain_from_quarter_bridge(ratio, gauge_factor)


@dataclass(frozen=True)
class Oscillation:
    """What :func:`oscillation` found in a window.

    Attributes
    ----------
    present : bool
        One spectral line holds at least :data:`LINE_POWER_FRACTION` of the in-band AC power and its envelope
        varies by at most :data:`MAX_ENVELOPE_CV`.
    frequency_hz : float or None
        The line's frequency, Hz (None when not present).
    amplitude : float or None
        Its amplitude, in the signal's unit (sqrt(2) x the line's rms; None when not present).
    line_fraction : float
        The fraction of the power in the line (0 for a constant record).
    envelope_cv : float or None
        Coefficient of variation of the line's envelope (None when the line test already failed).
    """

    present: bool
    frequency_hz: float | None
    amplitude: float | None
    line_fraction: float
    envelope_cv: float | None = None

    def text(self, unit: str, scale: float = 1.0) -> str:
        """``"25.1 Hz, amplitude 3.20 mm"`` or ``"no oscillation"`` (``scale`` converts to ``unit``)."""
        if not self.present or self.amplitude is None or self.frequency_hz is None:
            return "no oscillation"
        return f"{self.frequency_hz:.1f} Hz, amplitude {self.amplitude * scale:.3g} {unit}"


def oscillation(x: ArrayLike, sample_rate_hz: float, fmin_hz: float = 3.0, fmax_hz: float = 200.0,
                min_cycles: float = 4.0) -> Oscillation:
    """Is there an oscillation in the window ``x``, and if so its frequency and amplitude.

    Parameters
    ----------
    x : array_like, shape (n,)
        The window, any unit.
    sample_rate_hz : float
        Hz.
    fmin_hz, fmax_hz : float
        Band of the line, Hz (clipped to Nyquist).
    min_cycles : float
        The window must hold at least this many cycles of the line.

    Returns
    -------
    Oscillation
        Present when the +/- :data:`LINE_HALF_WIDTH_BINS` bins around the peak of the Hann-windowed spectrum in
        the band hold at least :data:`LINE_POWER_FRACTION` of the band's power; the amplitude is then
        ``sqrt(2 sum |X_k|^2 / (n sum w^2))`` over those bins (the sine's amplitude, by Parseval).
    """
    v = np.asarray(x, dtype=float)
    n = v.size
    if n < 16 or not np.all(np.isfinite(v)):
        return Oscillation(False, None, None, 0.0)
    v = v - v.mean()
    w = np.hanning(n)
    spec = np.fft.rfft(v * w)
    power = np.abs(spec) ** 2
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_hz)
    band = (f >= fmin_hz) & (f <= min(fmax_hz, 0.5 * sample_rate_hz))
    total = float(power[band].sum())
    if not band.any() or total <= 0.0:
        return Oscillation(False, None, None, 0.0)
    idx = np.flatnonzero(band)
    k = int(idx[np.argmax(power[idx])])
    lo, hi = max(idx[0], k - LINE_HALF_WIDTH_BINS), min(idx[-1], k + LINE_HALF_WIDTH_BINS)
    line = float(power[lo:hi + 1].sum())
    fraction = line / total
    # the peak's frequency: power-weighted centre of the line (finer than a bin)
    f_line = float((power[lo:hi + 1] * f[lo:hi + 1]).sum() / line)
    enough_cycles = f_line * n / sample_rate_hz >= min_cycles
    if fraction < LINE_POWER_FRACTION or not enough_cycles:
        return Oscillation(False, None, None, fraction)
    cv = _envelope_cv(v, sample_rate_hz, f_line)
    if cv > MAX_ENVELOPE_CV:
        return Oscillation(False, None, None, fraction, cv)
    # Parseval on the one-sided spectrum: a sine of amplitude A has mean square A^2/2
    mean_square = 2.0 * line / (n * float((w * w).sum()))
    return Oscillation(True, f_line, math.sqrt(2.0 * mean_square), fraction, cv)


def _envelope_cv(v: np.ndarray, sample_rate_hz: float, f_line_hz: float) -> float:
    """Coefficient of variation of the envelope of ``v`` band-limited to ``f_line_hz`` +/- 20 %."""
    n = v.size
    spec = np.fft.fft(v)
    f = np.fft.fftfreq(n, 1.0 / sample_rate_hz)
    keep = (f >= 0.8 * f_line_hz) & (f <= 1.2 * f_line_hz)  # positive frequencies only: the analytic signal
    env = np.abs(np.fft.ifft(np.where(keep, 2.0 * spec, 0.0)))
    mid = env[n // 10: n - n // 10]
    mean = float(mid.mean())
    return float(mid.std() / mean) if mean > 0.0 else math.inf
