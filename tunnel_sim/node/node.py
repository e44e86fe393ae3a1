"""The tunnel node: the rig simulation published over Eclipse Zenoh, commanded through a queryable.

A thin shell around :class:`tunnel_sim.rig.simulation.RigSimulation`; the keys, messages and QoS are those of
:mod:`daq.wire` (see its table). One thread does everything, in this order at every block boundary ``k``:

1. apply the scripted commands due at this boundary (:func:`tunnel_sim.node.commands.boundary_index`);
2. apply the commands queued on the ``cmd`` queryable (a FIFO channel, drained without blocking) and reply to
   each (ok with the new state, or the error);
3. publish the events those produced; stop here if the run has ended (``end_run``, ``--duration`` reached, or
   a shutdown request);
4. step one DAQ block; in real-time mode wait until the wall clock reaches the block's end
   (``wall_start + t_{k+1}``), as a DAQ card delivers a block when its last sample is taken; publish the
   sensor blocks, the truth block, the state(s) and the block's events.

A subscriber that stops reading costs that subscriber, never the rig: the data publishers use DROP congestion
control (:data:`DATA_CONGESTION_CONTROL`). Zenoh keeps one transmission queue per link; when the queue towards a
stalled subscriber (about 1 MB, :data:`daq.wire.session.PUBLISHING_QUEUE`) is full, a put drops the message for that
link only, at once, so commands (``emergency_stop`` included) are still applied at the next block boundary, fast mode keeps
its pace, a recorder that keeps up still gets every message and the stalled one sees sequence gaps (which it
flags). With BLOCK, one stalled subscriber held the whole node for Zenoh's ``wait_before_close`` (5 s) per
stall (issue 18, case 3).

Determinism: the simulation sees only the seed, the configuration and (boundary, command) pairs, so fast and
real-time runs with the same script give the same message bytes (the wall clock travels only in the Zenoh
sample timestamps and in RunInfo's ``start_wall_time_ns``/``fast_mode``). Commands arriving over Zenoh act at
the next boundary after their arrival, which depends on the wall clock; each applied command is recorded as an
event with its simulation time, so a run can be reproduced by turning those events into a script.

Lockstep (``lockstep=True``, ``tunnel-sim run --fast --lockstep``): the node steps only while the simulation
time is below a *hold* time, which starts at 0 and is moved on by the node's own action ``run_until``
(``{"action": "run_until", "until_s": T}``, :data:`LOCKSTEP_COMMANDS`); at the hold it waits for commands
(answering them, keeping its liveliness) instead of stepping. A controller that commands the rig only while
it is held (the clearance campaign: fly a dwell, analyse it, choose the next) thus has every command applied
at the boundary it chose, whatever the wall clock did, and the run stays as reproducible as a scripted one.
``run_until`` is recorded as a ``command`` event like the others; without ``lockstep`` it is refused.

Real-time bookkeeping: a block is *late* when its computation ends after its wall deadline (lateness = that
delay, s) and an *overrun* is a late block; the schedule is not shifted (a late node catches up if it can). The
``status`` reply carries ``clock`` with the block count, overruns and the lateness distribution.
"""

from __future__ import annotations

import math
import platform
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import zenoh

from daq import wire

from daq.wire import strict_json
from daq.wire.session import declare_data_publisher
from tunnel_sim.config_toml import dump_toml
from tunnel_sim.node.commands import ScriptCommand, boundary_index, dispatch
from tunnel_sim.rig.blocks import BlockOutput, EventData, SensorBlockData, StateData, TruthBlockData
from tunnel_sim.rig.simulation import RigSimulation

__all__ = [
    "LOCKSTEP_COMMANDS",
    "ClockStats",
    "DATA_CONGESTION_CONTROL",
    "RigInUse",
    "TunnelNode",
    "rig_holders",
    "wait_for_connection",
    "WITHHELD_KEYS",
    "published_config_toml",
    "sensor_message",
    "truth_message",
    "state_message",
    "event_message",
    "check_rig_free",
]


LOCKSTEP_COMMANDS: dict[str, dict[str, str]] = {
    "run_until": {"until_s": "simulation time to step to, then hold (lockstep nodes only), s"},
}
"""The node's own actions beside :data:`daq.wire.COMMAND_PARAMS` (the clock of a lockstep node)."""


def sensor_message(rig: str, run_id: str, b: SensorBlockData, range_v: float, resolution_v: float, bits: int):
    """:data:`daq.wire.SensorBlock` of one channel block."""
    # .tolist(): protobuf fills a repeated field from a list of floats ~6x faster than from a numpy array
    # (which it converts element by element through numpy scalars); the bytes are the same.
    return wire.SensorBlock(rig=rig, channel=b.channel, run_id=run_id, sequence=b.sequence, t0_s=b.t0_s,
                            sample_period_s=b.sample_period_s, values=b.volts.tolist(), unit="V", range_min_v=-range_v,
                            range_max_v=range_v, resolution_v=resolution_v, bits=bits)


def truth_message(rig: str, run_id: str, t: TruthBlockData):
    """:data:`daq.wire.TruthBlock` (q row-major (m, n))."""
    return wire.TruthBlock(rig=rig, run_id=run_id, sequence=t.sequence, t0_s=t.t0_s, sample_period_s=t.sample_period_s,
                           n_modes=t.q_modal.shape[1], q_modal=t.q_modal.ravel().tolist(),
                           tip_deflection_m=t.tip_deflection_m.tolist(), speed_mps=t.speed_mps.tolist())


def state_message(rig: str, run_id: str, s: StateData):
    """:data:`daq.wire.TunnelState`."""
    return wire.TunnelState(rig=rig, run_id=run_id, sequence=s.sequence, t_s=s.t_s, speed_set_mps=s.speed_set_mps,
                            speed_mps=s.speed_mps, alpha_deg=s.alpha_deg, air_density_kg_m3=s.air_density_kg_m3,
                            turbulence_intensity=s.turbulence_intensity,
                            turbulence_length_scale_m=s.turbulence_length_scale_m,
                            run_state=wire.RunState.value(s.run_state), segment_id=s.segment_id,
                            turbulence_spectrum=s.turbulence_spectrum, estop_latched=s.estop_latched,
                            estop_cause=s.estop_cause)


def event_message(rig: str, run_id: str, e: EventData):
    """:data:`daq.wire.Event` (payload as compact, key-sorted JSON)."""
    return wire.Event(rig=rig, run_id=run_id, sequence=e.sequence, t_s=e.t_s, kind=wire.EventKind.value(e.kind),
                      text=e.text, payload_json=strict_json.dumps(e.payload, sort_keys=True, separators=(",", ":"),
                                                           default=_json_default))


DATA_CONGESTION_CONTROL = zenoh.CongestionControl.DROP
"""Congestion control of every data publisher of the node (see the module docstring)."""


WITHHELD_KEYS = {"instruments.accelerometer": ("sensitivity_v_per_mps",)}
"""Configuration values the lab did not know, left out of RunInfo's ``config_toml`` (the analysis calibrates)."""


def published_config_toml(cfg) -> str:
    """The configuration as TOML for RunInfo, with :data:`WITHHELD_KEYS` replaced by a comment.

    Loading it back gives the configuration with the defaults for the withheld values.
    """
    out, table = [], ""
    for line in dump_toml(cfg).splitlines():
        stripped = line.strip()
        if stripped.startswith("[") and stripped.endswith("]"):
            table = stripped[1:-1]
        key = stripped.split("=", 1)[0].strip() if "=" in stripped else ""
        if key in WITHHELD_KEYS.get(table, ()):
            out.append(f"# {key} withheld: the rig's true value is not published (calibrate with the piston)")
            continue
        out.append(line)
    return "\n".join(out) + "\n"


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON-serialisable: {obj!r}")


class RigInUse(RuntimeError):
    """The rig's liveliness token is already held by another node (the message names it and what to do)."""


def rig_holders(session: zenoh.Session, rig: str, timeout_s: float = 2.0) -> list[str]:
    """Names of the nodes whose liveliness token ``vwt/<rig>/alive/<node>`` is declared, as this session sees it.

    Parameters
    ----------
    session : zenoh.Session
    rig : str
    timeout_s : float
        Bound on the liveliness query, wall s (it ends as soon as every reachable peer has answered).
    """
    names = set()
    for reply in session.liveliness().get(wire.alive_key_expr(rig), timeout=timeout_s):
        if reply.ok is not None:
            names.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    return sorted(names)


def wait_for_connection(session: zenoh.Session, timeout_s: float) -> bool:
    """Wait (wall s) until the session is connected to at least one peer or router; True if it is.

    A peer that was told to connect opens before the connection is made; a liveliness query sent before then
    sees nobody. Call this before :func:`rig_holders` when the session has connect endpoints.
    """
    t_end = time.monotonic() + timeout_s
    while True:
        if list(session.info.peers_zid()) or list(session.info.routers_zid()):
            return True
        if time.monotonic() >= t_end:
            return False
        time.sleep(0.02)


def check_rig_free(session: zenoh.Session, rig: str, node_name: str, allow_other_nodes: bool,
                   timeout_s: float = 2.0) -> None:
    """Raise :class:`RigInUse` if the rig is held: by any node, or (``allow_other_nodes``) by ``node_name``."""
    holders = rig_holders(session, rig, timeout_s)
    if node_name in holders:
        raise RigInUse(f"rig {rig!r} is already held by a node named {node_name!r} (liveliness token "
                       f"{wire.alive_key(rig, node_name)}); stop it, or give this node another --node NAME")
    if holders and not allow_other_nodes:
        raise RigInUse(f"rig {rig!r} is already held by node {', '.join(map(repr, holders))} (liveliness token "
                       f"{wire.alive_key_expr(rig)}); stop it, use another --rig, or give this node an explicit "
                       f"identity with --node NAME")


@dataclass
class ClockStats:
    """Real-time pacing statistics (lateness of each block's computation against its wall deadline, s)."""

    blocks: int = 0
    overruns: int = 0
    lateness_s: list[float] = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)

    def record(self, lateness_s: float, compute_s: float) -> None:
        self.blocks += 1
        if lateness_s > 0.0:
            self.overruns += 1
        self.lateness_s.append(max(0.0, lateness_s))
        self.compute_s.append(compute_s)

    def summary(self) -> dict[str, Any]:
        """Block count, overruns, lateness percentiles (ms) and the mean compute/block time ratio."""
        late = np.asarray(self.lateness_s) * 1e3
        comp = np.asarray(self.compute_s)
        pct = {f"lateness_p{p}_ms": float(np.percentile(late, p)) if late.size else 0.0 for p in (50, 95, 99)}
        return {"blocks": self.blocks, "overruns": self.overruns, **pct,
                "lateness_max_ms": float(late.max()) if late.size else 0.0,
                "compute_s_mean": float(comp.mean()) if comp.size else 0.0}


class TunnelNode:
    """The rig on a Zenoh session.

    Parameters
    ----------
    session : zenoh.Session
        Open session (:func:`daq.wire.session.open_session`).
    sim : RigSimulation
        The simulation (fresh: block 0, its run-start event pending).
    rig : str
        Rig name (``vwt/<rig>/...``).
    node_name : str
        Node name (liveliness token ``vwt/<rig>/alive/<node>``).
    fast : bool
        Fast mode (as fast as possible) instead of real time.
    duration_s : float, optional
        End the run (``end_run``) when the simulation reaches this time, s.
    script : list of ScriptCommand, optional
        Scripted commands (applied at their block boundary).
    run_id : str, optional
        Run id (default: a fresh uuid4 hex; pass one to reproduce a run's bytes).
    wait_subscriber_s : float
        Before publishing, wait up to this long (wall s) for a subscriber on every DAQ-bound key.
    keep_sent : bool
        Keep every published (key, bytes) in :attr:`sent` (tests).
    allow_other_nodes : bool
        Start even if another node (another name) holds the rig's liveliness token: the node was given an
        explicit identity (``--node``). A node whose own token ``vwt/<rig>/alive/<node>`` is held never starts.
    lockstep : bool
        Step only up to the hold time set by ``run_until`` (starts at 0 s); see the module docstring.

    Raises
    ------
    RigInUse
        The rig is held (see ``allow_other_nodes``); checked with a liveliness query before anything is declared.
    """

    def __init__(self, session: zenoh.Session, sim: RigSimulation, rig: str = "default", node_name: str = "tunnel",
                 fast: bool = False, duration_s: float | None = None, script: list[ScriptCommand] | None = None,
                 run_id: str | None = None, wait_subscriber_s: float = 0.0, keep_sent: bool = False,
                 allow_other_nodes: bool = False, lockstep: bool = False) -> None:
        wire.validate_name(rig)
        wire.validate_name(node_name, "node")
        check_rig_free(session, rig, node_name, allow_other_nodes)
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"node: duration must be a positive number of seconds, got {duration_s!r}")
        self.session, self.sim, self.rig, self.node_name = session, sim, rig, node_name
        self.fast = bool(fast)
        self.duration_s = duration_s
        self.run_id = uuid.uuid4().hex if run_id is None else wire.validate_name(run_id, "run id")
        self.script = sorted(script or [], key=lambda c: c.t_s)
        self._script_pos = 0
        self.wait_subscriber_s = float(wait_subscriber_s)
        self.keep_sent = keep_sent
        self.sent: list[tuple[str, bytes]] = []
        self.clock = ClockStats()
        self.stop_requested = threading.Event()
        daq = sim.cfg.instruments.daq
        self._range_v, self._bits = daq.range_v, daq.bits
        self._lsb = 2.0 * daq.range_v / float(2**daq.bits)
        s = session
        cc = DATA_CONGESTION_CONTROL
        self.sensor_pubs = {c: declare_data_publisher(s, wire.sensor_key(rig, c), wire.SensorBlock, cc) for c in wire.SENSOR_NAMES}
        self.truth_pub = declare_data_publisher(s, wire.truth_key(rig), wire.TruthBlock, cc)
        self.state_pub = declare_data_publisher(s, wire.state_key(rig), wire.TunnelState, cc)
        self.event_pub = declare_data_publisher(s, wire.event_key(rig), wire.Event, cc)
        self.run_pub = declare_data_publisher(s, wire.run_key(rig), wire.RunInfo, cc)
        self.run_info = self._run_info()
        self.run_info_bytes = self.run_info.SerializeToString()
        self.cmd_queryable = s.declare_queryable(wire.cmd_key(rig))
        self.run_queryable = s.declare_queryable(wire.run_key(rig), self._on_run_query)
        self.token = s.liveliness().declare_token(wire.alive_key(rig, node_name))
        self.commands_applied = 0
        self.lockstep = bool(lockstep)
        self.hold_until_s = 0.0

    # ------------------------------------------------------------------ run info
    def _run_info(self):
        sim = self.sim
        inst = [wire.InstrumentInfo(**i) for i in sim.instruments()]
        return wire.RunInfo(
            rig=self.rig, run_id=self.run_id, node=self.node_name,
            description=f"tunnel_sim.node ({sim.aero_model} model) on {platform.node()} python {platform.python_version()}",
            config_toml=published_config_toml(sim.cfg), frequencies_hz=[float(f) for f in sim.setup.structure.frequencies_hz],
            n_modes=sim.n_modes, instruments=inst, seed=sim.seed, fast_mode=self.fast,
            schema_version=wire.SCHEMA_VERSION, start_wall_time_ns=time.time_ns(),
            model_summary_json=strict_json.dumps(sim.model_summary(), sort_keys=True))

    def _on_run_query(self, query: zenoh.Query) -> None:
        query.reply(wire.run_key(self.rig), self.run_info_bytes, encoding=wire.encoding_for(wire.RunInfo),
                    timestamp=self.session.new_timestamp())

    # ------------------------------------------------------------------ publishing
    def _put(self, pub: zenoh.Publisher, msg) -> None:
        data = msg.SerializeToString()
        pub.put(data, timestamp=self.session.new_timestamp())
        if self.keep_sent:
            self.sent.append((str(pub.key_expr), data))

    def _publish_events(self, events: list[EventData]) -> None:
        for e in events:
            self._put(self.event_pub, event_message(self.rig, self.run_id, e))

    def _publish_block(self, out: BlockOutput) -> None:
        for b in out.sensors:
            self._put(self.sensor_pubs[b.channel], sensor_message(self.rig, self.run_id, b, self._range_v, self._lsb, self._bits))
        self._put(self.truth_pub, truth_message(self.rig, self.run_id, out.truth))
        for st in out.states:
            self._put(self.state_pub, state_message(self.rig, self.run_id, st))
        self._publish_events(out.events)

    def _data_publishers(self) -> list[zenoh.Publisher]:
        return [*self.sensor_pubs.values(), self.truth_pub, self.state_pub, self.event_pub, self.run_pub]

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait (wall s) until every DAQ-bound publisher has a matching subscriber; True if they all did."""
        t_end = time.monotonic() + timeout_s
        while True:
            if all(p.matching_status.matching for p in self._data_publishers()):
                return True
            if time.monotonic() >= t_end:
                return False
            time.sleep(0.01)

    # ------------------------------------------------------------------ commands
    def clock_summary(self) -> dict[str, Any]:
        """The ``clock`` entry of status replies."""
        return {"mode": "fast" if self.fast else "real_time", **self.clock.summary()}

    def _apply_due_commands(self) -> None:
        sim = self.sim
        k = sim.block_index
        while self._script_pos < len(self.script):
            c = self.script[self._script_pos]
            if boundary_index(c.t_s, sim.block_duration_s) > k:
                break
            self._script_pos += 1
            payload = wire.encode_command(c.action, **c.params)
            dispatch(sim, payload)
            self.commands_applied += 1
        while True:
            query = self.cmd_queryable.try_recv()
            if query is None:
                break
            self._answer(query)

    def _answer(self, query: zenoh.Query) -> None:
        try:
            payload = query.payload.to_bytes() if query.payload is not None else None
            if self.sim.finished:
                reply = wire.encode_reply_error("refused: the run has ended (end_run); the node is shutting down")
            elif (until := self._run_until_of(payload)) is not None:
                reply = self._run_until(until)
                self.commands_applied += 1
            else:
                extra = {"clock": self.clock_summary(), "run_id": self.run_id}
                if self.lockstep:
                    extra["lockstep"] = {"hold_until_s": self.hold_until_s, "held": self._held()}
                reply, _ = dispatch(self.sim, payload, extra)
                self.commands_applied += 1
            query.reply(wire.cmd_key(self.rig), reply, encoding=wire.JSON_ENCODING)
        finally:
            query.drop()

    def _run_until_of(self, payload: bytes | None) -> float | str | None:
        """``until_s`` of a ``run_until`` payload, an error text if it is a malformed one, None for any other."""
        if not payload or b"run_until" not in payload:
            return None
        try:
            action, params = wire.decode_command(payload, LOCKSTEP_COMMANDS)
        except wire.CommandError as exc:
            return "invalid: " + str(exc)[:200] if "unknown action" not in str(exc) else None
        return params["until_s"] if action == "run_until" else None

    def _run_until(self, until: float | str) -> bytes:
        """Apply ``run_until``: move the hold on (lockstep only), record it as a command event."""
        sim = self.sim
        if isinstance(until, str):
            error = until
        elif not self.lockstep:
            error = "refused: run_until needs a lockstep node (tunnel-sim run --lockstep)"
        elif until < sim.time_s - 1e-9:
            error = f"refused: run_until {until:g} s is before the simulation time {sim.time_s:g} s"
        else:
            self.hold_until_s = float(until)
            sim.emit("command", f"run_until until_s={until:g}",
                     {"action": "run_until", "params": {"until_s": float(until)}, "ok": True})
            return wire.encode_reply_ok(self._lockstep_state())
        sim.emit("command", f"run_until refused: {error}", {"action": "run_until", "ok": False, "error": error})
        return wire.encode_reply_error(error)

    def _lockstep_state(self) -> dict[str, Any]:
        """The clock facts of a ``run_until`` reply: simulation time, hold time, whether the node is held."""
        t = self.sim.time_s
        return {"t_s": t, "hold_until_s": self.hold_until_s, "held": self._held(), "run_id": self.run_id,
                "run_state": self.sim.run_state}

    def _held(self) -> bool:
        """A lockstep node at (or past) its hold time."""
        return self.lockstep and self.sim.time_s >= self.hold_until_s - 1e-9

    def _wait_for_command(self, poll_s: float = 0.002) -> None:
        """Held: answer the queued commands, or wait ``poll_s`` (wall s) if there is none."""
        query = self.cmd_queryable.try_recv()
        if query is None:
            time.sleep(poll_s)
            return
        self._answer(query)

    # ------------------------------------------------------------------ main loop
    def run(self, on_block: Callable[[BlockOutput], None] | None = None) -> dict[str, Any]:
        """Run until ``end_run``, the duration, or :attr:`stop_requested`; returns a summary.

        Parameters
        ----------
        on_block : callable, optional
            Called with every block's output after it is published (benchmarks, progress).
        """
        sim = self.sim
        sim.warm_up()
        if self.wait_subscriber_s > 0.0:
            self.wait_for_subscribers(self.wait_subscriber_s)
        self._put(self.run_pub, self.run_info)
        wall0 = time.monotonic()
        t_wall_start = time.perf_counter()
        # the turbulence's next FFT page is computed on a second thread while the block marches (the same
        # field bit for bit; the march releases the GIL)
        pages = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"{self.rig}-turbulence-pages")
        sim.prefetch_turbulence_with(pages)
        try:
            while True:
                self._apply_due_commands()
                if not sim.finished:
                    if self.stop_requested.is_set():
                        sim.end_run()
                    elif self.duration_s is not None and sim.time_s >= self.duration_s - 1e-9:
                        sim.end_run()
                self._publish_events(sim.take_events())
                if sim.finished:
                    break
                if self._held():
                    if self.stop_requested.is_set():
                        sim.end_run()
                    else:
                        self._wait_for_command()
                    continue
                c0 = time.perf_counter()
                out = sim.step_block()
                compute = time.perf_counter() - c0
                if not self.fast:
                    deadline = wall0 + sim.time_s
                    now = time.monotonic()
                    self.clock.record(now - deadline, compute)
                    if now < deadline:
                        self._sleep_until(deadline)
                else:
                    self.clock.record(0.0, compute)
                self._publish_block(out)
                if on_block is not None:
                    on_block(out)
            # Answer what is still queued: the run has ended.
            while (query := self.cmd_queryable.try_recv()) is not None:
                self._answer(query)
        finally:
            elapsed = time.perf_counter() - t_wall_start
            sim.prefetch_turbulence_with(None)
            pages.shutdown(wait=True, cancel_futures=True)
        return {"run_id": self.run_id, "blocks": sim.block_index, "sim_time_s": sim.time_s, "wall_time_s": elapsed,
                "real_time_factor": sim.time_s / elapsed if elapsed > 0 else float("inf"), "clock": self.clock_summary(),
                "commands": self.commands_applied}

    def _sleep_until(self, deadline: float) -> None:
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0 or self.stop_requested.is_set():
                return
            time.sleep(min(left, 0.05))

    def close(self) -> None:
        """Undeclare everything (the session stays open)."""
        self.token.undeclare()
        self.cmd_queryable.undeclare()
        self.run_queryable.undeclare()
        for pub in self._data_publishers():
            pub.undeclare()
