""":class:`Tunnel`: one Zenoh session to a rig's node, a method per command, refusals as :class:`Refused`."""

from __future__ import annotations

import time
from typing import Any, Sequence

import zenoh

from daq import wire
from daq.wire.session import DEFAULT_ENDPOINT, open_session, zenoh_config
from tunnel_sim.client.state import RigState, StateError

__all__ = ["NoReply", "Refused", "Tunnel", "TunnelError", "query_node"]


class TunnelError(RuntimeError):
    """Anything that kept a command from getting an ok answer (the message says what)."""


class NoReply(TunnelError):
    """No node answered on ``vwt/<rig>/cmd`` within the timeout (the node is not running or not reachable)."""


class Refused(TunnelError):
    """The node answered ``ok: false``: the command changed nothing.

    Attributes
    ----------
    action : str
        The command sent.
    error : str
        The node's error text, verbatim (``refused: start: interlock emergency_stop: ...``).
    kind : str
        Its class: ``refused`` (range, state, interlock), ``invalid`` (parameters), ``malformed``, ``unknown``
        or ``internal``.
    interlock : str or None
        The interlock that refused it (``emergency_stop``, ``fan_turning``, ``alpha_speed``), else None.
    """

    def __init__(self, action: str, error: str) -> None:
        super().__init__(error)
        self.action, self.error = action, error
        self.kind = error.split(":", 1)[0]
        self.interlock = wire.refusing_interlock(error)


def query_node(session: zenoh.Session, rig: str, payload: bytes, timeout_s: float) -> dict[str, Any] | None:
    """Query ``vwt/<rig>/cmd`` with ``payload``; the decoded reply, or None if none came within ``timeout_s``.

    Retries until a node's queryable is reachable (the connection may still be forming) or the time is up.

    Raises
    ------
    daq.wire.CommandError
        The reply is a Zenoh error or does not follow the command envelope.
    """
    t_end = time.monotonic() + timeout_s
    while True:
        left = t_end - time.monotonic()
        if left <= 0:
            return None
        replies = session.get(wire.cmd_key(rig), payload=payload, encoding=wire.JSON_ENCODING, timeout=left)
        for reply in replies:
            if reply.ok is not None:
                return wire.decode_reply(reply.ok.payload.to_bytes())
            raise wire.CommandError(f"the node answered with a Zenoh error: {reply.err.payload.to_string()}")
        time.sleep(0.1)


class Tunnel:
    """A rig's node, driven from Python.

    Parameters
    ----------
    connect : str or sequence of str
        Zenoh endpoint(s) of the node (default its default, ``tcp/127.0.0.1:7447``).
    rig : str
        Rig name (``vwt/<rig>/cmd``).
    timeout_s : float
        How long a command waits for the node's reply, wall s.
    zenoh_config_file : str, optional
        A Zenoh JSON5 file (access control, TLS: see tunnel_sim/node/README.md).
    session : zenoh.Session, optional
        Use this open session instead (not closed by :meth:`close`).

    Every method returns the node's new :class:`RigState`; a refusal raises :class:`Refused` (with the
    interlock's name when one refused it), no answer :class:`NoReply`.
    """

    def __init__(self, connect: str | Sequence[str] = DEFAULT_ENDPOINT, rig: str = "default", timeout_s: float = 10.0,
                 zenoh_config_file: str | None = None, session: zenoh.Session | None = None) -> None:
        wire.validate_name(rig)
        if not (timeout_s > 0):
            raise ValueError(f"Tunnel: timeout_s must be positive, got {timeout_s!r}")
        self.rig, self.timeout_s = rig, float(timeout_s)
        endpoints = [connect] if isinstance(connect, str) else list(connect)
        self._own = session is None
        self.session = open_session(zenoh_config(connect=endpoints, config_file=zenoh_config_file)) \
            if session is None else session

    # ---------------------------------------------------------------------------------------------- plumbing
    def __enter__(self) -> "Tunnel":
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the session (if this client opened it)."""
        if self._own and self.session is not None:
            self.session.close()
        self.session = None  # type: ignore[assignment]

    def command(self, action: str, **params: float) -> RigState:
        """Send any command of :data:`daq.wire.COMMAND_PARAMS`; the new state.

        Raises
        ------
        Refused
            The node refused it (or the parameters are wrong: checked here first, with the node's words).
        NoReply
            Nobody answered within ``timeout_s``.
        TunnelError
            The reply was not a valid command reply.
        """
        if self.session is None:
            raise TunnelError("this Tunnel is closed")
        try:
            payload = wire.encode_command(action, **params)
        except wire.CommandError as exc:
            kind = "unknown" if str(exc).startswith("unknown action") else "invalid"
            raise Refused(action, f"{kind}: {exc}") from None
        try:
            reply = query_node(self.session, self.rig, payload, self.timeout_s)
        except wire.CommandError as exc:
            raise TunnelError(f"{action}: {exc}") from None
        if reply is None:
            raise NoReply(f"{action}: no reply from {wire.cmd_key(self.rig)} within {self.timeout_s:g} s "
                          "(is the node running and reachable?)")
        if not reply["ok"]:
            raise Refused(action, reply["error"])
        try:
            return RigState.from_reply(reply["state"])
        except StateError as exc:
            raise TunnelError(f"{action}: {exc}") from None

    # ---------------------------------------------------------------------------------------------- commands
    def status(self) -> RigState:
        """The rig's state (changes nothing)."""
        return self.command("status")

    def start(self) -> RigState:
        """Run the tunnel: the fan follows the set point."""
        return self.command("start")

    def stop(self) -> RigState:
        """Fan to zero, set point to zero (or acknowledge a protection alarm)."""
        return self.command("stop")

    def emergency_stop(self) -> RigState:
        """Latch the emergency stop: the fan brakes to zero; motion is refused until :meth:`reset`."""
        return self.command("emergency_stop")

    def reset(self) -> RigState:
        """Clear the emergency-stop latch (once the fan has stopped)."""
        return self.command("reset")

    def set_speed(self, speed_mps: float) -> RigState:
        """Tunnel speed set point, m/s."""
        return self.command("set_speed", speed_mps=speed_mps)

    def set_alpha(self, alpha_deg: float) -> RigState:
        """Root angle of attack, deg (the mount slews to it)."""
        return self.command("set_alpha", alpha_deg=alpha_deg)

    def calibrate_accelerometer(self, amplitude_m: float, frequency_hz: float) -> RigState:
        """Piston calibration of the accelerometer: displacement amplitude (m) at a frequency (Hz); tunnel off."""
        return self.command("calibrate_accelerometer", amplitude_m=amplitude_m, frequency_hz=frequency_hz)

    def calibrate_strain(self, tip_deflection_m: float) -> RigState:
        """Static-load calibration of the strain gauge: the tip held at this deflection, m; tunnel off."""
        return self.command("calibrate_strain", tip_deflection_m=tip_deflection_m)

    def calibrate_end(self) -> RigState:
        """Remove the calibration fixture."""
        return self.command("calibrate_end")

    def end_run(self) -> RigState:
        """End the run (the node then shuts down; every later command gets a refusal)."""
        return self.command("end_run")

    def wait_for(self, predicate, timeout_s: float = 30.0, interval_s: float = 0.1) -> RigState:
        """Poll :meth:`status` until ``predicate(state)`` is true; that state.

        Raises
        ------
        TimeoutError
            ``timeout_s`` (wall s) passed first; the message gives the last state's summary.
        """
        t_end = time.monotonic() + timeout_s
        while True:
            state = self.status()
            if predicate(state):
                return state
            if time.monotonic() >= t_end:
                raise TimeoutError(f"condition not reached within {timeout_s:g} s; last state: {state.summary()}")
            time.sleep(interval_s)
