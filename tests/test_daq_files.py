"""Recordings without Zenoh: the recorder's writer fed offline, rotation, recovery at every cut, reader, info."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap_protobuf.decoder import DecoderFactory

import support.fixtures_publisher as fx
from daq import wire
from daq.recording.info import describe, format_info
from daq.recording.mcapfile import TruncatedMcapError
from daq.recording.reader import iter_raw_messages, load_recording
from daq.recorder.recorder import Recorder, RecorderError, RecorderOptions, existing_segments, segment_path
from daq.recording.recover import RecoverError, recover
from daq.wire.session import SessionConfigError, zenoh_config


def _write(out: Path, n_blocks: int, run_id: str = "run-a", skip: tuple[int, ...] = (), **options) -> Recorder:
    rec = Recorder(None, RecorderOptions(out=out, **options), log=lambda _l: None)
    rec.start()
    info = wire.RunInfo(rig="default", run_id=run_id, node="offline", n_modes=fx.N_MODES,
                        config_toml="[flow]\nair_density_kg_m3 = 1.225\n", frequencies_hz=[1.0, 2.0])
    rec.write_sample(wire.run_key("default"), info.SerializeToString())
    for k in range(n_blocks):
        if k in skip:
            continue
        for key, msg in fx.block_messages("default", run_id, k):
            rec.write_sample(key, msg.SerializeToString(), publish_time_ns=1_800_000_000_000_000_000 + k)
    return rec


def _payloads(path: Path, topic: str) -> list[bytes]:
    return [d for t, d, *_ in iter_raw_messages([path]) if t == topic]


def test_offline_recording_is_a_plain_mcap(tmp_path):
    out = tmp_path / "a.mcap"
    _write(out, 30).stop()
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == 1 + 30 * 4
        assert {c.topic for c in summary.channels.values()} == {
            wire.run_key("default"), wire.truth_key("default"), wire.state_key("default"),
            *(wire.sensor_key("default", c) for c in wire.SENSOR_NAMES)}
        assert {s.encoding for s in summary.schemas.values()} == {"protobuf"}
        strain = [m for _s, ch, _r, m in reader.iter_decoded_messages(topics=[wire.sensor_key("default", "strain")])]
    assert [m.sequence for m in strain] == list(range(30))
    assert strain[3].t0_s == pytest.approx(0.3)


def test_rotation_by_size_splits_without_losing_a_message(tmp_path):
    out = tmp_path / "big.mcap"
    rec = _write(out, 200, rotate_size_bytes=40_000, chunk_size_bytes=16_384)
    summary = rec.stop()
    paths = existing_segments(out)
    assert len(paths) >= 3 and paths == summary.paths
    for p in paths:  # every segment is complete and carries the run's RunInfo
        r = load_recording(p, segments=False).run()
        assert r.info is not None and r.info.run_id == "run-a"
    run = load_recording(out).run()  # segments concatenated
    assert np.array_equal(run.sensors["strain"].sequence, np.arange(200)) and run.gaps == []
    assert run.sensors["strain"].t_s.size == 200 * fx.BLOCK_SAMPLES
    assert np.all(np.diff(run.sensors["strain"].t_s) > 0)


def test_rotation_by_duration(tmp_path, monkeypatch):
    import time

    import daq.recorder.recorder

    class Clock:  # the recorder's clock, advanced by the test: a loaded machine cannot rotate early
        now_s = 1000.0

        def monotonic(self) -> float:
            return self.now_s

        def __getattr__(self, name):
            return getattr(time, name)

    clock = Clock()
    monkeypatch.setattr(daq.recorder.recorder, "time", clock)
    out = tmp_path / "timed.mcap"
    rec = _write(out, 3, rotate_duration_s=0.05)
    clock.now_s += 0.06
    for key, msg in fx.block_messages("default", "run-a", 3):
        rec.write_sample(key, msg.SerializeToString())
    summary = rec.stop()
    assert len(summary.paths) == 2 and "duration limit" in summary.segments[0].end_reason
    run = load_recording(out).run()
    assert np.array_equal(run.sensors["strain"].sequence, np.arange(4)) and run.gaps == []


def test_restart_with_the_same_run_id_is_a_new_segment_and_a_new_instance(tmp_path):
    out = tmp_path / "same-id.mcap"
    rec = _write(out, 6)
    for k in range(4):  # the node restarted with a fixed --run-id: sequences from 0 again
        for key, msg in fx.block_messages("default", "run-a", k):
            rec.write_sample(key, msg.SerializeToString())
    summary = rec.stop()
    assert summary.out_of_order == 0 and summary.gaps == [] and len(summary.paths) == 2
    runs = load_recording(out).runs
    assert [(r.run_id, r.instance) for r in runs] == [("run-a", 0), ("run-a", 1)]
    assert [r.sensors["strain"].sequence.size for r in runs] == [6, 4]
    assert runs[1].info is not None  # the new segment repeats the RunInfo


def test_reader_lists_gaps_and_times_stay_true(tmp_path):
    out = tmp_path / "g.mcap"
    rec = _write(out, 20, skip=(7,))
    summary = rec.stop()
    assert {g.topic for g in summary.gaps} == {wire.truth_key("default"), wire.state_key("default"),
                                                *(wire.sensor_key("default", c) for c in wire.SENSOR_NAMES)}
    ch = load_recording(out).run().sensors["accelerometer"]
    (gap,) = ch.gaps
    assert (gap.expected_sequence, gap.received_sequence, gap.missing) == (7, 8, 1)
    assert gap.t_s == pytest.approx(0.8)
    # no sample invented across the gap: time jumps by one block plus one period
    jump = np.diff(ch.t_s).max()
    assert jump == pytest.approx((fx.BLOCK_SAMPLES + 1) / fx.SAMPLE_RATE_HZ)
    assert ch.values_v.size == 19 * fx.BLOCK_SAMPLES


def test_info_reports_channels_span_gaps_and_run(tmp_path):
    out = tmp_path / "i.mcap"
    _write(out, 12, skip=(3, 4)).stop()
    info = describe(out)
    json.dumps(info)  # JSON-ready
    assert info["messages"] == 1 + 10 * 4
    assert info["end_s"] == pytest.approx(1.1)
    strain = next(c for c in info["channels"] if c["topic"] == wire.sensor_key("default", "strain"))
    assert strain["messages"] == 10 and strain["sequences"]["run-a"]["last_sequence"] == 11
    assert len(info["gaps"]) == 4 and all(g["missing"] == 2 for g in info["gaps"])
    assert len(info["recorder_gaps"]) == 4
    assert info["runs"][0]["run_id"] == "run-a" and info["runs"][0]["frequencies_hz"] == [1.0, 2.0]
    text = format_info(info)
    assert "GAPS: 4" in text and "run run-a" in text


@pytest.mark.parametrize("fraction", [0.2, 0.5, 0.8, 0.97])
def test_recover_at_any_cut_keeps_every_finished_chunk(tmp_path, fraction):
    out = tmp_path / "full.mcap"
    _write(out, 120, chunk_size_bytes=8192).stop()
    data = out.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(TruncatedMcapError):
        describe(cut)
    fixed = tmp_path / "fixed.mcap"
    report = recover(cut, fixed)
    # footer record (29 bytes) + closing magic (8): summary_start is its first field
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)
    assert report.chunks_damaged == 0
    assert report.data_section_complete == (len(cut.read_bytes()) >= summary_start)
    # the chunks fully inside the cut, per the intact file's index
    with open(out, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    finished = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= len(data) * fraction]
    assert report.chunks_recovered == len(finished)
    for c in wire.SENSOR_NAMES:
        key = wire.sensor_key("default", c)
        original, back = _payloads(out, key), _payloads(fixed, key)
        assert back == original[: len(back)]  # exact bytes, a prefix, in order
    # every message of those chunks is back, and nothing else
    with open(out, "rb") as f:
        in_finished = 0
        for c in finished:
            f.seek(c.chunk_start_offset + 9)
            records = breakup_chunk(Chunk.read(ReadDataStream(f)))
            in_finished += sum(isinstance(r, Message) for r in records)
    assert report.total_messages == in_finished > 0


def test_recover_of_a_complete_file_copies_everything(tmp_path):
    out = tmp_path / "ok.mcap"
    _write(out, 25).stop()
    fixed = tmp_path / "copy.mcap"
    report = recover(out, fixed)
    assert report.data_section_complete and report.chunks_damaged == 0
    for t in {t for t, *_ in iter_raw_messages([out])}:
        assert _payloads(fixed, t) == _payloads(out, t)
    with pytest.raises(RecoverError, match="refusing to overwrite"):
        recover(out, fixed)
    with pytest.raises(RecoverError, match="broken file itself"):
        recover(out, out, force=True)


def test_recover_skips_a_damaged_chunk_and_goes_on(tmp_path):
    out = tmp_path / "dmg.mcap"
    _write(out, 120, chunk_size_bytes=8192).stop()
    with open(out, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    data = bytearray(out.read_bytes())
    victim = chunks[2]
    mid = victim.chunk_start_offset + victim.chunk_length // 2
    data[mid:mid + 16] = b"\x00" * 16  # corrupt the compressed records of one chunk
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data[: chunks[-1].chunk_start_offset]))  # and cut before the last chunk
    report = recover(broken, tmp_path / "fixed.mcap")
    assert report.chunks_damaged == 1
    assert report.chunks_recovered == len(chunks) - 2


def test_overwrite_refused_and_forced_offline(tmp_path):
    out = tmp_path / "x.mcap"
    _write(out, 2).stop()
    with pytest.raises(RecorderError, match="refusing to overwrite"):
        Recorder(None, RecorderOptions(out=out)).start()
    segment_path(out, 1).write_bytes(b"old segment")
    out.unlink()
    with pytest.raises(RecorderError, match=r"x\.001\.mcap"):  # an old segment counts as the recording
        Recorder(None, RecorderOptions(out=out)).start()
    _write(out, 3, force=True).stop()
    assert load_recording(out, segments=False).run().sensors["strain"].sequence.size == 3


def test_truncated_file_is_refused_by_the_reader_with_the_fix(tmp_path):
    out = tmp_path / "t.mcap"
    _write(out, 10).stop()
    data = out.read_bytes()
    out.write_bytes(data[:-100])
    with pytest.raises(TruncatedMcapError, match="daq recover"):
        load_recording(out)


def test_messages_on_the_wrong_schema_are_rejected_not_recorded(tmp_path):
    out = tmp_path / "w.mcap"
    rec = _write(out, 2)
    rec.write_sample(wire.truth_key("default"), b"\xff\xff\xff", encoding=wire.encoding_for(wire.TruthBlock))
    rec.write_sample(wire.state_key("default"), b"", encoding="application/json")
    summary = rec.stop()
    assert summary.rejected == {wire.truth_key("default"): 1, wire.state_key("default"): 1}
    assert len(_payloads(out, wire.truth_key("default"))) == 2


def test_session_config_defaults_and_errors(tmp_path):
    cfg = zenoh_config(connect=["tcp/127.0.0.1:7447"])
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(cfg.get_json("listen/endpoints")) == []
    with pytest.raises(SessionConfigError, match="invalid Zenoh endpoint"):
        zenoh_config(listen=["127.0.0.1:7447"])
    with pytest.raises(SessionConfigError, match="does not exist"):
        zenoh_config(config_file=tmp_path / "none.json5")
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(SessionConfigError, match="invalid"):
        zenoh_config(config_file=bad)
    good = tmp_path / "good.json5"
    good.write_text('{ mode: "peer", scouting: { multicast: { enabled: false } } }')
    cfg = zenoh_config(config_file=good, listen=["tcp/127.0.0.1:0"])
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e4, 1e4), st.sampled_from([1e-4, 5e-4, 1.0 / 3.0, 0.005]),
                          st.integers(1, 40)), min_size=1, max_size=30),
       st.booleans())
def test_sample_times_are_each_blocks_t0_plus_k_periods_bit_for_bit(blocks, uniform):
    # the broadcast path for blocks of one length and period gives the general path's bits
    from daq.recording.reader import _sample_times

    if uniform:
        blocks = [(t0, blocks[0][1], blocks[0][2]) for t0, _, _ in blocks]
    t0 = np.array([b[0] for b in blocks])
    period = np.array([b[1] for b in blocks])
    counts = np.array([b[2] for b in blocks], dtype=np.int64)
    expected = np.concatenate([t0[i] + np.arange(counts[i]) * np.repeat(period[i], counts[i])
                               for i in range(len(blocks))])
    got = _sample_times(t0, period, counts)
    assert got.shape == expected.shape and got.dtype == np.float64
    assert np.array_equal(got.view(np.int64), expected.view(np.int64))
