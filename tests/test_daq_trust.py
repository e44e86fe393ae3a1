"""Trust boundaries of the recorder (issue 18, cases 5, 6 and the recorder's part of 9), end to end.

Real Zenoh sessions on loopback: the recorder listens on a free port, the node (the fixture publisher) and a
stranger (:class:`support.fixtures_publisher.Forger`, its own session) connect to it. The stranger forges what
the issue lists: a RUN_END with the real run id, a sample with a new run id, sensor blocks with future
sequence numbers, blocks with t0_s = inf / 1e20 / NaN or going back in time, an event with deeply nested JSON.
The recorder must keep the node's run exactly as the node published it, record the rest apart (foreign or
rejected, with the reason), and still finish the file; the reader must skip what is invalid with a warning.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import support.fixtures_publisher as fx
from daq import wire
from daq.recording.reader import load_recording
from daq.recorder.recorder import Recorder, RecorderError, RecorderOptions, segment_path
from daq.wire.session import open_session, zenoh_config
from support.waiting import PipeLines, wait_until

pytestmark = pytest.mark.e2e

STRAIN = wire.sensor_key("default", "strain")
EVENT = wire.event_key("default")


@pytest.fixture
def endpoint():
    return fx.free_tcp_endpoint()


@pytest.fixture
def rec_session(endpoint):
    s = open_session(zenoh_config(listen=[endpoint]))
    yield s
    s.close()


@pytest.fixture
def node_session(endpoint, rec_session):
    s = open_session(zenoh_config(connect=[endpoint]))
    yield s
    if not s.is_closed():
        s.close()


@pytest.fixture
def forger(endpoint, rec_session):
    s = open_session(zenoh_config(connect=[endpoint]))
    f = fx.Forger(s)
    yield f
    f.close()
    s.close()


def _quiet(_line: str) -> None:
    pass


def _processed(rec: Recorder) -> int:
    """Messages the recorder has dealt with so far: recorded, rejected or recorded apart as foreign."""
    s = rec.summary()
    return sum(s.messages.values()) + sum(s.rejected.values()) + sum(getattr(s, "foreign", {}).values())


def _wait_processed(rec: Recorder, n: int) -> None:
    wait_until(lambda: _processed(rec) >= n, describe=f"the recorder to have handled {n} messages",
               value=lambda: _processed(rec))


def _quarantined(path: Path, topic: str) -> list:
    """The Quarantined messages on ``topic`` (vwt/<rig>/foreign or /rejected) of a file."""
    with open(path, "rb") as f:
        return [wire.Quarantined.FromString(m.data) for _s, c, m in make_reader(f).iter_messages()
                if c.topic == topic]


def _start(out: Path, rec_session, node_session, **options) -> tuple[Recorder, fx.FixturePublisher]:
    rec = Recorder(rec_session, RecorderOptions(out=out, **options), log=_quiet)
    rec.start()
    node = fx.FixturePublisher(node_session, node="tunnel")
    assert node.wait_recorder()
    node.begin()
    return rec, node


def _assert_exact_run(out: Path, node: fx.FixturePublisher, n_blocks: int) -> None:
    """The recording holds the node's run exactly as the node published it, and nothing else in its channels."""
    recording = load_recording(out)
    assert [r.run_id for r in recording.runs] == [node.run_id]
    run = recording.run()
    assert run.info is not None and run.info.node == "tunnel"
    for name in wire.SENSOR_NAMES:
        ch = run.sensors[name]
        assert np.array_equal(ch.sequence, np.arange(n_blocks))
        assert np.array_equal(ch.values_v, fx.sensor_values_v(name, ch.t_s))
        assert np.all(np.diff(ch.t_s) > 0)
    assert run.gaps == []
    assert [e.kind for e in run.events] == ["run_start", "run_end"]


# ------------------------------------------------------------------------------------------ case 5: strangers
def test_forged_run_end_with_the_real_run_id_does_not_end_the_run(tmp_path, rec_session, node_session, forger):
    out = tmp_path / "run.mcap"
    rec, node = _start(out, rec_session, node_session)
    for _ in range(5):
        node.publish_block()
    _wait_processed(rec, len(node.sent))  # the run is bound to the node: a stranger forges during it
    assert forger.wait_recorder(EVENT)
    forger.put(EVENT, wire.Event(rig="default", run_id=node.run_id, sequence=node.event_seq, t_s=0.5,
                                 kind=wire.EventKind.RUN_END, text="run ended", payload_json="{}"))
    _wait_processed(rec, len(node.sent) + 1)
    assert not rec.done.is_set()  # a stranger cannot end the run
    for _ in range(5):
        node.publish_block()
    node.end()
    assert rec.wait(30.0)
    summary = rec.stop()
    assert summary.end_reason == "run ended" and summary.foreign == {EVENT: 1}
    _assert_exact_run(out, node, 10)
    (forged,) = _quarantined(out, wire.foreign_key("default"))
    assert forged.key_expr == EVENT and forged.source_zid == str(forger.session.zid())
    assert str(node_session.zid()) in forged.reason
    assert wire.Event.FromString(forged.payload).kind == wire.EventKind.RUN_END
    node.close()


def test_forged_sample_with_a_new_run_id_neither_rotates_nor_holds_the_end(tmp_path, rec_session, node_session,
                                                                           forger):
    out = tmp_path / "run.mcap"
    rec, node = _start(out, rec_session, node_session)
    for _ in range(3):
        node.publish_block()
    _wait_processed(rec, len(node.sent))  # the run is bound to the node: a stranger forges during it
    assert forger.wait_recorder(STRAIN) and forger.wait_recorder(wire.run_key("default"))
    fake = "f" * 32
    forger.put(wire.run_key("default"), wire.RunInfo(rig="default", run_id=fake, node="tunnel", n_modes=1,
                                                     schema_version=wire.SCHEMA_VERSION))
    (_key, block), *_ = [(k, m) for k, m in fx.block_messages("default", fake, 0) if k == STRAIN]
    forger.put(STRAIN, block)
    _wait_processed(rec, len(node.sent) + 2)
    for _ in range(3):
        node.publish_block()
    node.end()
    assert rec.wait(20.0), "the recorder waits for a run that a stranger started"
    summary = rec.stop()
    assert summary.paths == [out] and not segment_path(out, 1).exists()
    assert summary.foreign == {wire.run_key("default"): 1, STRAIN: 1}
    _assert_exact_run(out, node, 6)
    assert {wire.RunInfo.FromString(q.payload).run_id if q.key_expr.endswith("/run") else "block"
            for q in _quarantined(out, wire.foreign_key("default"))} == {fake, "block"}
    node.close()


def test_forged_blocks_with_future_sequence_numbers_do_not_replace_the_nodes(tmp_path, rec_session, node_session,
                                                                             forger):
    out = tmp_path / "run.mcap"
    rec, node = _start(out, rec_session, node_session)
    for _ in range(5):
        node.publish_block()
    _wait_processed(rec, len(node.sent))  # the run is bound to the node: a stranger forges during it
    assert forger.wait_recorder(STRAIN)
    for k in range(5, 10):  # what the node will publish next, 10 % larger: a calibration would be off by 10 %
        (block,) = [m for key, m in fx.block_messages("default", node.run_id, k) if key == STRAIN]
        block.values[:] = (np.asarray(block.values) * 1.1).tolist()
        forger.put(STRAIN, block)
    _wait_processed(rec, len(node.sent) + 5)
    for _ in range(5):
        node.publish_block()
    node.end()
    assert rec.wait(30.0)
    summary = rec.stop()
    assert summary.foreign == {STRAIN: 5} and summary.gaps == []
    _assert_exact_run(out, node, 10)
    node.close()


def test_node_crash_ends_the_run_after_the_stated_timeout(tmp_path, rec_session, node_session):
    out = tmp_path / "run.mcap"
    rec, node = _start(out, rec_session, node_session, node_timeout_s=1.0)
    for _ in range(4):
        node.publish_block()
    _wait_processed(rec, len(node.sent))
    node_session.close()  # the node dies: no run_end, its token and its session go
    t_crash = time.monotonic()
    assert rec.wait(20.0), "the recorder waits forever for a run whose node has died"
    waited_s = time.monotonic() - t_crash
    summary = rec.stop()
    assert waited_s >= 1.0
    assert "gone without run_end for 1 s" in summary.end_reason
    with open(out, "rb") as f:
        (timeout,) = [m for m in make_reader(f).iter_metadata() if m.name == "run_timeout"]
    assert timeout.metadata["run_id"] == node.run_id
    run = load_recording(out).run()
    assert np.array_equal(run.sensors["strain"].sequence, np.arange(4))



def test_data_that_no_node_claims_is_recorded_apart(tmp_path, rec_session, forger):
    """With no node on the rig, a stranger's blocks never become a run: held while the run queryable is asked,
    then (and at stop) recorded as foreign."""
    out = tmp_path / "run.mcap"
    rec = Recorder(rec_session, RecorderOptions(out=out, pending_timeout_s=0.5), log=_quiet)
    rec.start()
    assert forger.wait_recorder(STRAIN)
    for k in range(2):
        (block,) = [m for key, m in fx.block_messages("default", "f" * 32, k) if key == STRAIN]
        forger.put(STRAIN, block)
    wait_until(lambda: rec.summary().foreign.get(STRAIN) == 2, describe="the stranger's blocks recorded apart",
               value=lambda: rec.summary())
    summary = rec.stop()
    assert summary.messages == {} and load_recording(out).runs == []
    reasons = [q.reason for q in _quarantined(out, wire.foreign_key("default"))]
    assert reasons == ["no node bound rig default (no RunInfo published or served within 0.5 s)"] * 2

# ------------------------------------------------------------------------------------------ case 6: bad values
def _bad_strain_block(run_id: str, k: int, what: str):
    (block,) = [m for key, m in fx.block_messages("default", run_id, k) if key == STRAIN]
    if what == "t0 inf":
        block.t0_s = float("inf")
    elif what == "t0 1e20":
        block.t0_s = 1e20
    elif what == "t0 nan":
        block.t0_s = float("nan")
    elif what == "value nan":
        block.values[7] = float("nan")
    elif what == "time backwards":
        block.t0_s = 0.05  # after blocks 0..k-1 that started at 0, 0.1, ...
    return block


BAD_CASES = {
    "t0 inf": "t0_s = inf is not finite",
    "t0 1e20": r"t0_s = 1e\+20 s is outside",
    "t0 nan": "t0_s = nan is not finite",
    "value nan": r"values\[7\] = nan is not finite",
    "time backwards": "time runs backwards",
    "nested json": "payload_json nests 5000 levels deep",
}


@pytest.mark.parametrize("what", list(BAD_CASES))
def test_one_bad_message_from_the_node_is_rejected_and_the_run_goes_on(tmp_path, rec_session, node_session, what):
    out = tmp_path / "run.mcap"
    rec, node = _start(out, rec_session, node_session)
    for _ in range(3):
        node.publish_block()
    if what == "nested json":
        key = EVENT
        node.put_message(EVENT, wire.Event(rig="default", run_id=node.run_id, sequence=node.event_seq, t_s=0.3,
                                           kind=wire.EventKind.COMMAND, text="x", payload_json="[" * 5000 + "]" * 5000))
    else:
        key = STRAIN
        node.put_message(STRAIN, _bad_strain_block(node.run_id, 3, what))
    for _ in range(7):
        node.publish_block()
    node.end()
    assert rec.wait(30.0)
    summary = rec.stop()  # the writer survived: the file is finalised
    assert summary.rejected == {key: 1} and summary.gaps == []
    (rejected,) = _quarantined(out, wire.rejected_key("default"))
    assert rejected.key_expr == key and rejected.source_zid == str(node_session.zid())
    assert re.search(BAD_CASES[what], rejected.reason), rejected.reason
    _assert_exact_run(out, node, 10)
    node.close()


@pytest.mark.parametrize("what", ["t0 inf", "t0 1e20"])
def test_a_bad_block_from_a_stranger_is_foreign_and_harmless(tmp_path, rec_session, node_session, forger, what):
    out = tmp_path / "run.mcap"
    rec, node = _start(out, rec_session, node_session)
    for _ in range(3):
        node.publish_block()
    _wait_processed(rec, len(node.sent))  # the run is bound to the node: a stranger forges during it
    assert forger.wait_recorder(STRAIN)
    forger.put(STRAIN, _bad_strain_block(node.run_id, 3, what))
    _wait_processed(rec, len(node.sent) + 1)
    for _ in range(7):
        node.publish_block()
    node.end()
    assert rec.wait(30.0)
    summary = rec.stop()
    assert summary.foreign == {STRAIN: 1} and summary.rejected == {}
    _assert_exact_run(out, node, 10)
    node.close()


def test_reader_skips_invalid_messages_with_a_warning(tmp_path):
    """A file from an older recorder (no validation) holding bad messages: they are skipped with a warning."""
    out = tmp_path / "old.mcap"
    run_id = "r" * 32
    with open(out, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="older recorder")
        sid = {n: w.register_schema(name=f"{wire.PACKAGE}.{n}", encoding="protobuf", data=wire.FILE_DESCRIPTOR_SET)
               for n in ("SensorBlock", "Event", "TruthBlock")}
        cids: dict[str, int] = {}

        def put(key: str, data: bytes, schema: str = "SensorBlock") -> None:
            if key not in cids:
                cids[key] = w.register_channel(topic=key, message_encoding="protobuf", schema_id=sid[schema])
            w.add_message(channel_id=cids[key], log_time=0, publish_time=0, data=data)

        for k in range(6):
            for key, m in fx.block_messages("default", run_id, k):
                if key == STRAIN:
                    put(key, m.SerializeToString())
        put(STRAIN, _bad_strain_block(run_id, 6, "value nan").SerializeToString())
        put(STRAIN, _bad_strain_block(run_id, 7, "time backwards").SerializeToString())
        put(STRAIN, b"\xff\xff\xff")  # does not decode
        put(EVENT, wire.Event(rig="default", run_id=run_id, sequence=0, kind=wire.EventKind.RUN_START,
                              payload_json="{}").SerializeToString(), "Event")
        put(EVENT, wire.Event(rig="default", run_id=run_id, sequence=1, kind=wire.EventKind.COMMAND,
                              payload_json="[" * 5000 + "]" * 5000).SerializeToString(), "Event")
        w.finish()
    with pytest.warns(UserWarning) as caught:
        run = load_recording(out).run()
    text = " ".join(str(c.message) for c in caught)
    assert "values[7] = nan is not finite" in text and "time runs backwards" in text
    assert "does not decode" in text and "nests 5000 levels deep" in text
    ch = run.sensors["strain"]
    assert np.array_equal(ch.sequence, np.arange(6))
    assert np.array_equal(ch.values_v, fx.sensor_values_v("strain", ch.t_s))
    assert [e.kind for e in run.events] == ["run_start"]


def test_reader_ignores_the_foreign_and_rejected_channels(tmp_path, rec_session, node_session, forger):
    out = tmp_path / "run.mcap"
    rec, node = _start(out, rec_session, node_session)
    node.publish_block()
    node.put_message(STRAIN, _bad_strain_block(node.run_id, 1, "value nan"))
    _wait_processed(rec, len(node.sent))  # the run is bound to the node: a stranger forges during it
    assert forger.wait_recorder(STRAIN)
    forger.put(STRAIN, _bad_strain_block(node.run_id, 1, "t0 1e20"))
    _wait_processed(rec, len(node.sent) + 1)
    node.publish_block()
    node.end()
    assert rec.wait(30.0)
    rec.stop()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing invalid reaches the reader: no warning
        _assert_exact_run(out, node, 2)
    node.close()


# ------------------------------------------------------------------------------------------ case 9: the edges
def test_a_second_recorder_on_the_same_file_is_refused_and_the_first_file_survives(tmp_path, endpoint, rec_session,
                                                                                   node_session):
    out = tmp_path / "run.mcap"
    first = subprocess.Popen([sys.executable, "-m", "daq.cli", "record", "--out", str(out), "--connect", endpoint,
                              "--force"], stderr=subprocess.PIPE, text=True)
    first_log = PipeLines(first.stderr)
    try:
        first_log.wait_for("daq: recording rig default")  # its file is open (and locked)
        second = subprocess.run([sys.executable, "-m", "daq.cli", "record", "--out", str(out), "--connect", endpoint,
                                 "--force", "--duration", "1"], capture_output=True, text=True, timeout=60)
        assert second.returncode == 1
        assert "being written by another recorder" in second.stderr and "Traceback" not in second.stderr
        # the second one's attempt from inside one process is refused the same way
        with pytest.raises(RecorderError, match="locked"):
            Recorder(None, RecorderOptions(out=out, force=True)).start()
    finally:
        first.send_signal(signal.SIGINT)
        first.wait(timeout=60)
    assert first.returncode == 0, first_log.text()
    load_recording(out)  # the first recorder's file is whole


def test_restarted_node_that_lost_its_start_gets_its_run_info_and_a_gap(tmp_path, endpoint, rec_session,
                                                                       node_session):
    """A node restarted with --wait-subscriber 0 publishes before the recorder's subscription reaches it: its
    RunInfo and first blocks never arrive. The recorder asks for the RunInfo and flags the missing start."""
    out = tmp_path / "run.mcap"
    rec, first = _start(out, rec_session, node_session)
    for _ in range(3):
        first.publish_block()
    _wait_processed(rec, len(first.sent))
    first_zid = str(node_session.zid())
    node_session.close()  # the node stops (crash: no run_end) ...
    wait_until(lambda: first_zid not in {str(z) for z in rec_session.info.peers_zid()},
               describe="the first node's session to be gone")
    restarted = open_session(zenoh_config(connect=[endpoint]))
    try:
        second = fx.FixturePublisher(restarted, node="tunnel")  # ... and restarts: a new session, a new run
        assert second.wait_recorder()
        lost = 5  # its RunInfo, run_start event and first 5 blocks went out before the recorder matched
        second.block_index = lost
        second.event_seq = 1
        for _ in range(5):
            second.publish_block()
        second.end()
        assert rec.wait(30.0)
        summary = rec.stop()
        second.close()
    finally:
        restarted.close()
    recording = load_recording(out)
    assert [r.run_id for r in recording.runs] == [first.run_id, second.run_id]
    run = recording.run(second.run_id)
    assert run.info is not None and run.info.run_id == second.run_id  # fetched from the run queryable
    assert np.array_equal(run.sensors["strain"].sequence, np.arange(lost, lost + 5))
    missing = sorted((g.topic, g.expected_sequence, g.missing) for g in summary.gaps if g.run_id == second.run_id)
    assert missing == sorted([(wire.sensor_key("default", c), 0, lost) for c in wire.SENSOR_NAMES]
                             + [(wire.truth_key("default"), 0, lost), (wire.state_key("default"), 0, lost),
                                (EVENT, 0, 1)])
    with open(segment_path(out, 1), "rb") as f:
        recorded_gaps = [m.metadata for m in make_reader(f).iter_metadata() if m.name == "gap"]
    assert len(recorded_gaps) == 5 and {g["expected_sequence"] for g in recorded_gaps} == {"0"}

