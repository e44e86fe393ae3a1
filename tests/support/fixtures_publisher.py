"""TEST FIXTURE (not the tunnel node): publishes wire-schema messages the way the node will.

It exists so the DAQ can be tested end-to-end through real Zenoh sessions before (and independently of)
the real tunnel node: sequence-numbered protobuf blocks from :mod:`daq.wire`, DAQ-bound publishers with
``CongestionControl.BLOCK`` (:func:`daq.wire.session.declare_data_publisher`), RunInfo published at run start and
served by a queryable, a liveliness token, events for run start/calibration/run end. The signals are
synthetic (sines, quantised like a 16-bit digitiser), chosen so a test can recompute every sample.

Every message it publishes is kept in :attr:`FixturePublisher.sent` (key, bytes, wall time), so tests
compare the recording with exactly what went over the wire.

Run as a script for subprocess tests::

    python tests/support/fixtures_publisher.py --listen tcp/127.0.0.1:7447 --blocks 50 --period 0.02
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import uuid
from dataclasses import dataclass, field

import numpy as np
import zenoh

from daq import wire
from daq.wire.session import declare_data_publisher, open_session, zenoh_config

SAMPLE_RATE_HZ = 2000.0
BLOCK_SAMPLES = 200  # 0.1 s blocks, as the default rig
TRUTH_RATE_HZ = 200.0
N_MODES = 10
RANGE_V = 10.0
BITS = 16
SENSOR_FREQ_HZ = {"accelerometer": 31.0, "strain": 7.0}
SENSOR_AMP_V = {"accelerometer": 0.8, "strain": 2.5}


def quantise_v(x_v: np.ndarray) -> np.ndarray:
    """Clip to +/- RANGE_V and round to the 16-bit LSB, float32 (as the digitiser publishes)."""
    lsb = 2 * RANGE_V / 2**BITS
    return (np.round(np.clip(x_v, -RANGE_V, RANGE_V - lsb) / lsb) * lsb).astype(np.float32)


def sensor_values_v(channel: str, t_s: np.ndarray) -> np.ndarray:
    """The fixture's synthetic sensor signal at times ``t_s`` (s), volts, digitised."""
    return quantise_v(SENSOR_AMP_V[channel] * np.sin(2 * np.pi * SENSOR_FREQ_HZ[channel] * t_s))


def truth_q_modal(t_s: np.ndarray) -> np.ndarray:
    """Synthetic modal coordinates (n, N_MODES), m sqrt(kg): mode o oscillates at (o+1) Hz, amplitude 1e-3/(o+1)."""
    o = np.arange(N_MODES)
    return 1e-3 / (o + 1) * np.sin(2 * np.pi * (o + 1) * t_s[:, None])


def block_messages(rig: str, run_id: str, k: int) -> list[tuple[str, object]]:
    """The messages of block ``k`` (0.1 s) of the synthetic run: (key, message) per sensor, truth, state."""
    t0 = k * BLOCK_SAMPLES / SAMPLE_RATE_HZ
    t = t0 + np.arange(BLOCK_SAMPLES) / SAMPLE_RATE_HZ
    out: list[tuple[str, object]] = []
    for c in wire.SENSOR_NAMES:
        out.append((wire.sensor_key(rig, c), wire.SensorBlock(
            rig=rig, channel=c, run_id=run_id, sequence=k, t0_s=t0, sample_period_s=1 / SAMPLE_RATE_HZ,
            values=sensor_values_v(c, t), unit="V", range_min_v=-RANGE_V, range_max_v=RANGE_V,
            resolution_v=2 * RANGE_V / 2**BITS, bits=BITS)))
    n_truth = int(round(BLOCK_SAMPLES / SAMPLE_RATE_HZ * TRUTH_RATE_HZ))
    tt = t0 + np.arange(n_truth) / TRUTH_RATE_HZ
    q = truth_q_modal(tt)
    out.append((wire.truth_key(rig), wire.TruthBlock(
        rig=rig, run_id=run_id, sequence=k, t0_s=t0, sample_period_s=1 / TRUTH_RATE_HZ, n_modes=N_MODES,
        q_modal=q.ravel(), tip_deflection_m=q.sum(axis=1), speed_mps=np.full(n_truth, 40.0))))
    out.append((wire.state_key(rig), wire.TunnelState(
        rig=rig, run_id=run_id, sequence=k, t_s=t0, speed_set_mps=40.0, speed_mps=40.0 - np.exp(-t0),
        alpha_deg=1.0, air_density_kg_m3=1.225, turbulence_intensity=0.005, turbulence_length_scale_m=0.5,
        run_state=wire.RunState.RUNNING, segment_id=1, turbulence_spectrum="dryden")))
    return out


@dataclass
class Sent:
    key: str
    payload: bytes
    wall_time_s: float


@dataclass
class FixturePublisher:
    """Publishes one run of a synthetic rig on an open session.

    Parameters
    ----------
    session : zenoh.Session
    rig : str
    node : str
        Node name (liveliness token ``vwt/<rig>/alive/<node>``).
    run_id : str, optional
        Defaults to a fresh uuid4 hex (a restart gets a new one).
    """

    session: zenoh.Session
    rig: str = "default"
    node: str = "fixture"
    run_id: str = field(default_factory=lambda: uuid.uuid4().hex)
    sent: list[Sent] = field(default_factory=list)

    def __post_init__(self) -> None:
        s, rig = self.session, self.rig
        self.sensor_pubs = {c: declare_data_publisher(s, wire.sensor_key(rig, c), wire.SensorBlock) for c in wire.SENSOR_NAMES}
        self.truth_pub = declare_data_publisher(s, wire.truth_key(rig), wire.TruthBlock)
        self.state_pub = declare_data_publisher(s, wire.state_key(rig), wire.TunnelState)
        self.event_pub = declare_data_publisher(s, wire.event_key(rig), wire.Event)
        self.run_pub = declare_data_publisher(s, wire.run_key(rig), wire.RunInfo)
        self.block_index = 0
        self.event_seq = 0
        self.run_info = wire.RunInfo(
            rig=rig, run_id=self.run_id, node=self.node, description="tests/support/fixtures_publisher.py (synthetic)",
            config_toml="[instruments.daq]\nsample_rate_hz = 2000.0\n", frequencies_hz=[float(o + 1) for o in range(N_MODES)],
            n_modes=N_MODES, seed=1, fast_mode=True, schema_version=wire.SCHEMA_VERSION,
            start_wall_time_ns=time.time_ns(),
            instruments=[wire.InstrumentInfo(name=c, kind=c, x_m=0.3, y_m=0.2, unit="V", sample_rate_hz=SAMPLE_RATE_HZ)
                         for c in wire.SENSOR_NAMES],
        )
        self.run_info_bytes = self.run_info.SerializeToString()
        self.queryable = s.declare_queryable(wire.run_key(rig), self._on_query)
        self.token = s.liveliness().declare_token(wire.alive_key(rig, self.node))

    def publishers(self) -> list[zenoh.Publisher]:
        """Every DAQ-bound publisher of the fixture."""
        return [*self.sensor_pubs.values(), self.truth_pub, self.state_pub, self.event_pub, self.run_pub]

    def wait_recorder(self, timeout_s: float = 10.0) -> bool:
        """Wait until a subscriber matches every publisher (a recorder is listening); True if so."""
        return all(wait_matching(p, timeout_s) for p in self.publishers())

    def _on_query(self, query: zenoh.Query) -> None:
        query.reply(wire.run_key(self.rig), self.run_info_bytes, encoding=wire.encoding_for(wire.RunInfo),
                    timestamp=self.session.new_timestamp())

    def _put(self, pub: zenoh.Publisher, msg) -> None:
        data = msg.SerializeToString()
        pub.put(data, timestamp=self.session.new_timestamp())
        self.sent.append(Sent(str(pub.key_expr), data, time.time()))

    def put_message(self, key: str, msg) -> None:
        """Publish any message on one of the fixture's data keys (a node that publishes something odd)."""
        pubs = {str(p.key_expr): p for p in self.publishers()}
        self._put(pubs[key], msg)

    def event(self, kind: int, text: str, t_s: float, payload: dict | None = None) -> None:
        self._put(self.event_pub, wire.Event(rig=self.rig, run_id=self.run_id, sequence=self.event_seq, t_s=t_s,
                                             kind=kind, text=text, payload_json=json.dumps(payload or {})))
        self.event_seq += 1

    def begin(self) -> None:
        """Publish RunInfo and the run_start event."""
        self._put(self.run_pub, self.run_info)
        self.event(wire.EventKind.RUN_START, "run started", 0.0)

    def publish_block(self) -> None:
        """Publish 0.1 s of data: one block per sensor, one truth block (20 samples), one state."""
        pubs = {**{wire.sensor_key(self.rig, c): p for c, p in self.sensor_pubs.items()},
                wire.truth_key(self.rig): self.truth_pub, wire.state_key(self.rig): self.state_pub}
        for key, msg in block_messages(self.rig, self.run_id, self.block_index):
            self._put(pubs[key], msg)
        self.block_index += 1

    def end(self) -> None:
        """Publish the run_end event."""
        self.event(wire.EventKind.RUN_END, "run ended", self.block_index * BLOCK_SAMPLES / SAMPLE_RATE_HZ)

    def close(self) -> None:
        self.token.undeclare()
        self.queryable.undeclare()
        for pub in self.publishers():
            pub.undeclare()


class Forger:
    """TEST FIXTURE: a stranger on the same Zenoh network that publishes on a rig's data keys.

    Its own session (so its samples carry its own session id), plain publishers declared per key on first
    use, each ``put`` timestamped by that session, like any well-behaved Zenoh peer.
    """

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self._pubs: dict[str, zenoh.Publisher] = {}

    def publisher(self, key: str) -> zenoh.Publisher:
        pub = self._pubs.get(key)
        if pub is None:
            pub = self._pubs[key] = self.session.declare_publisher(
                key, encoding=zenoh.Encoding(wire.encoding_for(wire.message_class_for_key(key))),
                congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE)
        return pub

    def wait_recorder(self, key: str, timeout_s: float = 10.0) -> bool:
        """Wait until a subscriber (the recorder) matches the forger's publisher of ``key``."""
        return wait_matching(self.publisher(key), timeout_s)

    def put(self, key: str, msg) -> None:
        self.publisher(key).put(msg.SerializeToString(), timestamp=self.session.new_timestamp())

    def close(self) -> None:
        for pub in self._pubs.values():
            pub.undeclare()
        self._pubs.clear()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="TEST FIXTURE publisher of synthetic wire-schema blocks")
    p.add_argument("--listen", action="append", default=None)
    p.add_argument("--connect", action="append", default=None)
    p.add_argument("--rig", default="default")
    p.add_argument("--blocks", type=int, default=50)
    p.add_argument("--period", type=float, default=0.0, help="wall seconds between blocks (0: as fast as possible)")
    p.add_argument("--no-end", action="store_true", help="do not publish run_end")
    p.add_argument("--wait-subscriber", type=float, default=5.0)
    p.add_argument("--wait-gone", type=float, default=10.0,
                   help="before closing, wait up to this long (wall s) for the recorder to leave (it stops on run_end)")
    a = p.parse_args(argv)
    session = open_session(zenoh_config(listen=a.listen, connect=a.connect))
    pub = FixturePublisher(session, rig=a.rig)
    pub.wait_recorder(a.wait_subscriber)
    pub.begin()
    for _ in range(a.blocks):
        pub.publish_block()
        if a.period:
            time.sleep(a.period)
    if not a.no_end:
        pub.end()
    print(json.dumps({"run_id": pub.run_id, "blocks": pub.block_index}), flush=True)
    # Closing the session may drop what is still in flight: close once the recorder has gone (it has had
    # everything; a recorder stops on run_end), not after a fixed linger.
    wait_unmatched(pub.event_pub, a.wait_gone)
    pub.close()
    session.close()
    return 0



# ------------------------------------------------------------------------------------------------ helpers
def free_tcp_endpoint() -> str:
    """A ``tcp/127.0.0.1:<port>`` endpoint on a port that was free a moment ago."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def wait_matching(publisher: zenoh.Publisher, timeout_s: float = 10.0, matching: bool = True) -> bool:
    """Wait until a subscriber matches ``publisher`` (``matching=False``: until none does); True if so within
    ``timeout_s``."""
    t_end = time.monotonic() + timeout_s
    while True:
        if publisher.matching_status.matching == matching:
            return True
        if time.monotonic() >= t_end:
            return False
        time.sleep(0.01)


def wait_unmatched(publisher: zenoh.Publisher, timeout_s: float = 10.0) -> bool:
    """Wait until no subscriber matches ``publisher`` (the recorder has gone); True if so within ``timeout_s``."""
    return wait_matching(publisher, timeout_s, matching=False)


if __name__ == "__main__":
    sys.exit(main())
