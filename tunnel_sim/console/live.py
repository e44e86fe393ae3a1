"""The console's view of a rig: Zenoh subscriptions (state, events, sensors, RunInfo, liveliness) -> a snapshot.

:class:`RigFeed` keeps the latest tunnel state, the last events, the last :attr:`window_s` seconds of each
sensor and which nodes hold the rig's liveliness token; :meth:`RigFeed.snapshot` turns them into the JSON the
page draws (physical units: :mod:`tunnel_sim.console.signals`). The callbacks only decode and append: the node
publishes with DROP congestion control, so a slow console loses its own samples and never slows the rig.
"""

from __future__ import annotations

import math
import threading
import time
import tomllib
from collections import deque
from typing import Any

import numpy as np
import zenoh

from daq import wire
from tunnel_sim.console.signals import ConsoleCalibration, oscillation, strain_microstrain
from tunnel_sim.config import ConfigError, StrainGaugeConfig
from tunnel_sim.config_toml import config_from_dict

__all__ = ["RigFeed"]

_PLOT_POINTS = 600
"""Points per drawn signal (the last ``plot_s`` seconds, decimated by taking every k-th sample)."""


class RigFeed:
    """Subscribe to one rig and keep what the page shows.

    Parameters
    ----------
    session : zenoh.Session
    rig : str
    calibration : ConsoleCalibration, optional
        Physical units for the accelerometer (velocity) and the strain gauge (tip deflection).
    window_s : float
        Length of the record the oscillation is judged on, s of simulation time.
    plot_s : float
        Length of the drawn record, s.
    """

    def __init__(self, session: zenoh.Session, rig: str, calibration: ConsoleCalibration | None = None,
                 window_s: float = 4.0, plot_s: float = 2.0) -> None:
        wire.validate_name(rig)
        self.session, self.rig, self.calibration = session, rig, calibration
        self.window_s, self.plot_s = float(window_s), float(plot_s)
        self._lock = threading.Lock()
        self.state: Any = None
        self.events: deque[dict[str, Any]] = deque(maxlen=30)
        self.blocks: dict[str, deque] = {c: deque() for c in wire.SENSOR_NAMES}
        self.run_info: Any = None
        self.gauge: StrainGaugeConfig | None = None
        self.alive: set[str] = set()
        self.last_data_monotonic: float | None = None
        self.node_gone_monotonic: float | None = None
        self._subs: list[Any] = []

    def start(self) -> None:
        """Declare the subscriptions and ask the node for its RunInfo."""
        s, r = self.session, self.rig
        self._subs.append(s.declare_subscriber(wire.state_key(r), self._on_state))
        self._subs.append(s.declare_subscriber(wire.event_key(r), self._on_event))
        for c in wire.SENSOR_NAMES:
            self._subs.append(s.declare_subscriber(wire.sensor_key(r, c), self._on_sensor))
        self._subs.append(s.declare_subscriber(wire.run_key(r), self._on_run))
        self._subs.append(s.liveliness().declare_subscriber(wire.alive_key_expr(r), self._on_alive, history=True))
        s.get(wire.run_key(r), self._on_run_reply, timeout=5.0)

    def close(self) -> None:
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:  # the session may already be closed
                pass
        self._subs = []

    # ------------------------------------------------------------------------------------ callbacks
    def _decode(self, cls, sample):
        try:
            return wire.decode(cls, sample.payload.to_bytes())
        except Exception:  # not ours to judge: the recorder quarantines it; the console ignores it
            return None

    def _on_state(self, sample: zenoh.Sample) -> None:
        m = self._decode(wire.TunnelState, sample)
        if m is not None:
            with self._lock:
                self.state = m
                self.last_data_monotonic = time.monotonic()

    def _on_event(self, sample: zenoh.Sample) -> None:
        m = self._decode(wire.Event, sample)
        if m is not None:
            with self._lock:
                self.events.append({"t_s": m.t_s, "kind": wire.EventKind.name(m.kind), "text": m.text[:300]})

    def _on_sensor(self, sample: zenoh.Sample) -> None:
        m = self._decode(wire.SensorBlock, sample)
        if m is None or m.channel not in self.blocks or not m.sample_period_s > 0:
            return
        values = np.asarray(m.values, dtype=float)
        with self._lock:
            q = self.blocks[m.channel]
            if q and m.t0_s < q[-1][0]:  # a new run (time went back): start again
                q.clear()
            q.append((m.t0_s, m.sample_period_s, values))
            while q and q[-1][0] - q[0][0] > self.window_s + 1.0:
                q.popleft()
            self.last_data_monotonic = time.monotonic()

    def _on_run(self, sample: zenoh.Sample) -> None:
        m = self._decode(wire.RunInfo, sample)
        if m is None:
            return
        gauge = None
        try:
            gauge = config_from_dict(tomllib.loads(m.config_toml)).instruments.strain_gauge
        except (tomllib.TOMLDecodeError, ConfigError, ValueError):
            pass
        with self._lock:
            self.run_info, self.gauge = m, gauge

    def _on_run_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            self._on_run(reply.ok)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
                self.node_gone_monotonic = None
            else:
                self.alive.discard(name)
                if not self.alive:
                    self.node_gone_monotonic = time.monotonic()

    # ------------------------------------------------------------------------------------ snapshot
    def node_alive(self) -> bool:
        """A node holds the rig's liveliness token."""
        with self._lock:
            return bool(self.alive)

    def snapshot(self) -> dict[str, Any]:
        """What the page draws, JSON-ready (finite numbers only)."""
        with self._lock:
            st, events, alive = self.state, list(self.events), sorted(self.alive)
            blocks = {c: list(q) for c, q in self.blocks.items()}
            gauge, cal = self.gauge, self.calibration
        out: dict[str, Any] = {"rig": self.rig, "node": {"alive": bool(alive), "names": alive},
                               "events": events[-12:], "calibration": cal.source if cal else None}
        if st is not None:
            out["state"] = {"t_s": st.t_s, "run_state": wire.RunState.name(st.run_state), "speed_mps": st.speed_mps,
                            "speed_set_mps": st.speed_set_mps, "alpha_deg": st.alpha_deg,
                            "estop_latched": st.estop_latched, "estop_cause": st.estop_cause or None,
                            "segment_id": st.segment_id}
        out["signals"] = {c: self._signal(c, blocks[c], gauge, cal) for c in wire.SENSOR_NAMES}
        return _finite(out)

    def _signal(self, channel: str, blocks: list, gauge: StrainGaugeConfig | None,
                cal: ConsoleCalibration | None) -> dict[str, Any]:
        if not blocks:
            return {"label": channel, "unit": "", "t_s": [], "values": [], "oscillation": "no data yet"}
        period = blocks[-1][1]
        volts = np.concatenate([b[2] for b in blocks])
        t = blocks[0][0] + period * np.arange(volts.size)
        if channel == "accelerometer":
            if cal is not None:
                values, unit, label = 1e3 * volts / cal.accelerometer_sensitivity_v_per_mps, "mm/s", "accelerometer: velocity"
            else:
                values, unit, label = volts, "V", "accelerometer (uncalibrated: give --calibration for m/s)"
        elif gauge is not None:  # always strain: the static-load factor does not hold under air load
            values, unit, label = strain_microstrain(volts, gauge.gauge_factor, gauge.bridge_excitation_v,
                                                     gauge.amplifier_gain), "microstrain", "strain gauge: strain"
        else:
            values, unit, label = volts, "V", "strain gauge (no RunInfo yet)"
        fs = 1.0 / period
        window = values[t >= t[-1] - self.window_s]
        osc = oscillation(window, fs)
        text = osc.text(unit)
        if channel == "accelerometer" and cal is not None and osc.kind == "limit_cycle" and osc.amplitude:
            # the velocity amplitude over 2 pi f: the displacement amplitude at the sensor, mm
            text += f" ({osc.amplitude / (2.0 * math.pi * osc.frequency_hz):.3g} mm at the sensor)"
        shown = t >= t[-1] - self.plot_s
        step = max(1, int(math.ceil(shown.sum() / _PLOT_POINTS)))
        return {"label": label, "unit": unit, "t_s": t[shown][::step].round(5).tolist(),
                "values": values[shown][::step].tolist(), "oscillation": text,
                "oscillating": osc.present, "oscillation_kind": osc.kind, "window_s": float(window.size / fs)}


def _finite(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
