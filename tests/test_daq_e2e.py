"""End to end: a fixture publisher and the recorder in two real Zenoh sessions on loopback (random ports).

The publisher is tests/support/fixtures_publisher.py (a TEST FIXTURE that publishes like the tunnel node will);
the real-node e2e test replaces it later with ``tunnel_sim.node`` (same wire, same assertions).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import support.fixtures_publisher as fx
from daq import wire
from daq.recording.mcapfile import McapFileError, TruncatedMcapError
from daq.recording.reader import load_recording
from daq.recorder.recorder import Recorder, RecorderOptions, segment_path
from daq.recording.recover import recover
from daq.wire.session import open_session, zenoh_config
from support.waiting import wait_until

pytestmark = pytest.mark.e2e


@pytest.fixture
def endpoint():
    return fx.free_tcp_endpoint()


@pytest.fixture
def pub_session(endpoint):
    s = open_session(zenoh_config(listen=[endpoint]))
    yield s
    s.close()


@pytest.fixture
def rec_session(endpoint):
    s = open_session(zenoh_config(connect=[endpoint]))
    yield s
    s.close()


def _quiet(_line: str) -> None:
    pass


def _plain_decode(path: Path):
    """Decode a file with mcap + mcap-protobuf-support only: [(topic, schema name, decoded, raw message)]."""
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.append((channel.topic, schema.name, decoded, message))
    return out


def _flushed_counts(path: Path, scratch: Path) -> dict[str, int]:
    """Messages per topic that a SIGKILL right now would leave recoverable in ``path`` (recovered from a copy)."""
    if not path.exists():
        return {}
    scratch.mkdir(exist_ok=True)
    copy, fixed = scratch / "probe.mcap", scratch / "probe.fixed.mcap"
    shutil.copyfile(path, copy)
    try:
        recover(copy, fixed, force=True)
    except McapFileError:
        return {}
    counts: dict[str, int] = {}
    for topic, _schema, _msg, _raw in _plain_decode(fixed):
        counts[topic] = counts.get(topic, 0) + 1
    return counts


def _wait_flushed(path: Path, scratch: Path, expected: dict[str, int], what: str) -> None:
    """Wait until the recorder's file holds ``expected`` messages per topic (as a SIGKILL would leave it)."""
    last: dict[str, dict[str, int]] = {"counts": {}}

    def flushed() -> bool:
        last["counts"] = _flushed_counts(path, scratch)
        return all(last["counts"].get(k, 0) >= n for k, n in expected.items())

    wait_until(flushed, interval_s=0.1, describe=f"{what} flushed to {path.name} (expected {expected})",
               value=lambda: last["counts"])


def _sent_by_topic(pub: fx.FixturePublisher) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    for s in pub.sent:
        out.setdefault(s.key, []).append(s.payload)
    return out


def test_recorder_before_publisher_records_everything_once_in_order(tmp_path, pub_session, rec_session):
    out = tmp_path / "run.mcap"
    rec = Recorder(rec_session, RecorderOptions(out=out), log=_quiet)
    rec.start()
    pub = fx.FixturePublisher(pub_session)
    assert pub.wait_recorder()
    t_wall0 = time.time_ns()
    pub.begin()
    n_blocks = 150
    for _ in range(n_blocks):
        pub.publish_block()
    pub.end()
    assert rec.wait(30.0), "the recorder did not finish on the run_end event"
    summary = rec.stop()
    t_wall1 = time.time_ns()
    assert summary.end_reason == "run ended"
    assert summary.gaps == [] and summary.out_of_order == 0 and summary.rejected == {}

    decoded = _plain_decode(out)  # no project code in this decoding path
    got: dict[str, list] = {}
    for topic, schema_name, msg, raw in decoded:
        got.setdefault(topic, []).append((schema_name, msg, raw))
    sent = _sent_by_topic(pub)
    assert set(got) == set(sent)
    for topic, payloads in sent.items():
        records = got[topic]
        # exact bytes, each once, in publication order
        assert [raw.data for _, _, raw in records] == payloads, topic
        if topic != wire.run_key("default"):
            seqs = [m.sequence for _, m, _ in records]
            assert seqs == list(range(len(payloads))), topic
    for topic, records in got.items():
        kind = wire.parse_key(topic).topic
        for schema_name, msg, raw in records:
            assert schema_name == wire.message_class_for_key(topic).DESCRIPTOR.full_name
            t_s = {"sensor": "t0_s", "truth": "t0_s", "state": "t_s", "event": "t_s"}.get(kind)
            if t_s:
                assert raw.log_time == round(getattr(msg, t_s) * 1e9)  # log time = simulation time
                assert raw.sequence == msg.sequence
            assert t_wall0 - 1e9 <= raw.publish_time <= t_wall1  # publish time: the Zenoh timestamp (wall clock)
    assert len(got[wire.sensor_key("default", "strain")]) == n_blocks

    # the MCAP metadata carry the run description, the config and the run end
    with open(out, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [a.name for a in reader.iter_attachments()]
    assert meta["run"]["run_id"] == pub.run_id and "sample_rate_hz" in meta["run"]["config_toml"]
    assert meta["run_end"]["run_id"] == pub.run_id
    assert meta["recording_summary"]["end_reason"] == "run ended"
    assert attachments == [f"default/{pub.run_id}/config.toml"]
    pub.close()


def test_reader_arrays_match_what_was_published(tmp_path, pub_session, rec_session):
    out = tmp_path / "run.mcap"
    rec = Recorder(rec_session, RecorderOptions(out=out), log=_quiet)
    rec.start()
    pub = fx.FixturePublisher(pub_session)
    assert pub.wait_recorder()
    pub.begin()
    pub.event(wire.EventKind.CALIBRATION, "piston", 0.05, {"amplitude_m": 1e-3, "frequency_hz": 20.0})
    n_blocks = 40
    for _ in range(n_blocks):
        pub.publish_block()
    pub.end()
    assert rec.wait(30.0)
    rec.stop()

    run = load_recording(out).run()
    assert run.run_id == pub.run_id and run.info.node == "fixture"
    n = n_blocks * fx.BLOCK_SAMPLES
    t_expected = np.arange(n) / fx.SAMPLE_RATE_HZ
    for c in wire.SENSOR_NAMES:
        ch = run.sensors[c]
        np.testing.assert_allclose(ch.t_s, t_expected, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(ch.values_v, fx.sensor_values_v(c, t_expected))  # exact float32
        assert ch.sample_rate_hz == pytest.approx(fx.SAMPLE_RATE_HZ, rel=1e-12)
        assert ch.resolution_v == pytest.approx(2 * fx.RANGE_V / 2**fx.BITS)
    n_truth = n_blocks * int(fx.BLOCK_SAMPLES / fx.SAMPLE_RATE_HZ * fx.TRUTH_RATE_HZ)
    tt = np.arange(n_truth) / fx.TRUTH_RATE_HZ
    np.testing.assert_allclose(run.truth.t_s, tt, atol=1e-12)
    np.testing.assert_allclose(run.truth.q_modal, fx.truth_q_modal(tt), rtol=0, atol=1e-15)
    # exactly the published numbers, block after block
    sent_truth = [wire.TruthBlock.FromString(s.payload) for s in pub.sent if s.key == wire.truth_key("default")]
    np.testing.assert_array_equal(run.truth.q_modal, np.concatenate([np.reshape(m.q_modal, (-1, fx.N_MODES))
                                                                      for m in sent_truth]))
    np.testing.assert_array_equal(run.truth.tip_deflection_m, np.concatenate([m.tip_deflection_m for m in sent_truth]))
    assert run.truth.q_modal.shape == (n_truth, fx.N_MODES)
    assert run.state.t_s.shape == (n_blocks,) and set(run.state.run_state_names()) == {"running"}
    kinds = [e.kind for e in run.events]
    assert kinds == ["run_start", "calibration", "run_end"]
    assert run.events[1].payload == {"amplitude_m": 1e-3, "frequency_hz": 20.0}
    assert run.gaps == []
    pub.close()


def test_recorder_started_after_the_publisher(tmp_path, pub_session, rec_session):
    """A late recorder gets the RunInfo from the queryable and starts at the sequence it first sees (no gap)."""
    pub = fx.FixturePublisher(pub_session)
    pub.begin()
    for _ in range(5):
        pub.publish_block()  # nobody listens yet
    out = tmp_path / "late.mcap"
    rec = Recorder(rec_session, RecorderOptions(out=out), log=_quiet)
    rec.start()
    assert pub.wait_recorder()
    # the late joiner's RunInfo comes from the queryable: wait until the recorder has it
    wait_until(lambda: rec.summary().messages.get(wire.run_key("default"), 0) >= 1,
               describe="the RunInfo reply at the late recorder", value=lambda: rec.summary().messages)
    for _ in range(20):
        pub.publish_block()
    pub.end()
    assert rec.wait(30.0)
    summary = rec.stop()
    assert summary.gaps == []
    run = load_recording(out).run()
    assert run.info is not None and run.info.run_id == pub.run_id  # late joiner got the RunInfo
    seq = run.sensors["strain"].sequence
    assert seq[0] == 5 and np.array_equal(seq, np.arange(5, 25))
    assert summary.first_sequence[pub.run_id][wire.sensor_key("default", "strain")] == 5
    pub.close()


def test_publisher_restart_is_a_new_run_in_a_new_segment(tmp_path, pub_session, rec_session):
    out = tmp_path / "campaign.mcap"
    rec = Recorder(rec_session, RecorderOptions(out=out), log=_quiet)
    rec.start()
    first = fx.FixturePublisher(pub_session, node="tunnel")
    assert first.wait_recorder()
    first.begin()
    for _ in range(10):
        first.publish_block()
    first.close()  # crash: no run_end
    second = fx.FixturePublisher(pub_session, node="tunnel")  # restart: new run_id, sequences from 0
    assert second.wait_recorder()
    second.begin()
    for _ in range(12):
        second.publish_block()
    second.end()
    assert rec.wait(30.0)
    summary = rec.stop()
    assert summary.gaps == [] and summary.out_of_order == 0
    assert summary.paths == [out, segment_path(out, 1)]
    rec_all = load_recording(out)  # reads the numbered segments too
    assert [r.run_id for r in rec_all.runs] == [first.run_id, second.run_id]
    for r, n in zip(rec_all.runs, (10, 12)):
        assert np.array_equal(r.sensors["accelerometer"].sequence, np.arange(n))
        assert r.gaps == [] and r.info is not None
    # each segment is a complete file holding one run
    assert load_recording(out, segments=False).run().run_id == first.run_id
    assert load_recording(segment_path(out, 1), segments=False).run().run_id == second.run_id
    second.close()


def test_gap_is_detected_and_recorded(tmp_path, pub_session, rec_session):
    out = tmp_path / "gap.mcap"
    rec = Recorder(rec_session, RecorderOptions(out=out), log=_quiet)
    rec.start()
    pub = fx.FixturePublisher(pub_session)
    assert pub.wait_recorder()
    pub.begin()
    for k in range(10):
        if k in (4, 5):  # the fixture skips two blocks of every channel
            pub.block_index += 1
            continue
        pub.publish_block()
    pub.end()
    assert rec.wait(30.0)
    summary = rec.stop()
    strain = [g for g in summary.gaps if g.topic == wire.sensor_key("default", "strain")]
    assert len(strain) == 1 and (strain[0].expected_sequence, strain[0].missing) == (4, 2)
    assert strain[0].t_s == pytest.approx(6 * fx.BLOCK_SAMPLES / fx.SAMPLE_RATE_HZ)
    assert len(summary.gaps) == 4  # accelerometer, strain, truth, state
    run = load_recording(out).run()
    assert sorted((g.topic, g.expected_sequence, g.missing) for g in run.gaps) == sorted(
        (g.topic, g.expected_sequence, g.missing) for g in summary.gaps)
    with open(out, "rb") as f:
        assert sum(m.name == "gap" for m in make_reader(f).iter_metadata()) == 4
    pub.close()


def _start_daq_record(out: Path, endpoint: str, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "daq.cli", "record", "--out", str(out), "--connect", endpoint,
                             *extra], stderr=subprocess.PIPE, text=True)


def test_sigkill_then_recover_keeps_everything_up_to_the_last_flush(tmp_path, pub_session, endpoint):
    out = tmp_path / "killed.mcap"
    proc = _start_daq_record(out, endpoint, "--flush-interval", "0.25")
    try:
        pub = fx.FixturePublisher(pub_session)
        assert pub.wait_recorder(20.0)
        pub.begin()
        t_end = time.time() + 2.5
        while time.time() < t_end:  # 10 blocks per wall second (1 s of signal per second)
            pub.publish_block()
            time.sleep(0.1)  # pacing only
        # The recorder flushes on its own timer (no stop, no signal): wait until what was published is on disk
        # as a SIGKILL would leave it, then kill.
        sensor_keys = [wire.sensor_key("default", c) for c in wire.SENSOR_NAMES]
        _wait_flushed(out, tmp_path / "probe", {k: sum(1 for s in pub.sent if s.key == k) for k in sensor_keys},
                      "every published sensor block")
        t_kill = time.time()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    with pytest.raises(TruncatedMcapError, match="daq recover"):
        load_recording(out)
    fixed = tmp_path / "fixed.mcap"
    report = recover(out, fixed)
    assert not report.data_section_complete and report.chunks_recovered >= 1
    run = load_recording(fixed).run()  # the recovered file is a valid indexed MCAP
    with open(fixed, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == report.total_messages
    # everything published more than (flush interval + margin) before the kill is back, as a gap-free prefix
    margin_s = 0.25 + 0.5
    recovered = {}
    for topic, _schema, _msg, raw in _plain_decode(fixed):
        recovered.setdefault(topic, []).append(raw.data)
    for c in wire.SENSOR_NAMES:
        key = wire.sensor_key("default", c)
        must = sum(1 for s in pub.sent if s.key == key and s.wall_time_s < t_kill - margin_s)
        seq = run.sensors[c].sequence
        assert np.array_equal(seq, np.arange(seq.size)), "recovered blocks are not a gap-free prefix"
        assert seq.size >= must > 10
        sent = [s.payload for s in pub.sent if s.key == key]
        assert recovered[key] == sent[: seq.size]  # the exact bytes that were published
    pub.close()


def test_sigint_and_sigterm_finalise_the_file(tmp_path, pub_session, endpoint):
    for sig in (signal.SIGINT, signal.SIGTERM):
        out = tmp_path / f"{sig.name}.mcap"
        proc = _start_daq_record(out, endpoint)
        pub = fx.FixturePublisher(pub_session)
        try:
            assert pub.wait_recorder(20.0)
            pub.begin()
            for _ in range(15):
                pub.publish_block()
            # the signal must find all 15 blocks received: wait until the recorder has flushed them
            _wait_flushed(out, tmp_path / "probe", {wire.sensor_key("default", "strain"): 15}, "15 strain blocks")
            proc.send_signal(sig)
            _, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0, err
        assert f"signal {sig.name}" in err
        run = load_recording(out).run()  # complete, indexed: no recovery needed
        assert np.array_equal(run.sensors["strain"].sequence, np.arange(15))
        pub.close()


def test_overwrite_refused_without_force(tmp_path, endpoint):
    out = tmp_path / "exists.mcap"
    out.write_bytes(b"precious")
    proc = subprocess.run([sys.executable, "-m", "daq.cli", "record", "--out", str(out), "--connect", endpoint,
                           "--duration", "0.3"], capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "refusing to overwrite" in proc.stderr and "--force" in proc.stderr
    assert out.read_bytes() == b"precious"
    proc = subprocess.run([sys.executable, "-m", "daq.cli", "record", "--out", str(out), "--connect", endpoint,
                           "--duration", "0.3", "--force"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert load_recording(out).runs == []  # a valid (empty) recording replaced it


def test_broken_and_garbage_files_give_clear_errors(tmp_path, capsys):
    from daq.cli import main

    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(os.urandom(4096))
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    for path, expected in ((garbage, "not an MCAP file"), (empty, "empty"), (tmp_path / "none.mcap", "does not exist")):
        assert main(["info", str(path)]) == 2
        assert expected in capsys.readouterr().err
        assert main(["recover", str(path), str(tmp_path / "out.mcap")]) == 2
        assert expected in capsys.readouterr().err
        with pytest.raises(McapFileError, match=expected):
            load_recording(path)
    # starts like MCAP, then garbage: info says truncated and names the fix; recover finds no header
    half = tmp_path / "half.mcap"
    half.write_bytes(b"\x89MCAP0\r\n" + b"\x01" + b"garbage!" * 12)  # a Header opcode, then nonsense
    assert main(["info", str(half)]) == 2
    assert "daq recover" in capsys.readouterr().err
    assert main(["recover", str(half), str(tmp_path / "out2.mcap")]) == 2
    assert "Header" in capsys.readouterr().err
    assert not (tmp_path / "out2.mcap").exists()
