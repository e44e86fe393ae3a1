"""Modal identification of one dwell: conditioning, SSI-cov over model orders, the stabilisation diagram, and
each mode's standard deviations from a block bootstrap of the output covariances.

Conditioning (:func:`condition_channels`): every channel's mean is removed, a zero-phase 4th-order Butterworth
high-pass (``highpass_hz``, 1 Hz: the first bending mode, 8-12 Hz at a damping of 0.2-0.4, spreads down to about
5 Hz; on four ROM recordings a 3 Hz corner found that mode at 30 of 44 dwells with a damping bias of -0.030, a
1 Hz corner at 35 with -0.023) removes drift, the record is decimated (zero-phase FIR) by the integer factor that
brings it nearest above ``target_rate_hz``, and each channel is scaled to unit standard deviation (so the
accelerometer's m/s and the strain gauge's metres weigh alike; the mode shapes are in these scaled units).

Uncertainty (the block bootstrap): the lag covariances are estimated per block of the record (``n_blocks``
contiguous blocks); a bootstrap replicate is the mean over blocks drawn with replacement, from which the Hankel
matrix, its SVD and the poles at each mode's order are recomputed; the replicate's pole is the one nearest the
nominal pole (frequency within ``match_tol``, MAC > 0.5). The standard deviation of frequency and damping over
the replicates is the mode's. This is the nonparametric counterpart of the first-order perturbation of Reynders,
Pintelon & De Roeck (MSSP 2008), which propagates the same block covariance of the Hankel matrix linearly;
``tests/test_prediction_identify.py`` measures its coverage on seeded synthetic records.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal as sp_signal

from analysis.inputs.recording import AnalysisInputError
from analysis.prediction.ssi import block_hankel, block_lag_covariances, hankel_basis, mac, poles_at_order
from analysis.prediction.stabilisation import (ModeCluster, StabilisationSettings, StablePole, cluster_modes,
                                               stabilisation_diagram)

__all__ = ["IdentifiedMode", "DwellIdentification", "IdentificationSettings", "condition_channels", "identify_dwell",
           "dynamic_pressure_pa"]


def dynamic_pressure_pa(air_density_kg_m3: float, speed_mps: float) -> float:
    """q = rho U^2 / 2, Pa."""
    return 0.5 * air_density_kg_m3 * speed_mps ** 2


@dataclass(frozen=True)
class IdentifiedMode:
    """One identified mode of a dwell.

    Attributes
    ----------
    frequency_hz, damping_ratio : float
        Undamped natural frequency |lambda| / 2 pi (Hz) and damping ratio -Re(lambda)/|lambda| (negative: growing).
    frequency_hz_sd, damping_ratio_sd : float
        Their standard deviations (block bootstrap), Hz and 1.
    shape : ndarray, complex, shape (c,)
        The mode shape at the channels (in the unit-variance scaled channels), unit norm.
    order : int
        Model order it was taken at.
    n_orders_stable : int
        Orders of the diagram it was stable at.
    """

    frequency_hz: float
    damping_ratio: float
    frequency_hz_sd: float
    damping_ratio_sd: float
    shape: np.ndarray
    order: int = 0
    n_orders_stable: int = 0

    @property
    def decay_rate_per_s(self) -> float:
        """beta = zeta omega_n = -Re(lambda), 1/s."""
        return self.damping_ratio * 2.0 * math.pi * self.frequency_hz

    @property
    def damped_frequency_rad_s(self) -> float:
        """omega_d = Im(lambda), rad/s."""
        w = 2.0 * math.pi * self.frequency_hz
        return w * math.sqrt(max(1.0 - self.damping_ratio ** 2, 0.0))

    def to_json(self) -> dict:
        """The ``"modes"`` entry of ``analysis predict-flutter --json``."""
        return {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio,
                "damping_ratio_sd": self.damping_ratio_sd, "frequency_hz_sd": self.frequency_hz_sd}


@dataclass(frozen=True)
class DwellIdentification:
    """What one dwell says about the modes (and the per-dwell statistics the prediction methods need).

    Attributes
    ----------
    speed_mps, alpha_deg, dynamic_pressure_pa, duration_s : float
    modes : tuple of IdentifiedMode
        Sorted by frequency: the modes stable in the diagram.
    sample_rate_hz : float
        The identification's (decimated) rate, Hz.
    diagram : tuple of StablePole
        The stabilisation diagram (every physical pole of every order).
    stability_parameter, stability_parameter_sd : float or None
        The ARMA/Jury stability parameter of the dwell's time series and its sd (:mod:`analysis.prediction.arma`).
    envelope : object or None
        Envelope statistics for the Noiray test (:class:`analysis.prediction.envelope.EnvelopeStatistics`).
    """

    speed_mps: float
    alpha_deg: float
    dynamic_pressure_pa: float
    duration_s: float
    modes: tuple[IdentifiedMode, ...]
    sample_rate_hz: float = float("nan")
    diagram: tuple[StablePole, ...] = field(default=(), repr=False)
    stability_parameter: float | None = None
    stability_parameter_sd: float | None = None
    envelope: object | None = None

    def to_json(self) -> dict:
        """The ``"identified"`` entry of ``analysis predict-flutter --json`` (plus the ARMA/Jury parameter and the
        envelope test's statistics, null when not computed)."""
        env = self.envelope
        return {"speed_mps": self.speed_mps, "alpha_deg": self.alpha_deg,
                "dynamic_pressure_pa": self.dynamic_pressure_pa, "duration_s": self.duration_s,
                "modes": [m.to_json() for m in self.modes],
                "stability_parameter": self.stability_parameter, "stability_parameter_sd": self.stability_parameter_sd,
                "envelope": None if env is None else {k: getattr(env, k) for k in (
                    "alpha", "alpha_sd", "beta", "kurtosis", "frequency_hz", "classification")}}


@dataclass(frozen=True)
class IdentificationSettings:
    """Knobs of :func:`identify_dwell` (defaults suit the paper's rig: modes 8-90 Hz, 2 channels)."""

    highpass_hz: float = 1.0
    target_rate_hz: float = 200.0
    block_rows: int = 20
    max_order: int = 40
    min_order: int = 4
    n_blocks: int = 20
    n_bootstrap: int = 60
    match_tol: float = 0.1
    min_duration_s: float = 5.0
    min_frequency_hz: float = 4.0
    seed: int = 0
    stabilisation: StabilisationSettings = field(default_factory=StabilisationSettings)


def condition_channels(signals: np.ndarray, sample_rate_hz: float, highpass_hz: float = 1.0,
                       target_rate_hz: float = 200.0) -> tuple[np.ndarray, float]:
    """Mean removed, high-passed, decimated, unit-variance channels (module docstring).

    Parameters
    ----------
    signals : ndarray, shape (n, c)
        Calibrated channels, SI units.
    sample_rate_hz : float

    Returns
    -------
    y : ndarray, shape (m, c)
    rate_hz : float
        The rate after decimation, Hz.

    Raises
    ------
    AnalysisInputError
        A non-finite or constant channel, or a bad rate.
    """
    x = np.asarray(signals, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 16:
        raise AnalysisInputError(f"signals must be (n, c) with n >= 16 samples, got shape {np.shape(signals)}")
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise AnalysisInputError(f"sample rate must be positive, got {sample_rate_hz!r}")
    for j in range(x.shape[1]):
        if not np.all(np.isfinite(x[:, j])):
            raise AnalysisInputError(f"channel {j}: non-finite samples (NaN or infinity)")
        if np.ptp(x[:, j]) <= 1e-12 * max(1.0, float(np.max(np.abs(x[:, j])))):
            raise AnalysisInputError(f"channel {j}: constant, nothing to identify")
    x = x - x.mean(axis=0)
    if highpass_hz > 0.0:
        sos = sp_signal.butter(4, highpass_hz, "highpass", fs=sample_rate_hz, output="sos")
        x = sp_signal.sosfiltfilt(sos, x, axis=0)
    factor = max(1, int(sample_rate_hz // target_rate_hz))
    rate = sample_rate_hz
    while factor > 1:  # scipy advises factors of at most 13 per stage
        step = next(f for f in (10, 8, 5, 4, 3, 2, factor) if factor % f == 0)
        x = sp_signal.decimate(x, step, ftype="fir", axis=0, zero_phase=True)
        factor //= step
        rate /= step
    sd = x.std(axis=0)
    if np.any(sd <= 0.0):
        raise AnalysisInputError("a channel has no variance above the high-pass")
    return x / sd, rate


def _matched(p, f_hz: float, shape: np.ndarray, tol: float) -> tuple[float, float] | None:
    """The pole of ``p`` nearest ``f_hz`` with a MAC above 0.5 to ``shape``, if within ``tol`` (relative)."""
    if p.lam.size == 0:
        return None
    df = np.abs(p.frequency_hz - f_hz) / f_hz
    m = mac(shape[:, None], p.shapes)[0]
    cost = np.where(m > 0.5, df, np.inf)
    j = int(np.argmin(cost))
    return (float(p.frequency_hz[j]), float(p.damping_ratio[j])) if cost[j] < tol else None


def _across_orders(poles_by_order: dict[int, "object"], cl: ModeCluster, tol: float) -> tuple[float, float] | None:
    """The median frequency and damping of the cluster's pole over its stable orders (None: seen at too few)."""
    rep = cl.representative
    got = [m for o in cl.orders if (m := _matched(poles_by_order[o], rep.frequency_hz, rep.shape, tol)) is not None]
    if len(got) < max(1, len(cl.orders) // 2):
        return None
    a = np.array(got)
    return float(np.median(a[:, 0])), float(np.median(a[:, 1]))


def _bootstrap(cov_blocks: np.ndarray, clusters: list[ModeCluster], s: IdentificationSettings,
               rate_hz: float) -> list[tuple[float, float]]:
    rng = np.random.default_rng(s.seed)
    nb, c = cov_blocks.shape[0], cov_blocks.shape[2]
    orders = sorted({o for cl in clusters for o in cl.orders})
    reps: list[list[tuple[float, float]]] = [[] for _ in clusters]
    for _ in range(s.n_bootstrap):
        idx = rng.integers(nb, size=nb)
        u, sv = hankel_basis(block_hankel(cov_blocks[idx].mean(axis=0), s.block_rows))
        by_order = {o: poles_at_order(u, sv, o, c, rate_hz) for o in orders}
        for k, cl in enumerate(clusters):
            got = _across_orders(by_order, cl, s.match_tol)
            if got is not None:
                reps[k].append(got)
    out = []
    for r in reps:
        if len(r) < max(10, s.n_bootstrap // 2):
            out.append((math.nan, math.nan))
            continue
        a = np.array(r)
        out.append((float(a[:, 0].std(ddof=1)), float(a[:, 1].std(ddof=1))))
    return out


def identify_dwell(signals: np.ndarray, sample_rate_hz: float, speed_mps: float, alpha_deg: float,
                   air_density_kg_m3: float, **options) -> DwellIdentification:
    """Identify the modes of one dwell by SSI-cov with a stabilisation diagram and block-bootstrap sds.

    Parameters
    ----------
    signals : ndarray, shape (n, c)
        Calibrated channels (e.g. accelerometer velocity, m/s, and strain-gauge tip deflection, m), the
        settling time already dropped.
    sample_rate_hz : float
        Their rate, Hz (decimated internally to about ``target_rate_hz``).
    speed_mps, alpha_deg, air_density_kg_m3 : float
        The dwell's speed (m/s), angle (deg) and air density (kg/m^3).
    **options
        Fields of :class:`IdentificationSettings` (``settings=`` a whole one), plus ``stability=False`` /
        ``envelope=False`` to skip the ARMA/Jury parameter and the envelope statistics.

    Returns
    -------
    DwellIdentification
        Modes without a finite bootstrap sd (not found in half the replicates) are left out.

    Raises
    ------
    AnalysisInputError
        A constant or NaN channel, a dwell shorter than ``min_duration_s`` or too short for the Hankel matrix.
    """
    with_stability = bool(options.pop("stability", True))
    with_envelope = bool(options.pop("envelope", True))
    s = options.pop("settings", None) or IdentificationSettings()
    if options:
        try:
            s = IdentificationSettings(**{**s.__dict__, **options})
        except TypeError as exc:
            raise AnalysisInputError(f"identify_dwell: unknown option ({exc})") from None
    if not (math.isfinite(speed_mps) and speed_mps > 0.0 and math.isfinite(air_density_kg_m3)
            and air_density_kg_m3 > 0.0):
        raise AnalysisInputError(f"speed {speed_mps!r} m/s and air density {air_density_kg_m3!r} kg/m^3 must be positive")
    n = np.shape(signals)[0] if np.ndim(signals) else 0
    duration = n / sample_rate_hz if sample_rate_hz > 0 else 0.0
    if duration < s.min_duration_s:
        raise AnalysisInputError(f"dwell at {speed_mps:g} m/s: {duration:.2f} s of data, shorter than the "
                                 f"{s.min_duration_s:g} s needed to identify modes")
    y, rate = condition_channels(signals, sample_rate_hz, s.highpass_hz, s.target_rate_hz)
    c = y.shape[1]
    max_lag = 2 * s.block_rows
    cov_blocks = block_lag_covariances(y, max_lag, s.n_blocks)
    u, sv = hankel_basis(block_hankel(cov_blocks.mean(axis=0), s.block_rows))
    orders = list(range(s.min_order, min(s.max_order, s.block_rows * c) + 1, 2))
    poles = [poles_at_order(u, sv, n_ord, c, rate) for n_ord in orders]
    diagram = stabilisation_diagram(poles, s.stabilisation)
    clusters = [cl for cl in cluster_modes(diagram, len(orders), s.stabilisation)
                if cl.representative.frequency_hz >= s.min_frequency_hz]
    by_order = dict(zip(orders, poles))
    nominal = [_across_orders(by_order, cl, s.match_tol) for cl in clusters]
    sds = _bootstrap(cov_blocks, clusters, s, rate)
    modes = tuple(IdentifiedMode(fz[0], fz[1], fsd, zsd, cl.representative.shape, cl.representative.order,
                                 len(cl.orders))
                  for cl, fz, (fsd, zsd) in zip(clusters, nominal, sds)
                  if fz is not None and math.isfinite(fsd) and math.isfinite(zsd))
    stab = stab_sd = None
    if with_stability:
        from analysis.prediction.arma import stability_parameter

        stab, stab_sd = stability_parameter(y, rate)
    env = None
    if with_envelope and modes:
        from analysis.prediction.envelope import envelope_statistics

        env = envelope_statistics(y, rate, modes)
    return DwellIdentification(float(speed_mps), float(alpha_deg), dynamic_pressure_pa(air_density_kg_m3, speed_mps),
                               float(duration), modes, rate, tuple(diagram), stab, stab_sd, env)
