"""The console's signals: volts to physical units, and the oscillation in the last window (or "no oscillation").

Pure functions (arrays in, numbers out). Physical units:

- strain gauge: without a calibration, the gauge strain from the published bridge set-up (gauge factor,
  excitation, gain in RunInfo's configuration: :func:`strain_microstrain`); with an ``analysis calibrate``
  file, the tip deflection, ``factor (V - baseline)`` (m);
- accelerometer: with a calibration file, the velocity ``V / S`` (m/s); without one it stays in volts (the rig
  does not publish its sensitivity: the piston calibration measures it), and the console says so.

:func:`oscillation` decides what the window holds before giving a number, in three classes:

- ``none`` ("no oscillation"): no spectral line in the band holds half of the AC power (silence, noise, the broad
  random response of a well damped plate) or the line has too few cycles in the window; no amplitude is
  given, since it would be the amplitude of noise;
- ``limit_cycle``: a line, and its envelope steady (coefficient of variation at most
  :data:`_MAX_ENVELOPE_CV`, the analysis's LCO criterion, ``analysis.processing.lco``: halfway between a
  sinusoid's ~0 and the 0.52 of a Rayleigh-distributed envelope): its frequency and amplitude;
- ``unsteady``: a line whose envelope wanders (the lightly damped random response to turbulence near flutter,
  or a limit cycle still growing): its frequency and rms, never called an amplitude.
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

_LINE_POWER_FRACTION = 0.5
"""A window holds a line when the +/- :data:`_LINE_HALF_WIDTH_BINS` bins around its spectral peak in the band hold at
least this fraction of its AC power (white noise: ~0.04 over 4 s; a sine: ~1)."""

_LINE_HALF_WIDTH_BINS = 3
"""Half width of the spectral line, bins (a Hann-windowed sine spreads over +/- 2)."""

_MAX_ENVELOPE_CV = 0.25
"""A line is a limit cycle when the coefficient of variation of its envelope (its band, +/- 20 % of its
frequency, as an analytic signal, over the middle 80 % of the window) is at most this (a sine: ~0; a narrow-band
random response: ~0.5); the analysis's default ``max_envelope_cv``."""

_MAX_CALIBRATION_BYTES = 1 << 20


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
    if len(data) > _MAX_CALIBRATION_BYTES:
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
    kind : str
        ``none``, ``limit_cycle`` or ``unsteady`` (module docstring).
    frequency_hz : float or None
        The line's frequency, Hz (None for ``none``).
    amplitude : float or None
        The limit cycle's amplitude, in the signal's unit (sqrt(2) x the line's rms; only for ``limit_cycle``).
    rms : float or None
        The line's rms, in the signal's unit (None for ``none``).
    line_fraction : float
        The fraction of the band's power in the line (0 for a constant record).
    envelope_cv : float or None
        Coefficient of variation of the line's envelope (None for ``none``).
    """

    kind: str
    frequency_hz: float | None
    amplitude: float | None
    rms: float | None
    line_fraction: float
    envelope_cv: float | None = None

    @property
    def present(self) -> bool:
        """A line is there (a limit cycle or an unsteady oscillation)."""
        return self.kind != "none"

    def text(self, unit: str, scale: float = 1.0) -> str:
        """``"limit cycle 23.9 Hz, amplitude 3.2 mm"``, ``"unsteady 23.1 Hz, rms 0.8 mm (envelope varies 41 %)"`` or
        ``"no oscillation"`` (``scale`` converts to ``unit``)."""
        if self.kind == "limit_cycle" and self.amplitude is not None and self.frequency_hz is not None:
            return f"limit cycle {self.frequency_hz:.1f} Hz, amplitude {self.amplitude * scale:.3g} {unit}"
        if self.kind == "unsteady" and self.rms is not None and self.frequency_hz is not None:
            cv = self.envelope_cv if self.envelope_cv is not None and math.isfinite(self.envelope_cv) else 0.0
            return (f"unsteady {self.frequency_hz:.1f} Hz, rms {self.rms * scale:.3g} {unit} "
                    f"(envelope varies {100 * cv:.0f} %: no steady amplitude)")
        return "no oscillation"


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
        A line when the +/- :data:`_LINE_HALF_WIDTH_BINS` bins around the peak of the Hann-windowed spectrum in
        the band hold at least :data:`_LINE_POWER_FRACTION` of the band's power; its rms is
        ``sqrt(2 sum |X_k|^2 / (n sum w^2))`` over those bins (Parseval), and a limit cycle's amplitude is
        sqrt(2) times that.
    """
    v = np.asarray(x, dtype=float)
    n = v.size
    if n < 16 or not np.all(np.isfinite(v)):
        return Oscillation("none", None, None, None, 0.0)
    v = v - v.mean()
    w = np.hanning(n)
    spec = np.fft.rfft(v * w)
    power = np.abs(spec) ** 2
    f = np.fft.rfftfreq(n, 1.0 / sample_rate_hz)
    band = (f >= fmin_hz) & (f <= min(fmax_hz, 0.5 * sample_rate_hz))
    total = float(power[1:].sum())  # the whole AC power: a line in the band must hold half of it
    if not band.any() or total <= 0.0:
        return Oscillation("none", None, None, None, 0.0)
    idx = np.flatnonzero(band)
    k = int(idx[np.argmax(power[idx])])
    lo, hi = max(idx[0], k - _LINE_HALF_WIDTH_BINS), min(idx[-1], k + _LINE_HALF_WIDTH_BINS)
    line = float(power[lo:hi + 1].sum())
    fraction = line / total
    # the peak's frequency: power-weighted centre of the line (finer than a bin)
    f_line = float((power[lo:hi + 1] * f[lo:hi + 1]).sum() / line)
    enough_cycles = f_line * n / sample_rate_hz >= min_cycles
    if fraction < _LINE_POWER_FRACTION or not enough_cycles:
        return Oscillation("none", None, None, None, fraction)
    cv = _envelope_cv(v, sample_rate_hz, f_line)
    # Parseval on the one-sided spectrum: a sine of amplitude A has mean square A^2/2
    rms = math.sqrt(2.0 * line / (n * float((w * w).sum())))
    if cv > _MAX_ENVELOPE_CV:
        return Oscillation("unsteady", f_line, None, rms, fraction, cv)
    return Oscillation("limit_cycle", f_line, math.sqrt(2.0) * rms, rms, fraction, cv)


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
