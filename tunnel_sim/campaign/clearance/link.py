"""The clearance campaign's end of the Zenoh link to a lockstep node: commands, and the data of each dwell.

The node (``tunnel-sim run --fast --lockstep``) steps only up to the hold time that ``run_until`` sets; the
campaign commands it only while it is held, so each command acts at the boundary the plan chose. Beside the
DAQ node (which records everything into the campaign's one MCAP file), this link subscribes to the rig's two
sensors, its tunnel state, its events and its run info, and writes the stretch of a finished dwell to an
``.npz`` *record* for the analysis process (:mod:`analysis.clearance`), which calibrates and identifies from
it exactly as from the recording. A record with a sequence gap (a block the link missed) is refused, never
written with a hole.

Record layout (all float64 unless said): ``<channel>_t``, ``<channel>_v`` for ``accelerometer`` and
``strain`` (s, V); ``state_t``, ``state_speed_set``, ``state_speed``, ``state_alpha``, ``state_rho`` (s,
m/s, m/s, deg, kg/m^3), ``state_running`` (bool); ``events_json`` (str: a JSON list of ``{"t_s", "kind",
"payload"}``), ``config_toml`` (str: RunInfo's configuration), ``run_info_json`` (str: instrument positions
and the node's aerodynamic model), ``full_scale_v``.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from daq import wire
from tunnel_sim.campaign.options import CampaignError

__all__ = ["NodeLink", "CHANNELS"]

CHANNELS = ("accelerometer", "strain")
"""The sensor channels the clearance plan identifies from (both: the accelerometer alone splits mode 2)."""

_TABLE = {**wire.COMMAND_PARAMS, "run_until": {"until_s": "simulation time to step to, then hold, s"}}


class _Channel:
    def __init__(self) -> None:
        self.t0: list[float] = []
        self.seq: list[int] = []
        self.values: list[np.ndarray] = []
        self.period_s = 0.0
        self.full_scale_v = 0.0


class NodeLink:
    """Commands to a lockstep node and the samples it publishes, as one Zenoh client session.

    Parameters
    ----------
    endpoints : sequence of str
        The node's endpoints (``tcp/127.0.0.1:PORT``).
    rig : str
        The rig's name.
    """

    def __init__(self, endpoints: Sequence[str], rig: str) -> None:
        from daq.wire.session import open_session, zenoh_config

        self.rig = rig
        self.session = open_session(zenoh_config(connect=list(endpoints)))
        self._lock = threading.Lock()
        self._channels = {c: _Channel() for c in CHANNELS}
        self._state: list[tuple[float, float, float, float, float, bool]] = []
        self._events: list[tuple[int, float, str, dict[str, Any]]] = []
        self._run_info: Any = None
        self._subs = [self.session.declare_subscriber(wire.sensor_key(rig, c), self._sensor_handler(c))
                      for c in CHANNELS]
        self._subs.append(self.session.declare_subscriber(wire.state_key(rig), self._on_state))
        self._subs.append(self.session.declare_subscriber(wire.event_key(rig), self._on_event))
        self._subs.append(self.session.declare_subscriber(wire.run_key(rig), self._on_run))

    # ------------------------------------------------------------------ subscribers
    def _sensor_handler(self, name: str):
        def on_block(sample) -> None:
            try:
                m = wire.decode(wire.SensorBlock, bytes(sample.payload))
            except Exception:
                return
            ch = self._channels[name]
            with self._lock:
                ch.t0.append(float(m.t0_s))
                ch.seq.append(int(m.sequence))
                ch.values.append(np.asarray(m.values, dtype=float))
                ch.period_s = float(m.sample_period_s)
                ch.full_scale_v = max(abs(float(m.range_min_v)), abs(float(m.range_max_v)))
        return on_block

    def _on_state(self, sample) -> None:
        try:
            m = wire.decode(wire.TunnelState, bytes(sample.payload))
        except Exception:
            return
        with self._lock:
            self._state.append((float(m.t_s), float(m.speed_set_mps), float(m.speed_mps), float(m.alpha_deg),
                                float(m.air_density_kg_m3), int(m.run_state) == wire.RunState.RUNNING))

    def _on_event(self, sample) -> None:
        try:
            m = wire.decode(wire.Event, bytes(sample.payload))
            payload = json.loads(m.payload_json) if m.payload_json else {}
        except Exception:
            return
        with self._lock:
            self._events.append((int(m.sequence), float(m.t_s), wire.EventKind.name(m.kind),
                                 payload if isinstance(payload, dict) else {}))

    def _on_run(self, sample) -> None:
        try:
            m = wire.decode(wire.RunInfo, bytes(sample.payload))
        except Exception:
            return
        with self._lock:
            if self._run_info is None:
                self._run_info = m

    # ------------------------------------------------------------------ commands
    def command(self, action: str, timeout_s: float = 30.0, **params: float) -> dict[str, Any]:
        """Send one command; its reply's state. Raises :class:`CampaignError` when refused or unanswered."""
        payload = wire.encode_command(action, _TABLE, **params)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            for reply in self.session.get(wire.cmd_key(self.rig), payload=payload, encoding=wire.JSON_ENCODING,
                                          timeout=max(0.1, t_end - time.monotonic())):
                if reply.ok is None:
                    raise CampaignError(f"the node answered {action} with a Zenoh error: "
                                        f"{reply.err.payload.to_string()}")
                doc = wire.decode_reply(reply.ok.payload.to_bytes())
                if not doc["ok"]:
                    raise CampaignError(f"the node refused {action} {params or ''}: {doc['error']}")
                return doc["state"]
            time.sleep(0.1)
        raise CampaignError(f"the node did not answer {action} within {timeout_s:g} s")

    def run_until(self, until_s: float, timeout_s: float = 3600.0, alive=None) -> None:
        """Let the node step to ``until_s`` and wait until it holds there and its samples up to it arrived.

        ``alive()`` (optional) is asked while waiting: a failure message stops the wait (a node that died).
        """
        self.command("run_until", until_s=float(until_s))
        t_end = time.monotonic() + timeout_s
        while True:
            st = self.command("status")
            if st.get("lockstep", {}).get("held") and st["t_s"] >= until_s - 1e-9:
                break
            if st.get("finished"):
                raise CampaignError(f"the node's run ended at {st['t_s']:g} s, before {until_s:g} s")
            failure = alive() if alive is not None else None
            if failure:
                raise CampaignError(failure)
            if time.monotonic() > t_end:
                raise CampaignError(f"the node did not reach {until_s:g} s within {timeout_s:g} s of wall time")
            time.sleep(0.05)
        deadline = time.monotonic() + 30.0
        while not self._received_until(until_s):
            if time.monotonic() > deadline:
                raise CampaignError(f"the samples up to {until_s:g} s did not all arrive at the campaign's link "
                                    f"(last: {self._last_times()})")
            time.sleep(0.02)

    def _last_times(self) -> dict[str, float]:
        with self._lock:
            out = {c: (ch.t0[-1] + ch.period_s * ch.values[-1].size if ch.t0 else 0.0)
                   for c, ch in self._channels.items()}
            out["state"] = self._state[-1][0] if self._state else 0.0
        return out

    def _received_until(self, until_s: float) -> bool:
        last = self._last_times()
        period = max((ch.period_s for ch in self._channels.values()), default=0.0)
        blocks_ok = all(last[c] >= until_s - max(period, 1e-9) * 0.5 for c in CHANNELS)
        return blocks_ok and (until_s <= 0.0 or last["state"] >= until_s - 0.2)

    # ------------------------------------------------------------------ records
    def write_record(self, start_s: float, end_s: float, path: Path) -> dict[str, Any]:
        """Write the samples, states and events of ``[start_s, end_s)`` to ``path`` (see the module docstring).

        Raises
        ------
        CampaignError
            A channel has a sequence gap in the window, or no samples.
        """
        arrays: dict[str, Any] = {}
        with self._lock:
            full_scale = 0.0
            for name, ch in self._channels.items():
                order = np.argsort(np.asarray(ch.seq))
                seq = np.asarray(ch.seq)[order]
                t0 = np.asarray(ch.t0)[order]
                keep = (t0 + ch.period_s * 0.5 >= start_s) & (t0 < end_s - 1e-9)
                if not np.any(keep):
                    raise CampaignError(f"no {name} samples between {start_s:g} and {end_s:g} s at the link")
                seq_k = seq[keep]
                if np.any(np.diff(seq_k) != 1):
                    k = int(np.argmax(np.diff(seq_k) != 1))
                    raise CampaignError(f"the campaign's link missed {name} blocks after sequence {seq_k[k]} "
                                        f"(t = {t0[keep][k]:.2f} s): the dwell cannot be identified")
                values = np.concatenate([ch.values[i] for i in order[keep]])
                n = ch.values[order[keep][0]].size
                times = (t0[keep][:, None] + ch.period_s * np.arange(n)[None, :]).ravel()
                if times.size != values.size:
                    raise CampaignError(f"{name}: blocks of unequal length at the link")
                arrays[f"{name}_t"], arrays[f"{name}_v"] = times, values
                full_scale = max(full_scale, ch.full_scale_v)
            st = np.asarray([s for s in self._state if start_s - 1e-9 <= s[0] < end_s], dtype=float).reshape(-1, 6)
            events = sorted({(e[0], e[1], e[2], json.dumps(e[3], sort_keys=True)) for e in self._events})
            info = self._run_info
        arrays.update(state_t=st[:, 0], state_speed_set=st[:, 1], state_speed=st[:, 2], state_alpha=st[:, 3],
                      state_rho=st[:, 4], state_running=st[:, 5].astype(bool), full_scale_v=np.float64(full_scale))
        arrays["events_json"] = np.array(json.dumps([{"t_s": t, "kind": k, "payload": json.loads(p)}
                                                     for _, t, k, p in events if t < end_s + 1e-9]))
        arrays["config_toml"] = np.array(info.config_toml if info is not None else "")
        run_info = {}
        if info is not None:
            run_info = {"instruments": {i.name: {"x_m": i.x_m, "y_m": i.y_m, "kind": i.kind} for i in info.instruments},
                        "aero_model": json.loads(info.model_summary_json or "{}").get("aero_model"),
                        "description": info.description}
        arrays["run_info_json"] = np.array(json.dumps(run_info))
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, **arrays)
        return {"samples": int(arrays["accelerometer_t"].size), "start_s": start_s, "end_s": end_s}

    def forget_before(self, t_s: float) -> None:
        """Drop the samples that end before ``t_s`` (memory: only the current dwell is needed again)."""
        with self._lock:
            for ch in self._channels.values():
                keep = [i for i, t in enumerate(ch.t0) if t + ch.period_s * ch.values[i].size > t_s]
                ch.t0 = [ch.t0[i] for i in keep]
                ch.seq = [ch.seq[i] for i in keep]
                ch.values = [ch.values[i] for i in keep]
            self._state = [s for s in self._state if s[0] >= t_s - 1.0]

    def close(self) -> None:
        for sub in self._subs:
            try:
                sub.undeclare()
            except Exception:
                pass
        try:
            self.session.close()
        except Exception:
            pass
