"""Synthetic records of known content, for the tests and the benchmark of the analysis.

Every generator is pure and seeded (a :class:`numpy.random.Generator` is passed in): a lightly damped
oscillator driven by white noise (turbulence buffeting with a known damping), multi-harmonic LCO
displacements with their exact velocities, the accelerometer chain (first-order AC coupling, white noise,
quantisation) and the strain chain (bridge volts, noise, random-walk drift), and a whole sweep as a
:class:`~analysis.inputs.recording.Recording`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import signal as sp_signal

from analysis.inputs.recording import Event, Recording, Signal, TunnelStateSeries

__all__ = [
    "oscillator_response",
    "harmonic_displacement",
    "accelerometer_volts",
    "strain_volts",
    "DwellSpec",
    "synthetic_sweep",
    "synthetic_calibration",
]


def oscillator_response(
    rng: np.random.Generator,
    n: int,
    sample_rate_hz: float,
    frequency_hz: float,
    damping_ratio: float,
    rms: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Displacement and velocity of ``x'' + 2 zeta w x' + w^2 x = white noise``, scaled to a given RMS.

    The continuous system is discretised exactly (zero-order hold of the forcing); 20 correlation times of
    start-up are simulated and dropped, so the output is stationary.

    Parameters
    ----------
    rng : numpy.random.Generator
    n : int
        Samples returned.
    sample_rate_hz, frequency_hz : float
        Sample rate and undamped natural frequency, Hz.
    damping_ratio : float
        zeta.
    rms : float
        RMS of the returned displacement (units of the result).

    Returns
    -------
    displacement, velocity : ndarray, shape (n,)
    """
    w = 2.0 * np.pi * frequency_hz
    dt = 1.0 / sample_rate_hz
    a = np.array([[0.0, 1.0], [-w * w, -2.0 * damping_ratio * w]])
    b = np.array([[0.0], [1.0]])
    c = np.eye(2)
    d = np.zeros((2, 1))
    ad, bd, *_ = sp_signal.cont2discrete((a, b, c, d), dt, method="zoh")
    warm = int(20.0 / (damping_ratio * w) * sample_rate_hz)
    forcing = rng.standard_normal(n + warm)
    # x_{k+1} = Ad x_k + Bd u_k as two IIR filters sharing the poles.
    sys_x = sp_signal.ss2tf(ad, bd, np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    sys_v = sp_signal.ss2tf(ad, bd, np.array([[0.0, 1.0]]), np.zeros((1, 1)))
    x = sp_signal.lfilter(sys_x[0][0], sys_x[1], forcing)[warm:]
    v = sp_signal.lfilter(sys_v[0][0], sys_v[1], forcing)[warm:]
    scale = rms / np.std(x)
    return x * scale, v * scale


def harmonic_displacement(
    t_s: np.ndarray,
    amplitudes: Sequence[float],
    frequency_hz: float,
    phases_rad: Sequence[float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``z(t) = sum_k A_k sin(2 pi k f t + phi_k)`` (k = 1, 2, ...) and its exact derivative.

    Returns
    -------
    displacement, velocity : ndarray, shape like ``t_s``
    """
    t = np.asarray(t_s, dtype=float)
    phases = np.zeros(len(amplitudes)) if phases_rad is None else np.asarray(phases_rad, dtype=float)
    z = np.zeros_like(t)
    v = np.zeros_like(t)
    for k, (amp, ph) in enumerate(zip(amplitudes, phases), start=1):
        wk = 2.0 * np.pi * k * frequency_hz
        z += amp * np.sin(wk * t + ph)
        v += amp * wk * np.cos(wk * t + ph)
    return z, v


def accelerometer_volts(
    rng: np.random.Generator,
    velocity_mps: np.ndarray,
    sample_rate_hz: float,
    sensitivity_v_per_mps: float = 1.0,
    ac_coupling_hz: float = 0.3,
    noise_v_rms: float = 2e-3,
    range_v: float = 10.0,
    bits: int = 16,
) -> np.ndarray:
    """The velocity-mode accelerometer and the digitiser, as the simulator's defaults describe them.

    ``volts = quantise(S * HP1(v) + noise)`` with HP1 a first-order high-pass of corner ``ac_coupling_hz``
    (bilinear transform, prewarped at the corner), white noise, clipping to ``+/- range_v`` and ``bits``-bit
    quantisation.
    """
    v = np.asarray(velocity_mps, dtype=float)
    if ac_coupling_hz > 0.0:
        b, a = sp_signal.butter(1, ac_coupling_hz, btype="highpass", fs=sample_rate_hz)
        v = sp_signal.lfilter(b, a, v)
    volts = sensitivity_v_per_mps * v + noise_v_rms * rng.standard_normal(v.size)
    lsb = 2.0 * range_v / 2**bits
    return np.clip(np.round(volts / lsb) * lsb, -range_v, range_v - lsb)


def strain_volts(
    rng: np.random.Generator,
    tip_deflection_m: np.ndarray,
    sample_rate_hz: float,
    volts_per_m: float,
    offset_v: float = 0.05,
    noise_v_rms: float = 2e-3,
    drift_v_per_sqrt_s: float = 2e-4,
) -> np.ndarray:
    """Strain-bridge volts for a tip deflection: linear gauge, offset, white noise and random-walk drift."""
    d = np.asarray(tip_deflection_m, dtype=float)
    drift = np.cumsum(rng.standard_normal(d.size)) * drift_v_per_sqrt_s / np.sqrt(sample_rate_hz)
    return offset_v + volts_per_m * d + drift + noise_v_rms * rng.standard_normal(d.size)


@dataclass(frozen=True)
class DwellSpec:
    """What the synthetic plate does at one dwell.

    Attributes
    ----------
    speed_mps, alpha_deg : float
        Set point and angle.
    lco_amplitudes_m : tuple of float
        Harmonic amplitudes of the LCO at f, 2f, 3f, m (empty: no LCO).
    lco_frequency_hz : float
        LCO fundamental, Hz.
    buffet_frequency_hz, buffet_damping, buffet_rms_m : float
        The turbulence-excited mode (frequency Hz, damping ratio, displacement RMS m).
    static_tip_m : float
        Static tip deflection, m.
    duration_s : float
        Dwell length including the fan transient, s.
    """

    speed_mps: float
    alpha_deg: float
    lco_amplitudes_m: tuple[float, ...] = ()
    lco_frequency_hz: float = 23.0
    buffet_frequency_hz: float = 27.0
    buffet_damping: float = 0.03
    buffet_rms_m: float = 2e-4
    static_tip_m: float = 0.0
    duration_s: float = 30.0


def synthetic_sweep(
    rng: np.random.Generator,
    dwells: Sequence[DwellSpec],
    sample_rate_hz: float = 2000.0,
    sensitivity_v_per_mps: float = 1.0,
    ac_coupling_hz: float = 0.3,
    strain_volts_per_m: float = 40.0,
    fan_time_constant_s: float = 2.0,
    wind_off_s: float = 10.0,
    thickness_m: float = 0.00239,
    state_rate_hz: float = 20.0,
) -> Recording:
    """A sweep recording: wind-off, then each dwell (fan lag between set points), then wind-off.

    Within a dwell the plate's tip displacement is the LCO (if any) plus the buffeting response plus the
    static deflection, each ramped in over the fan's lag; the accelerometer reads the tip velocity.
    """
    fs = sample_rate_hz
    pieces_disp: list[np.ndarray] = []
    pieces_vel: list[np.ndarray] = []
    pieces_static: list[np.ndarray] = []
    set_points: list[tuple[float, float, float]] = []  # (start time, speed set, alpha)
    t0 = 0.0
    n_off = int(wind_off_s * fs)
    pieces_disp.append(np.zeros(n_off)); pieces_vel.append(np.zeros(n_off)); pieces_static.append(np.zeros(n_off))
    set_points.append((0.0, 0.0, dwells[0].alpha_deg if dwells else 0.0))
    t0 += wind_off_s
    for spec in dwells:
        n = int(spec.duration_s * fs)
        t = np.arange(n) / fs
        ramp = 1.0 - np.exp(-t / max(fan_time_constant_s, 1e-9))
        z, v = oscillator_response(rng, n, fs, spec.buffet_frequency_hz, spec.buffet_damping, spec.buffet_rms_m)
        if spec.lco_amplitudes_m:
            zl, vl = harmonic_displacement(t, spec.lco_amplitudes_m, spec.lco_frequency_hz,
                                           phases_rad=rng.uniform(0, 2 * np.pi, len(spec.lco_amplitudes_m)))
            # LCO fully grown once the fan has arrived (3 time constants)
            grow = np.clip(t / (3.0 * fan_time_constant_s), 0.0, 1.0)
            z = z + grow * zl
            v = v + grow * vl + np.gradient(grow, 1.0 / fs) * zl
        previous = float(pieces_static[-1][-1])  # the static deflection follows the fan from where it was
        pieces_disp.append(z); pieces_vel.append(v); pieces_static.append(previous + (spec.static_tip_m - previous) * ramp)
        set_points.append((t0, spec.speed_mps, spec.alpha_deg))
        t0 += spec.duration_s
    n_end = n_off
    ramp_down = np.exp(-np.arange(n_end) / fs / max(fan_time_constant_s, 1e-9))
    pieces_disp.append(np.zeros(n_end)); pieces_vel.append(np.zeros(n_end))
    pieces_static.append(float(pieces_static[-1][-1]) * ramp_down)
    set_points.append((t0, 0.0, dwells[-1].alpha_deg if dwells else 0.0))
    t0 += wind_off_s
    static = np.concatenate(pieces_static)
    vel = np.concatenate(pieces_vel) + np.gradient(static, 1.0 / fs)
    t_all = np.arange(vel.size) / fs
    accel = accelerometer_volts(rng, vel, fs, sensitivity_v_per_mps, ac_coupling_hz)
    strain = strain_volts(rng, static, fs, strain_volts_per_m)
    # tunnel state at state_rate_hz, first-order fan lag toward the set point
    ts = np.arange(0.0, t0, 1.0 / state_rate_hz)
    starts = np.array([s[0] for s in set_points])
    idx = np.searchsorted(starts, ts, side="right") - 1
    u_set = np.array([set_points[i][1] for i in idx])
    alpha = np.array([set_points[i][2] for i in idx])
    u = np.zeros_like(ts)
    dt = 1.0 / state_rate_hz
    for k in range(1, ts.size):
        u[k] = u[k - 1] + (u_set[k] - u[k - 1]) * (1.0 - np.exp(-dt / fan_time_constant_s))
    state = TunnelStateSeries(ts, u_set, u, alpha)
    events = [Event(s[0], "set_speed", {"speed_mps": s[1]}) for s in set_points]
    return Recording(
        accelerometer_v=Signal(t_all, accel, "V", "accelerometer", 10.0),
        strain_v=Signal(t_all, strain, "V", "strain"),
        tunnel=state,
        events=tuple(events),
        description={"material": {"thickness_m": thickness_m},
                     "instruments": {"accelerometer": {"highpass_hz": ac_coupling_hz}}},
        source="synthetic",
    )


def synthetic_calibration(
    rng: np.random.Generator,
    sensitivity_v_per_mps: float = 0.9,
    ac_coupling_hz: float = 0.3,
    strain_volts_per_m: float = -40.0,
    piston_amplitude_m: float = 1e-3,
    piston_frequency_hz: float = 10.0,
    tip_deflection_m: float = 0.01,
    sample_rate_hz: float = 2000.0,
    thickness_m: float = 0.00239,
) -> Recording:
    """A calibration run as the fixtures publish it (:mod:`tunnel_sim.rig.fixtures` payloads).

    Timeline (s): idle to 2; piston from 2 to 22 (event ``fixture: piston`` at 2); a state change at 22;
    unloaded 22-32; static load on at 32 (event ``fixture: static_load``), released at 45 (a static-load event
    with zero deflection); idle to 50. The tunnel is off throughout (``running`` False).
    """
    fs = sample_rate_hz
    t = np.arange(int(50.0 * fs)) / fs
    on = (t >= 2.0) & (t < 22.0)
    vel = np.where(on, 2.0 * np.pi * piston_frequency_hz * piston_amplitude_m * np.cos(2.0 * np.pi * piston_frequency_hz * (t - 2.0)), 0.0)
    accel = accelerometer_volts(rng, vel, fs, sensitivity_v_per_mps, ac_coupling_hz)
    tip = np.where((t >= 32.0) & (t < 45.0), tip_deflection_m, 0.0)
    strain = strain_volts(rng, tip, fs, strain_volts_per_m)
    ts = np.arange(0.0, 50.0, 0.1)
    zeros = np.zeros_like(ts)
    events = (
        Event(2.0, "calibration", {"fixture": "piston", "displacement_amplitude_m": piston_amplitude_m,
                                   "frequency_hz": piston_frequency_hz, "start_time_s": 2.0}),
        Event(22.0, "state_change", {"state": "idle"}),
        Event(32.0, "calibration", {"fixture": "static_load", "tip_deflection_m": tip_deflection_m, "load_n": 0.5}),
        Event(45.0, "calibration", {"fixture": "static_load", "tip_deflection_m": 0.0, "load_n": 0.0}),
    )
    return Recording(
        accelerometer_v=Signal(t, accel, "V", "accelerometer"),
        strain_v=Signal(t, strain, "V", "strain"),
        tunnel=TunnelStateSeries(ts, zeros, zeros, zeros, np.zeros(ts.size, dtype=bool)),
        events=events,
        description={"material": {"thickness_m": thickness_m},
                     "instruments": {"accelerometer": {"highpass_hz": ac_coupling_hz}}},
        source="synthetic-calibration",
    )
