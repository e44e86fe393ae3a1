"""The analysis' input: what a DAQ recording holds, as numpy arrays.

The analysis is written against these small types, not against the file format. The DAQ reader
(:mod:`daq.recording.reader`) loads an MCAP recording into per-channel sample times (s) and values; an adapter in the CLI
(:func:`analysis.cli`) turns that into a :class:`Recording`. Tests build :class:`Recording` objects from
synthetic arrays directly.

What a recording must carry for each analysis step:

- calibration (``analysis calibrate``): the accelerometer and strain channels and the fixture events with their
  set values (piston displacement amplitude and frequency; static tip deflection);
- LCO and flutter (``analysis lco``, ``analysis flutter``): the accelerometer and strain channels, the tunnel
  state (speed set point, actual speed, angle of attack) and the events (alarms and stops end a dwell).

The simulator's truth channel is deliberately absent: the analysis of an experiment never reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["AnalysisInputError", "Signal", "TunnelStateSeries", "Event", "Recording"]


class AnalysisInputError(ValueError):
    """The input to an analysis step is missing, malformed or physically unusable; the message says which."""


def _as_1d_float(name: str, values: Any) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1:
        raise AnalysisInputError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    return arr


@dataclass(frozen=True)
class Signal:
    """One sampled channel: sample times and values.

    Attributes
    ----------
    times_s : ndarray, shape (n,)
        Sample times, s (simulation time), strictly increasing.
    values : ndarray, shape (n,)
        Sample values in ``units``.
    units : str
        Units of ``values`` (e.g. ``"V"``).
    name : str
        Channel name, for error messages.
    full_scale_v : float or None
        Digitiser full scale (largest |value| it can output), when known: samples at it are clipped.
    """

    times_s: np.ndarray
    values: np.ndarray
    units: str = ""
    name: str = "signal"
    full_scale_v: float | None = None

    def __post_init__(self) -> None:
        t = _as_1d_float(f"{self.name}.times_s", self.times_s)
        v = _as_1d_float(f"{self.name}.values", self.values)
        if t.shape != v.shape:
            raise AnalysisInputError(f"{self.name}: {t.size} times but {v.size} values")
        if t.size >= 2 and not np.all(t[1:] > t[:-1]):  # diff(t) > 0, without its n-sample temporary
            raise AnalysisInputError(f"{self.name}: sample times are not strictly increasing")
        if not np.all(np.isfinite(v)):
            raise AnalysisInputError(f"{self.name}: {int(np.sum(~np.isfinite(v)))} non-finite sample values")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "values", v)

    @property
    def sample_rate_hz(self) -> float:
        """Sample rate from the median sample interval, Hz."""
        if self.times_s.size < 2:
            raise AnalysisInputError(f"{self.name}: fewer than 2 samples, no sample rate")
        return float(1.0 / np.median(np.diff(self.times_s)))

    def between(self, start_s: float, end_s: float) -> "Signal":
        """The samples with ``start_s <= t < end_s``."""
        i0, i1 = np.searchsorted(self.times_s, [start_s, end_s], side="left")
        return Signal(self.times_s[i0:i1], self.values[i0:i1], self.units, self.name, self.full_scale_v)

    def clipped_fraction(self) -> float:
        """Fraction of samples at the digitiser's full scale (within 0.1 %); NaN when it is unknown."""
        if self.full_scale_v is None or self.values.size == 0:
            return float("nan")
        return float(np.mean(np.abs(self.values) >= 0.999 * self.full_scale_v))

    def uniform_values(self, rel_tol: float = 1e-3) -> tuple[np.ndarray, float]:
        """The values and the sample rate, after checking the sampling is uniform (no gap).

        Returns
        -------
        values : ndarray, shape (n,)
        sample_rate_hz : float

        Raises
        ------
        AnalysisInputError
            If any sample interval differs from the median by more than ``rel_tol`` of it (a gap or a
            repeated block): spectral estimates assume uniform sampling.
        """
        fs = self.sample_rate_hz
        dt = np.diff(self.times_s)
        bad = np.abs(dt * fs - 1.0) > rel_tol
        if np.any(bad):
            k = int(np.argmax(bad))
            raise AnalysisInputError(
                f"{self.name}: non-uniform sampling at t = {self.times_s[k]:.6f} s "
                f"(interval {dt[k]:.6g} s, expected {1.0 / fs:.6g} s): a gap in the recording?"
            )
        return self.values, fs


@dataclass(frozen=True)
class TunnelStateSeries:
    """The tunnel-state series: speed set point, actual speed and root angle of attack versus time.

    Attributes
    ----------
    times_s : ndarray, shape (m,)
        Times of the state messages, s, strictly increasing.
    speed_set_mps : ndarray, shape (m,)
        Speed set point, m/s.
    speed_mps : ndarray, shape (m,)
        Actual (fan-lagged) test-section speed, m/s.
    alpha_deg : ndarray, shape (m,)
        Root angle of attack, deg.
    running : ndarray of bool, shape (m,), optional
        True while the tunnel is running (not stopped, not tripped). All True when absent.
    """

    times_s: np.ndarray
    speed_set_mps: np.ndarray
    speed_mps: np.ndarray
    alpha_deg: np.ndarray
    running: np.ndarray | None = None

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("times_s", "speed_set_mps", "speed_mps", "alpha_deg"):
            arrays[name] = _as_1d_float(f"tunnel_state.{name}", getattr(self, name))
        m = arrays["times_s"].size
        for name, arr in arrays.items():
            if arr.size != m:
                raise AnalysisInputError(f"tunnel_state.{name}: {arr.size} values for {m} times")
            if not np.all(np.isfinite(arr)):
                raise AnalysisInputError(f"tunnel_state.{name}: non-finite values")
        if m >= 2 and not np.all(np.diff(arrays["times_s"]) > 0.0):
            raise AnalysisInputError("tunnel_state.times_s: not strictly increasing")
        running = np.ones(m, dtype=bool) if self.running is None else np.asarray(self.running, dtype=bool)
        if running.shape != (m,):
            raise AnalysisInputError(f"tunnel_state.running: shape {running.shape}, expected ({m},)")
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "running", running)


@dataclass(frozen=True)
class Event:
    """A recorded event: a command, a state change, a calibration fixture's set values, an alarm.

    Attributes
    ----------
    time_s : float
        Event time, s.
    kind : str
        Event kind (e.g. ``"piston_start"``, ``"alarm"``).
    payload : mapping
        The event's JSON payload, decoded.
    """

    time_s: float
    kind: str
    payload: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Recording:
    """What the analysis needs from one recording.

    Attributes
    ----------
    accelerometer_v : Signal or None
        Accelerometer output, V.
    strain_v : Signal or None
        Strain-bridge amplifier output, V.
    tunnel : TunnelStateSeries or None
        Tunnel-state series.
    events : sequence of Event
        Events in time order.
    description : mapping
        The run's description / configuration as recorded (nested plain dicts, e.g. the
        :func:`tunnel_sim.config_toml.config_to_dict` form), used for the plate thickness and the sensor's nominal
        AC-coupling corner when the calibration does not give them.
    source : str
        Where it came from (file name), for reports.
    damaged_s : sequence of (float, float)
        Time spans (s) where the recording lost data (a damaged chunk skipped by the reader, a sequence
        gap): a dwell that touches one is not analysed (:func:`analysis.report.pipeline.analyse_dwells`).
    channels : mapping of str to Signal
        Every instrument channel of the run by name (``accelerometer``, ``strain``, and any other the rig
        published), volts; ``accelerometer_v`` and ``strain_v`` are two of them. Empty: just those two.
    rig, run_id : str
        Which rig and run this is ("" when built from arrays).
    """

    accelerometer_v: Signal | None = None
    strain_v: Signal | None = None
    tunnel: TunnelStateSeries | None = None
    events: Sequence[Event] = ()
    description: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    damaged_s: Sequence[tuple[float, float]] = ()
    channels: Mapping[str, Signal] = field(default_factory=dict)
    rig: str = ""
    run_id: str = ""

    def __post_init__(self) -> None:
        # ``accelerometer_v`` and ``strain_v`` are the channels of those names (kept in step under replace())
        channels = dict(self.channels)
        for name, sig in (("accelerometer", self.accelerometer_v), ("strain", self.strain_v)):
            if sig is None:
                channels.pop(name, None)
            else:
                channels[name] = sig
        object.__setattr__(self, "channels", dict(sorted(channels.items())))

    @property
    def config(self) -> dict[str, Any]:
        """The run's configuration as recorded (the node's SimConfig TOML in RunInfo, as nested dicts; ``{}``
        when the recording holds none): ``config["tunnel"]["turbulence"]``, ``config["instruments"]``..."""
        return {k: v for k, v in self.description.items() if k != "run_info"}

    @property
    def run_info(self) -> dict[str, Any]:
        """What RunInfo says beside the configuration: ``node``, ``description``, ``seed``, ``fast_mode``,
        ``schema_version``, ``frequencies_hz``, ``n_modes``, ``start_wall_time_ns``, ``aero_model``,
        ``model_summary`` and ``instruments`` (``{name: {kind, x_m, y_m, unit, sample_rate_hz}}``);
        ``{}`` when not recorded."""
        value = self.description.get("run_info")
        return dict(value) if isinstance(value, Mapping) else {}

    @property
    def instruments(self) -> dict[str, dict[str, Any]]:
        """Per instrument: RunInfo's entry (kind, position m, unit, sample rate Hz) merged over the
        configuration's table of it (``strain`` is the configuration's ``strain_gauge``)."""
        cfg = self.config.get("instruments", {})
        names = set(self.run_info.get("instruments", {})) | set(self.channels)
        out = {}
        for name in sorted(names):
            table = cfg.get({"strain": "strain_gauge"}.get(name, name), {}) if isinstance(cfg, Mapping) else {}
            out[name] = {**(dict(table) if isinstance(table, Mapping) else {}),
                         **self.run_info.get("instruments", {}).get(name, {})}
        return out

    @property
    def turbulence(self) -> dict[str, Any]:
        """The configuration's ``[tunnel.turbulence]`` table as recorded (intensity, length scale m, spectrum...);
        ``{}`` when the recording holds no configuration."""
        value = self.described("tunnel.turbulence", "config.tunnel.turbulence")
        return dict(value) if isinstance(value, Mapping) else {}

    @property
    def turbulence_intensity(self) -> float | None:
        """sigma_u / U of the run's turbulence as configured (None if the recording does not say)."""
        value = self.turbulence.get("intensity")
        return None if value is None else float(value)

    def damage_touching(self, start_s: float, end_s: float) -> list[tuple[float, float]]:
        """The damaged spans (``damaged_s``) that overlap ``[start_s, end_s]``, s."""
        return [(a, b) for a, b in self.damaged_s if a <= end_s and start_s <= b]

    def events_of(self, *kinds: str) -> list[Event]:
        """The events whose kind is one of ``kinds`` (case-insensitive), in time order."""
        wanted = {k.lower() for k in kinds}
        return sorted((e for e in self.events if e.kind.lower() in wanted), key=lambda e: e.time_s)

    def described(self, *paths: str) -> Any:
        """The first value found in ``description`` at one of the dotted ``paths`` (None if none)."""
        for path in paths:
            node: Any = self.description
            for part in path.split("."):
                if isinstance(node, Mapping) and part in node:
                    node = node[part]
                else:
                    node = None
                    break
            if node is not None:
                return node
        return None

    @property
    def thickness_m(self) -> float | None:
        """Plate thickness h from the run description, m (None if the description does not give it)."""
        value = self.described("material.thickness_m", "config.material.thickness_m", "thickness_m")
        return None if value is None else float(value)

    def instrument_position_m(self, name: str) -> tuple[float, float] | None:
        """(x, y) of an instrument on the plate from the run description, m (None if it does not say).

        RunInfo's instrument list first (``run_info.instruments.<name>``), then the configuration
        (``instruments.<name>.x_m`` / ``y_m``; ``strain`` is the configuration's ``strain_gauge``).
        """
        cfg_name = {"strain": "strain_gauge"}.get(name, name)
        for base in (f"run_info.instruments.{name}", f"instruments.{cfg_name}", f"config.instruments.{cfg_name}"):
            x, y = self.described(f"{base}.x_m"), self.described(f"{base}.y_m")
            if x is not None and y is not None:
                return float(x), float(y)
        return None

    @property
    def accelerometer_position_m(self) -> tuple[float, float] | None:
        """Where the accelerometer was on the plate, (x, y) m (None if the run description does not say)."""
        return self.instrument_position_m("accelerometer")

    @property
    def aero_model(self) -> str | None:
        """The aerodynamic model the recording was made with (``"full"`` / ``"rom"``; None if not recorded)."""
        value = self.described("run_info.aero_model", "node.aero_model")
        return None if value is None else str(value)

    @property
    def aero_options(self) -> tuple[str, ...] | None:
        """The aerodynamic options the recording was made with (``()``: the linear lattice; None if the run
        description does not hold the configuration's ``[aero]`` table)."""
        from analysis.inputs.aero_options import aero_options_of

        return aero_options_of(self.described("aero", "config.aero"))

    @property
    def accelerometer_highpass_hz(self) -> float | None:
        """Nominal AC-coupling corner of the accelerometer from the run description, Hz (None if absent)."""
        value = self.described(
            "instruments.accelerometer.highpass_hz", "config.instruments.accelerometer.highpass_hz"
        )
        return None if value is None else float(value)
