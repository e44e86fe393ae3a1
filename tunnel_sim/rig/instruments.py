"""Instruments of the rig: velocity-mode accelerometer, root strain gauge with quarter bridge, digitiser.

All three take samples on the DAQ clock (fixed rate ``fs``) and carry their state across calls, so a record
read in blocks equals the record read at once. Noise and drift come from seeded generators.

Accelerometer (velocity mode)
    ``V = S * HP[v] + n``: ``v`` the plate's normal velocity at the sensor (m/s, up positive), ``S`` the
    true sensitivity (V/(m/s)), ``HP`` the AC coupling, a first-order high-pass ``s / (s + 2 pi f_c)``,
    and ``n`` white noise (V rms per sample). The high-pass is discretised exactly for an input that is
    linear between samples (first-order hold): ``HP[v] = v - x`` with the low-pass state
    ``x_{k+1} = a x_k + (1 - a) v_k + (v_{k+1} - v_k) (1 - (1 - a) / (w_c T))``, ``a = exp(-w_c T)``.
    The sensor starts at rest (zero state, zero previous input).

Strain gauge
    Kirchhoff plate, z up, top surface at z = +h/2: ``eps_ij = -z w_,ij``, so the top-surface strain
    along the gauge axis at angle theta from x is
    ``eps = -(h/2) (w_xx cos^2 + w_yy sin^2 + 2 w_xy sin cos)``.
    An upward tip deflection of the cantilevered plate bends it with ``w_yy > 0`` at the root: the top
    surface is in compression, ``eps < 0``. Quarter bridge (one active arm, three equal completion
    resistors): ``V_out / V_ex = GF eps / (4 + 2 GF eps)`` (exact, non-linear), amplified by ``G``; plus
    white noise and a random-walk drift with increments of standard deviation ``drift * sqrt(T)``.

Digitiser
    Clip to +/- range, quantise mid-tread to ``bits`` (LSB = 2 range / 2^bits, codes
    ``-2^(bits-1) .. 2^(bits-1) - 1``, zero is a code), and flag the samples whose code saturated.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tunnel_sim.config import AccelerometerConfig, DaqConfig, StrainGaugeConfig
from tunnel_sim.rig.instrument_loops import first_order_filter, quantise, random_walk

__all__ = [
    "highpass_response",
    "HighPassFOH",
    "Accelerometer",
    "added_mass_matrix",
    "surface_strain_top",
    "gauge_strain_from_modal",
    "quarter_bridge_ratio",
    "strain_from_quarter_bridge",
    "StrainGauge",
    "DigitisedBlock",
    "lsb_v",
    "digitise",
]


def _rng(seed: int) -> np.random.Generator:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"instruments: seed must be a non-negative integer, got {seed!r}")
    return np.random.Generator(np.random.PCG64(int(seed)))


def _check_rate(sample_rate_hz: float) -> float:
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise ValueError(f"instruments: sample_rate_hz must be positive, got {sample_rate_hz!r}")
    return float(sample_rate_hz)


def _as_samples(name: str, values: ArrayLike) -> NDArray[np.float64]:
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"instruments: {name} must be a 1-D array of samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"instruments: {name} must be finite")
    return x


def highpass_response(f_hz: ArrayLike, corner_hz: float) -> NDArray[np.complex128]:
    """Continuous first-order high-pass ``H(j w) = j w / (j w + w_c)`` (the AC coupling).

    Parameters
    ----------
    f_hz : array_like
        Frequency, Hz.
    corner_hz : float
        Corner f_c, Hz (0: no coupling, H = 1).

    Returns
    -------
    ndarray of complex
        Complex gain; |H| = 1/sqrt(2) and arg H = +45 deg at f = f_c.
    """
    jw = 2j * math.pi * np.asarray(f_hz, dtype=float)
    if corner_hz == 0.0:
        return np.ones_like(jw)
    return jw / (jw + 2.0 * math.pi * corner_hz)


class HighPassFOH:
    """First-order high-pass, exact for inputs linear between samples; state carried across calls.

    Parameters
    ----------
    corner_hz : float
        Corner f_c, Hz (>= 0; 0 passes the input through).
    sample_rate_hz : float
        Sample rate, Hz.
    """

    def __init__(self, corner_hz: float, sample_rate_hz: float) -> None:
        fs = _check_rate(sample_rate_hz)
        if not (math.isfinite(corner_hz) and corner_hz >= 0.0):
            raise ValueError(f"instruments: corner_hz must be >= 0, got {corner_hz!r}")
        self.corner_hz = float(corner_hz)
        self.sample_rate_hz = fs
        wt = 2.0 * math.pi * corner_hz / fs
        if wt == 0.0:
            self._b = np.array([1.0, 0.0])
            self._a = np.array([1.0, 0.0])
        else:
            a = math.exp(-wt)
            one_minus_a = -math.expm1(-wt)
            c = 1.0 - one_minus_a / wt  # weight of v_{k+1} in the low-pass update
            # Y = V - X, X = (c + (1 - a - c) z^-1) / (1 - a z^-1) V
            self._b = np.array([1.0 - c, -a - (one_minus_a - c)])
            self._a = np.array([1.0, -a])
        self._coefficients = (float(self._b[0]), float(self._b[1]), float(self._a[1]))  # b0, b1, a1 for the loop
        self.reset()

    def reset(self) -> None:
        """Back to rest: zero state, zero previous input."""
        self._z = 0.0

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """Filter the next samples.

        Parameters
        ----------
        x : array_like, shape (k,)
            Input samples (continuing the previous call).

        Returns
        -------
        ndarray, shape (k,)
            High-passed samples.
        """
        x = _as_samples("input", x)
        if x.size == 0:
            return np.empty(0)
        y = np.empty(x.size)  # lfilter(self._b, self._a, x, zi=[z]), as one compiled pass (the same bits)
        b0, b1, a1 = self._coefficients
        self._z = first_order_filter(b0, b1, a1, x, self._z, y)
        return y


class Accelerometer:
    """Velocity-mode accelerometer: sensitivity, AC coupling, noise floor.

    Parameters
    ----------
    cfg : AccelerometerConfig
        Sensitivity (V/(m/s)), high-pass corner (Hz), noise (V rms).
    sample_rate_hz : float
        DAQ sample rate, Hz.
    seed : int
        Seed of the noise stream.
    """

    def __init__(self, cfg: AccelerometerConfig, sample_rate_hz: float, seed: int) -> None:
        self.cfg = cfg
        self._hp = HighPassFOH(cfg.highpass_hz, sample_rate_hz)
        self._rng = _rng(seed)

    def read(self, velocity_mps: ArrayLike) -> NDArray[np.float64]:
        """Output voltage for the next DAQ samples of the normal velocity at the sensor.

        Parameters
        ----------
        velocity_mps : array_like, shape (k,)
            Plate normal velocity at the sensor, m/s (up positive), at consecutive DAQ sample times.

        Returns
        -------
        ndarray, shape (k,)
            Sensor output, V (before the digitiser).
        """
        v = _as_samples("velocity_mps", velocity_mps)
        out = self.cfg.sensitivity_v_per_mps * self._hp(v)
        if self.cfg.noise_v_rms > 0.0:
            out = out + self.cfg.noise_v_rms * self._rng.standard_normal(v.size)
        return out


def added_mass_matrix(mass_kg: float, phi_at_sensor: ArrayLike) -> NDArray[np.float64]:
    """Modal mass-matrix increment of a point mass on the plate: ``m phi phi^T``.

    Parameters
    ----------
    mass_kg : float
        Point mass, kg (>= 0).
    phi_at_sensor : array_like, shape (n,)
        Mass-normalised mode values at the mass's position, 1/sqrt(kg).

    Returns
    -------
    ndarray, shape (n, n)
        Dimensionless increment to the (identity) modal mass matrix. Rotary inertia is neglected.
    """
    if not (math.isfinite(mass_kg) and mass_kg >= 0.0):
        raise ValueError(f"instruments: mass_kg must be finite and >= 0, got {mass_kg!r}")
    phi = np.asarray(phi_at_sensor, dtype=float)
    if phi.ndim != 1:
        raise ValueError(f"instruments: phi_at_sensor must have shape (n,), got {phi.shape}")
    return mass_kg * np.outer(phi, phi)


def surface_strain_top(
    d2w_dx2: ArrayLike, d2w_dy2: ArrayLike, d2w_dxdy: ArrayLike, thickness_m: float, angle_rad: float
) -> NDArray[np.float64]:
    """Bending strain on the top surface (z = +h/2) along an axis at ``angle_rad`` from x.

    ``eps = -(h/2) (w_xx cos^2 + w_yy sin^2 + 2 w_xy sin cos)``; positive is tension.

    Parameters
    ----------
    d2w_dx2, d2w_dy2, d2w_dxdy : array_like, same shape
        Curvatures of w at the gauge, 1/m.
    thickness_m : float
        Plate thickness h, m.
    angle_rad : float
        Gauge axis from the x axis, rad.

    Returns
    -------
    ndarray
        Strain, dimensionless, shape of the inputs.
    """
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    kxx, kyy, kxy = (np.asarray(v, dtype=float) for v in (d2w_dx2, d2w_dy2, d2w_dxdy))
    return -0.5 * thickness_m * (kxx * c * c + kyy * s * s + 2.0 * kxy * s * c)


def gauge_strain_from_modal(
    q_modal: ArrayLike, gauge_curvatures: ArrayLike, thickness_m: float, angle_rad: float
) -> NDArray[np.float64]:
    """Top-surface gauge strain for modal states: curvatures ``k = C q``, then :func:`surface_strain_top`.

    Parameters
    ----------
    q_modal : array_like, shape (m, n) or (n,)
        Modal coordinates at the DAQ samples, m sqrt(kg).
    gauge_curvatures : array_like, shape (3, n)
        ``d2w_dx2, d2w_dy2, d2w_dxdy`` of the modes at the gauge (``StructuralModel.evaluate``),
        1/(m^2 sqrt(kg)).
    thickness_m : float
        Plate thickness h, m.
    angle_rad : float
        Gauge axis from x, rad.

    Returns
    -------
    ndarray, shape (m,) or ()
        Strain along the gauge axis.
    """
    c = np.asarray(gauge_curvatures, dtype=float)
    q = np.asarray(q_modal, dtype=float)
    if c.ndim != 2 or c.shape[0] != 3 or q.shape[-1] != c.shape[1]:
        raise ValueError(f"instruments: need gauge_curvatures (3, n) and q_modal (..., n); got {c.shape}, {q.shape}")
    k = q @ c.T  # (..., 3)
    return surface_strain_top(k[..., 0], k[..., 1], k[..., 2], thickness_m, angle_rad)


def quarter_bridge_ratio(strain: ArrayLike, gauge_factor: float) -> NDArray[np.float64]:
    """Quarter-bridge output over excitation, ``GF eps / (4 + 2 GF eps)`` (exact).

    Parameters
    ----------
    strain : array_like
        Gauge strain, dimensionless.
    gauge_factor : float
        GF.

    Returns
    -------
    ndarray
        V_out / V_ex; its linearisation is GF eps / 4, low by the relative amount GF eps / 2.
    """
    ge = gauge_factor * np.asarray(strain, dtype=float)
    return ge / (4.0 + 2.0 * ge)


def strain_from_quarter_bridge(ratio: ArrayLike, gauge_factor: float) -> NDArray[np.float64]:
    """Inverse of :func:`quarter_bridge_ratio`: ``eps = 4 r / (GF (1 - 2 r))``."""
    r = np.asarray(ratio, dtype=float)
    return 4.0 * r / (gauge_factor * (1.0 - 2.0 * r))


class StrainGauge:
    """Root strain gauge: quarter bridge, amplifier, noise and a slow random-walk drift.

    Parameters
    ----------
    cfg : StrainGaugeConfig
        Gauge factor, excitation (V), gain, noise (V rms), drift (V/sqrt(s)).
    sample_rate_hz : float
        DAQ sample rate, Hz.
    seed : int
        Seed of the noise and drift streams.
    """

    def __init__(self, cfg: StrainGaugeConfig, sample_rate_hz: float, seed: int) -> None:
        self.cfg = cfg
        self.sample_rate_hz = _check_rate(sample_rate_hz)
        noise_seed, drift_seed = np.random.SeedSequence(_rng(seed).integers(2**63)).spawn(2)
        self._rng_noise = np.random.Generator(np.random.PCG64(noise_seed))
        self._rng_drift = np.random.Generator(np.random.PCG64(drift_seed))
        self._drift_v = 0.0

    @property
    def drift_v(self) -> float:
        """Current drift of the output, V."""
        return self._drift_v

    def read(self, strain: ArrayLike) -> NDArray[np.float64]:
        """Amplifier output for the next DAQ samples of the gauge strain.

        Parameters
        ----------
        strain : array_like, shape (k,)
            Strain along the gauge axis (e.g. from :func:`surface_strain_top`), at consecutive DAQ times.

        Returns
        -------
        ndarray, shape (k,)
            Amplifier output, V (before the digitiser).
        """
        eps = _as_samples("strain", strain)
        c = self.cfg
        out = c.amplifier_gain * c.bridge_excitation_v * quarter_bridge_ratio(eps, c.gauge_factor)
        if c.drift_v_per_s > 0.0 and eps.size:
            steps = c.drift_v_per_s * math.sqrt(1.0 / self.sample_rate_hz) * self._rng_drift.standard_normal(eps.size)
            # Sequential accumulation from the carried value: bitwise the same for any block split.
            drift = np.empty(eps.size)
            self._drift_v = random_walk(self._drift_v, steps, drift)
            out = out + drift
        if c.noise_v_rms > 0.0:
            out = out + c.noise_v_rms * self._rng_noise.standard_normal(eps.size)
        return out


class DigitisedBlock(NamedTuple):
    """Output of the digitiser.

    Attributes
    ----------
    volts : ndarray, shape (k,)
        Quantised voltage, V (``codes * lsb``).
    codes : ndarray of int64, shape (k,)
        Converter codes, in ``[-2^(bits-1), 2^(bits-1) - 1]``.
    clipped : ndarray of bool, shape (k,)
        True where the input lay beyond the converter's full scale and the code saturated.
    """

    volts: NDArray[np.float64]
    codes: NDArray[np.int64]
    clipped: NDArray[np.bool_]


def lsb_v(cfg: DaqConfig) -> float:
    """Quantisation step of the digitiser, ``2 range / 2^bits``, V."""
    return 2.0 * cfg.range_v / float(2**cfg.bits)


def digitise(cfg: DaqConfig, volts: ArrayLike) -> DigitisedBlock:
    """Clip to +/- ``range_v`` and quantise mid-tread to ``bits``.

    Parameters
    ----------
    cfg : DaqConfig
        Range (V) and resolution (bits).
    volts : array_like, shape (k,)
        Analogue input, V.

    Returns
    -------
    DigitisedBlock
        Quantised volts, codes, clip flags. The quantisation error is within +/- LSB/2 wherever the
        sample is not clipped.

    Raises
    ------
    ValueError
        On non-finite input (a real converter never sees NaN: the node's protection stops first).
    """
    v = _as_samples("volts", volts)
    q = lsb_v(cfg)
    code_max = 2 ** (cfg.bits - 1) - 1
    code_min = -(2 ** (cfg.bits - 1))
    codes = np.empty(v.size, dtype=np.int64)
    quantised = np.empty(v.size)
    clipped = np.empty(v.size, dtype=np.bool_)
    # one compiled pass: rint(clip(v, -range, range) / lsb) saturated to the codes, times the lsb (same bits)
    quantise(v, float(cfg.range_v), q, code_min, code_max, codes, quantised, clipped)
    return DigitisedBlock(volts=quantised, codes=codes, clipped=clipped)
