"""Calibrations of the rig's two sensors, with uncertainties, and the :class:`Calibration` they make.

Accelerometer (piston run)
--------------------------
The piston moves the sensor sinusoidally with a displacement amplitude ``Z`` and frequency ``f`` set
beforehand, so the velocity amplitude is ``2 pi f Z``. A four-parameter sine fit (amplitude, phase, offset and
frequency, by nonlinear least squares started at the interpolated FFT peak) gives the output amplitude ``A``
(V) and the record's frequency with their standard errors. The sensitivity is

    S = A / (2 pi f Z |H_ac(f)|),   |H_ac(f)| = (f / f_c) / sqrt(1 + (f / f_c)^2),

where ``H_ac`` is the sensor's nominal first-order AC coupling (``f_c = 0`` skips the correction, which is
below 0.05 % for f >= 10 Hz at f_c = 0.3 Hz). The relative standard uncertainty combines, in quadrature: the
fit's standard error of ``A`` (noise), the frequency term ``max(sigma_f_fit, |f_fit - f|) / f`` (the piston
frequency the velocity amplitude is computed from is known only as well as the record confirms it; the
record must confirm it within one resolution bin 1 / T), and the set amplitude's own uncertainty.

Strain gauge (static-load run)
------------------------------
A known static load puts the tip at a known deflection ``d``. The factor is ``k = d / (V_loaded - V_0)``
(m/V) with ``V_0`` the unloaded reading. Each mean's standard error is taken from the scatter of block means
(10 blocks), which accounts for correlated noise; the relative
uncertainties of ``Delta V`` and ``d`` add in quadrature. The bridge's random-walk drift moves each mean by
about ``D sqrt(T / 3)``; ``D`` is estimated from the block means (:func:`mean_and_standard_error`) and that
term is included. The factor holds for the calibration load's deflected
shape; under aerodynamic load it is an order-of-magnitude estimate (paper, Section 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from analysis.inputs.recording import AnalysisInputError
from analysis.processing.spectra import dominant_peak

__all__ = [
    "SensitivityEstimate",
    "StrainFactorEstimate",
    "Calibration",
    "SineFit",
    "fit_sine",
    "accelerometer_sensitivity",
    "strain_tip_factor",
    "mean_and_standard_error",
]

_STRAIN_FACTOR_CAVEAT = (
    "The strain-to-tip-deflection factor holds for the static calibration load's deflected shape; under the "
    "aerodynamic load the shape differs, so static tip deflections from it are order-of-magnitude estimates."
)


@dataclass(frozen=True)
class SineFit:
    """Least-squares fit ``y = A sin(2 pi f t + phi) + c``.

    Attributes
    ----------
    amplitude, amplitude_std : float
        ``A`` (>= 0) and its standard error, record units.
    frequency_hz, frequency_std_hz : float
        ``f`` and its standard error, Hz.
    phase_rad, offset : float
        ``phi`` (rad) and ``c`` (record units).
    residual_rms : float
        RMS of the residual (noise), record units.
    """

    amplitude: float
    amplitude_std: float
    frequency_hz: float
    frequency_std_hz: float
    phase_rad: float
    offset: float
    residual_rms: float


def fit_sine(y: np.ndarray, sample_rate_hz: float, frequency_guess_hz: float, search_halfwidth_hz: float) -> SineFit:
    """Four-parameter sine fit, started at the interpolated FFT peak near ``frequency_guess_hz``.

    Parameters
    ----------
    y : ndarray, shape (n,)
        Uniformly sampled record.
    sample_rate_hz : float
        Sample rate, Hz.
    frequency_guess_hz : float
        Expected frequency, Hz.
    search_halfwidth_hz : float
        The FFT peak is searched within ``frequency_guess_hz +/- search_halfwidth_hz``.

    Returns
    -------
    SineFit
        Standard errors from the Gauss-Newton covariance ``sigma^2 (J^T J)^-1`` at the optimum (white-noise
        assumption).
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    peak = dominant_peak(
        y, sample_rate_hz, max(0.0, frequency_guess_hz - search_halfwidth_hz),
        min(0.5 * sample_rate_hz, frequency_guess_hz + search_halfwidth_hz),
    )
    t = (np.arange(n) - 0.5 * (n - 1)) / sample_rate_hz  # centred: decorrelates phase and frequency
    w0 = 2.0 * np.pi * peak.frequency_hz
    basis = np.column_stack([np.sin(w0 * t), np.cos(w0 * t), np.ones(n)])
    (a, b, c), *_ = np.linalg.lstsq(basis, y, rcond=None)

    def resid(p: np.ndarray) -> np.ndarray:
        return p[0] * np.sin(p[3] * t) + p[1] * np.cos(p[3] * t) + p[2] - y

    def jac(p: np.ndarray) -> np.ndarray:
        s, co = np.sin(p[3] * t), np.cos(p[3] * t)
        return np.column_stack([s, co, np.ones(n), t * (p[0] * co - p[1] * s)])

    sol = optimize.least_squares(resid, np.array([a, b, c, w0]), jac=jac, method="lm", xtol=1e-12, ftol=1e-12)
    a, b, c, w = sol.x
    r = sol.fun
    dof = max(1, n - 4)
    sigma2 = float(r @ r) / dof
    J = sol.jac
    try:
        cov = sigma2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError as exc:  # pragma: no cover - degenerate record
        raise AnalysisInputError(f"sine fit is singular: {exc}") from None
    amp = math.hypot(a, b)
    if amp == 0.0:
        raise AnalysisInputError("sine fit found no oscillation in the record")
    ga = np.array([a / amp, b / amp])
    amp_std = math.sqrt(max(0.0, float(ga @ cov[:2, :2] @ ga)))
    return SineFit(
        amplitude=amp,
        amplitude_std=amp_std,
        frequency_hz=float(w / (2.0 * np.pi)),
        frequency_std_hz=float(math.sqrt(max(0.0, cov[3, 3])) / (2.0 * np.pi)),
        phase_rad=float(math.atan2(b, a)),
        offset=float(c),
        residual_rms=float(math.sqrt(sigma2)),
    )


@dataclass(frozen=True)
class SensitivityEstimate:
    """Accelerometer sensitivity from a piston record.

    Attributes
    ----------
    sensitivity_v_per_mps, uncertainty_v_per_mps : float
        Sensitivity ``S`` and its standard uncertainty, V/(m/s).
    velocity_amplitude_mps : float
        Piston velocity amplitude ``2 pi f Z``, m/s.
    output_amplitude_v : float
        Fitted output amplitude, V.
    measured_frequency_hz : float
        Fitted frequency of the record, Hz.
    frequency_resolution_hz : float
        1 / T of the record, Hz.
    noise_rms_v : float
        RMS of the fit residual, V.
    """

    sensitivity_v_per_mps: float
    uncertainty_v_per_mps: float
    velocity_amplitude_mps: float
    output_amplitude_v: float
    measured_frequency_hz: float
    frequency_resolution_hz: float
    noise_rms_v: float


def accelerometer_sensitivity(
    volts: np.ndarray,
    sample_rate_hz: float,
    displacement_amplitude_m: float,
    frequency_hz: float,
    ac_coupling_hz: float = 0.0,
    displacement_amplitude_uncertainty_m: float = 0.0,
) -> SensitivityEstimate:
    """Sensitivity of the velocity-mode accelerometer from a piston record (see module docstring).

    Parameters
    ----------
    volts : ndarray, shape (n,)
        Accelerometer output during the settled piston motion, V.
    sample_rate_hz : float
        Sample rate, Hz.
    displacement_amplitude_m : float
        Piston displacement amplitude ``Z`` set beforehand, m.
    frequency_hz : float
        Piston frequency ``f``, Hz.
    ac_coupling_hz : float
        Nominal AC-coupling corner ``f_c`` of the sensor, Hz (0: no correction).
    displacement_amplitude_uncertainty_m : float
        Standard uncertainty of ``Z``, m.

    Returns
    -------
    SensitivityEstimate

    Raises
    ------
    AnalysisInputError
        If the record does not show the piston's frequency within one resolution bin, or is too short
        (fewer than 10 cycles).
    """
    if not (displacement_amplitude_m > 0.0 and np.isfinite(displacement_amplitude_m)):
        raise AnalysisInputError(f"piston displacement amplitude must be positive, got {displacement_amplitude_m!r}")
    if not (0.0 < frequency_hz < 0.5 * sample_rate_hz):
        raise AnalysisInputError(f"piston frequency must be in (0, fs/2), got {frequency_hz!r} Hz")
    if ac_coupling_hz < 0.0:
        raise AnalysisInputError(f"AC-coupling corner must be >= 0, got {ac_coupling_hz!r}")
    volts = np.asarray(volts, dtype=float)
    duration_s = volts.size / sample_rate_hz
    if duration_s * frequency_hz < 10.0:
        raise AnalysisInputError(
            f"piston record of {duration_s:.3g} s holds fewer than 10 cycles at {frequency_hz} Hz"
        )
    resolution_hz = 1.0 / duration_s
    fit = fit_sine(volts, sample_rate_hz, frequency_hz, max(0.2 * frequency_hz, 3.0 * resolution_hz))
    mismatch = abs(fit.frequency_hz - frequency_hz)
    if mismatch > resolution_hz:
        raise AnalysisInputError(
            f"piston record oscillates at {fit.frequency_hz:.4f} Hz, not at the set {frequency_hz} Hz "
            f"(resolution {resolution_hz:.3g} Hz): wrong record or wrong set value"
        )
    gain_ac = 1.0 if ac_coupling_hz == 0.0 else (frequency_hz / ac_coupling_hz) / math.hypot(1.0, frequency_hz / ac_coupling_hz)
    velocity_amp = 2.0 * math.pi * frequency_hz * displacement_amplitude_m
    sens = fit.amplitude / (velocity_amp * gain_ac)
    rel_f = max(fit.frequency_std_hz, mismatch) / frequency_hz
    rel = math.sqrt(
        (fit.amplitude_std / fit.amplitude) ** 2 + rel_f**2 + (displacement_amplitude_uncertainty_m / displacement_amplitude_m) ** 2
    )
    return SensitivityEstimate(
        sensitivity_v_per_mps=sens,
        uncertainty_v_per_mps=abs(sens) * rel,
        velocity_amplitude_mps=velocity_amp,
        output_amplitude_v=fit.amplitude,
        measured_frequency_hz=fit.frequency_hz,
        frequency_resolution_hz=resolution_hz,
        noise_rms_v=fit.residual_rms,
    )


def mean_and_standard_error(x: np.ndarray, n_blocks: int = 10, sample_rate_hz: float | None = None) -> tuple[float, float]:
    """Mean of a record and its standard uncertainty, including slow random-walk drift.

    The noise part is the scatter of ``n_blocks`` block means (nearly independent when a block is much longer
    than the noise's correlation time). A random-walk drift of diffusion ``D`` (V/sqrt(s)) makes block means
    correlated and moves the mean by about ``D sqrt(T / 3)`` over a record of length ``T``; ``D^2`` is
    estimated, conservatively (the white part inflates it), from the variance of successive block-mean
    differences, ``var(diff) = (2/3) D^2 T_block`` for a pure random walk, and the drift term added in
    quadrature.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Record.
    n_blocks : int
        Number of blocks.
    sample_rate_hz : float, optional
        Sample rate, Hz (times are in samples when absent; the result does not depend on it).

    Returns
    -------
    mean, standard_uncertainty : float
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 2 * n_blocks:
        raise AnalysisInputError(f"need a 1-D record of at least {2 * n_blocks} samples, got shape {x.shape}")
    fs = 1.0 if sample_rate_hz is None else float(sample_rate_hz)
    block = x.size // n_blocks
    usable = block * n_blocks
    means = x[:usable].reshape(n_blocks, -1).mean(axis=1)
    se_noise = float(means.std(ddof=1) / math.sqrt(n_blocks))
    t_block = block / fs
    d2 = float(np.var(np.diff(means), ddof=1)) / (2.0 / 3.0 * t_block)
    drift = math.sqrt(d2 * (x.size / fs) / 3.0)
    return float(x.mean()), math.hypot(se_noise, drift)


@dataclass(frozen=True)
class StrainFactorEstimate:
    """Strain-to-tip-deflection factor from a static-load record.

    Attributes
    ----------
    factor_m_per_v, uncertainty_m_per_v : float
        ``k = d / (V_loaded - V_0)`` and its standard uncertainty, m/V.
    baseline_v, loaded_v : float
        Mean unloaded and loaded readings, V.
    delta_v, delta_v_uncertainty : float
        ``V_loaded - V_0`` and its standard uncertainty, V.
    """

    factor_m_per_v: float
    uncertainty_m_per_v: float
    baseline_v: float
    loaded_v: float
    delta_v: float
    delta_v_uncertainty: float


def strain_tip_factor(
    loaded_volts: np.ndarray,
    baseline_volts: np.ndarray,
    tip_deflection_m: float,
    tip_deflection_uncertainty_m: float = 0.0,
) -> StrainFactorEstimate:
    """Strain-to-tip-deflection factor from a static-load record (see module docstring).

    Parameters
    ----------
    loaded_volts : ndarray, shape (n,)
        Bridge output with the static load on (settled), V.
    baseline_volts : ndarray, shape (m,)
        Bridge output unloaded, V.
    tip_deflection_m : float
        Known tip deflection under the load, m (non-zero, signed: up positive).
    tip_deflection_uncertainty_m : float
        Its standard uncertainty, m.

    Returns
    -------
    StrainFactorEstimate

    Raises
    ------
    AnalysisInputError
        If the loaded and unloaded readings differ by less than 5 standard errors (no usable signal).
    """
    if not (np.isfinite(tip_deflection_m) and tip_deflection_m != 0.0):
        raise AnalysisInputError(f"static-load tip deflection must be finite and non-zero, got {tip_deflection_m!r}")
    v1, s1 = mean_and_standard_error(loaded_volts)
    v0, s0 = mean_and_standard_error(baseline_volts)
    dv = v1 - v0
    sdv = math.hypot(s1, s0)
    if abs(dv) < 5.0 * sdv:
        raise AnalysisInputError(
            f"loaded and unloaded strain readings differ by {dv:.3g} V, within 5 standard errors ({sdv:.3g} V): "
            "no usable strain signal"
        )
    k = tip_deflection_m / dv
    rel = math.hypot(sdv / dv, tip_deflection_uncertainty_m / tip_deflection_m)
    return StrainFactorEstimate(k, abs(k) * rel, v0, v1, dv, sdv)


@dataclass(frozen=True)
class Calibration:
    """The calibration the LCO and flutter analyses take (saved by :mod:`analysis.calibration.io`).

    Attributes
    ----------
    accelerometer_sensitivity_v_per_mps, accelerometer_sensitivity_uncertainty_v_per_mps : float
        Sensitivity and its standard uncertainty, V/(m/s).
    accelerometer_ac_coupling_hz : float
        Nominal AC-coupling corner used in the calibration and undone by the integration, Hz (0: none).
    strain_factor_m_per_v, strain_factor_uncertainty_m_per_v : float
        Strain-to-tip-deflection factor and its standard uncertainty, m/V.
    strain_baseline_v : float
        Unloaded strain reading at calibration time, V (a fallback: a run's own wind-off readings are preferred,
        the bridge drifts).
    thickness_m : float or None
        Plate thickness h, m, if known at calibration time.
    source : str
        The recording it came from.
    notes : str
        Caveats (the strain factor's).
    """

    accelerometer_sensitivity_v_per_mps: float
    accelerometer_sensitivity_uncertainty_v_per_mps: float
    accelerometer_ac_coupling_hz: float
    strain_factor_m_per_v: float
    strain_factor_uncertainty_m_per_v: float
    strain_baseline_v: float
    thickness_m: float | None = None
    source: str = ""
    notes: str = _STRAIN_FACTOR_CAVEAT

    def __post_init__(self) -> None:
        for name in (
            "accelerometer_sensitivity_v_per_mps",
            "accelerometer_sensitivity_uncertainty_v_per_mps",
            "accelerometer_ac_coupling_hz",
            "strain_factor_m_per_v",
            "strain_factor_uncertainty_m_per_v",
            "strain_baseline_v",
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise AnalysisInputError(f"calibration.{name}: expected a finite number, got {value!r}")
        if self.accelerometer_sensitivity_v_per_mps == 0.0:
            raise AnalysisInputError("calibration.accelerometer_sensitivity_v_per_mps: must be non-zero")
        if self.strain_factor_m_per_v == 0.0:
            raise AnalysisInputError("calibration.strain_factor_m_per_v: must be non-zero")
        if self.accelerometer_ac_coupling_hz < 0.0:
            raise AnalysisInputError("calibration.accelerometer_ac_coupling_hz: must be >= 0")
        if self.thickness_m is not None and not (isinstance(self.thickness_m, (int, float)) and 0.0 < self.thickness_m < 0.1):
            raise AnalysisInputError(f"calibration.thickness_m: expected a thickness in (0, 0.1) m, got {self.thickness_m!r}")

    @classmethod
    def from_estimates(
        cls,
        sensitivity: SensitivityEstimate,
        strain: StrainFactorEstimate,
        ac_coupling_hz: float,
        thickness_m: float | None = None,
        source: str = "",
    ) -> "Calibration":
        """Assemble a calibration from the two estimates."""
        return cls(
            accelerometer_sensitivity_v_per_mps=sensitivity.sensitivity_v_per_mps,
            accelerometer_sensitivity_uncertainty_v_per_mps=sensitivity.uncertainty_v_per_mps,
            accelerometer_ac_coupling_hz=float(ac_coupling_hz),
            strain_factor_m_per_v=strain.factor_m_per_v,
            strain_factor_uncertainty_m_per_v=strain.uncertainty_m_per_v,
            strain_baseline_v=strain.baseline_v,
            thickness_m=thickness_m,
            source=source,
        )
