"""The sensor channels' shared rows (viewer.replay.log.ChannelRows): every sample of every channel exactly once,
at its own time, whatever blocks are lost and wherever the sends fall; read back from a real .rrd."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

rr = pytest.importorskip("rerun")

from viewer.replay.log import PARTNER_WAIT_S, ChannelRows  # noqa: E402
from test_replay_rrd import ns, rrd_store, series  # noqa: E402

PERIOD_S = 1 / 2000
BLOCK = 200


def label(name: str) -> str:
    return f"{name}, V"


def write(path: Path, feed) -> ChannelRows:
    """``feed(rows)`` adds and flushes; the rows' recording saved to ``path``."""
    rec = rr.RecordingStream("vwt-test-rows")
    rec.save(path)
    rows = ChannelRows(rec, "/sensors/voltage_V", label, flush_samples=10_000)
    feed(rows)
    rows.flush()
    rec.flush()
    rec.disconnect()
    return rows


def block(k: int, channel: int) -> tuple[np.ndarray, np.ndarray]:
    t = k * BLOCK * PERIOD_S + np.arange(BLOCK) * PERIOD_S
    return t, np.sin(2 * np.pi * 25 * t + channel).astype(np.float32).astype(np.float64)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kept=st.lists(st.tuples(st.booleans(), st.booleans()), min_size=1, max_size=12),
       sends=st.lists(st.booleans(), min_size=12, max_size=12), strain_first=st.booleans())
def test_every_sample_once_at_its_time_whatever_is_lost(tmp_path, kept, sends, strain_first):
    """Blocks lost on either channel and sends (not final) after any block: each channel's series read back
    is exactly its samples. A channel refused (first seen after the series were fixed) only after the first
    send had waited PARTNER_WAIT_S for it."""
    if not any(a or s for a, s in kept):
        kept = [(True, True)]
    expect: dict[str, list] = {"accelerometer": [], "strain": []}

    def feed(rows: ChannelRows) -> None:
        for k, (acc, strain) in enumerate(kept):
            pairs = [("accelerometer", acc, 0), ("strain", strain, 1)]
            for name, present, ch in (pairs[::-1] if strain_first else pairs):
                if not present:
                    continue
                t, v = block(k, ch)
                if not rows.accepts(name):  # the run logger gives it an entity of its own
                    assert k * BLOCK * PERIOD_S >= PARTNER_WAIT_S and not expect[name]
                    continue
                rows.add(name, t, v)
                expect[name].append((t, v))
            if sends[k]:
                rows.flush(final=False)

    out = tmp_path / f"rows-{abs(hash((tuple(kept), tuple(sends), strain_first)))}.rrd"
    rows = write(out, feed)
    store = rrd_store(out)
    for name, blocks in expect.items():
        if not blocks:
            continue
        t, v = series(store, "/sensors/voltage_V", label(name))
        np.testing.assert_array_equal(t, ns(np.concatenate([b[0] for b in blocks])))
        np.testing.assert_array_equal(v, np.concatenate([b[1] for b in blocks]))
        assert rows.total[name] == t.size
    assert rows.names == [n for n in ("accelerometer", "strain") if expect[n]]


def test_a_block_waits_for_its_partner_then_goes_without_it(tmp_path):
    """Not final: a block whose partner has not come is held; once a channel is more than PARTNER_WAIT_S
    behind, the other's samples are sent without it (NaN), and nothing is sent twice."""
    sent: list[float] = []

    def feed(rows: ChannelRows) -> None:
        rows.expect(["accelerometer", "strain"])  # as the RunInfo lists them
        rows.add("accelerometer", *block(0, 0))
        rows.flush(final=False)
        assert rows.names is None  # the first send waits for strain
        rows.add("strain", *block(0, 1))
        rows.flush(final=False)
        sent.append(rows.sent_until_s)
        rows.add("accelerometer", *block(1, 0))  # strain's block 1 is late
        rows.flush(final=False)
        sent.append(rows.sent_until_s)
        n_late = int(np.ceil(PARTNER_WAIT_S / (BLOCK * PERIOD_S))) + 1
        for k in range(2, 2 + n_late):  # strain is gone for good
            rows.add("accelerometer", *block(k, 0))
        rows.flush(final=False)
        sent.append(rows.sent_until_s)

    out = tmp_path / "wait.rrd"
    rows = write(out, feed)
    first_block_end = (BLOCK - 1) * PERIOD_S
    assert sent[0] == pytest.approx(first_block_end) and sent[1] == sent[0]  # held for strain
    assert sent[2] > first_block_end + PARTNER_WAIT_S  # then sent without it
    t_acc, _ = series(rrd_store(out), "/sensors/voltage_V", label("accelerometer"))
    t_str, _ = series(rrd_store(out), "/sensors/voltage_V", label("strain"))
    assert t_str.size == BLOCK and np.unique(t_acc).size == t_acc.size == rows.total["accelerometer"]


def test_a_channel_after_the_first_send_is_refused_not_mixed_in(tmp_path):
    """With no RunInfo, the first send waits PARTNER_WAIT_S of data for the other channels; one that comes
    after it is refused (the run logger then gives it an entity of its own)."""
    def feed(rows: ChannelRows) -> None:
        k = 0
        while rows.names is None:
            rows.add("accelerometer", *block(k, 0))
            rows.flush(final=False)
            k += 1
        assert k * BLOCK * PERIOD_S > PARTNER_WAIT_S and rows.names == ["accelerometer"]
        assert not rows.accepts("strain")
        with pytest.raises(ValueError, match="not one of the series"):
            rows.add("strain", *block(0, 1))

    write(tmp_path / "late.rrd", feed)


def test_the_run_logger_gives_a_late_channel_its_own_entity_and_plot(tmp_path):
    """A channel first seen after the shared rows had started keeps every sample, on its own entity, with its
    own plot; the others stay on the shared rows."""
    from daq import wire
    from viewer.replay.layout import build_blueprint
    from viewer.replay.log import ReplaySummary, RunLogger
    from test_replay_rrd import blueprint_views, scalars

    rec = rr.RecordingStream("vwt-test-rows")
    out = tmp_path / "late.rrd"
    rec.save(out)
    summary = ReplaySummary(paths=[])
    logger = RunLogger(rec, summary, flush_samples=3 * BLOCK)
    for k in range(8):
        for ch, name in enumerate(("accelerometer", "strain")):
            if name == "strain" and k < 4:
                continue  # strain starts late
            t, v = block(k, ch)
            m = wire.SensorBlock(rig="r", channel=name, run_id="x", sequence=k, t0_s=float(t[0]),
                                 sample_period_s=PERIOD_S, values=v.astype(np.float32), unit="V")
            logger.handle(wire.sensor_key("r", name), wire.parse_key(wire.sensor_key("r", name)), m)
    logger.flush()
    rec.send_blueprint(build_blueprint(summary))
    rec.flush()
    rec.disconnect()
    assert summary.sensor_series == ["accelerometer"]
    assert summary.sensor_samples == {"accelerometer": 8 * BLOCK, "strain": 4 * BLOCK}
    store = rrd_store(out)
    t, v = scalars(store, "/sensors/strain/voltage_V")
    np.testing.assert_array_equal(t, ns(np.concatenate([block(k, 1)[0] for k in range(4, 8)])))
    t, _ = series(store, "/sensors/voltage_V", label("accelerometer"))
    assert t.size == 8 * BLOCK
    origins = {name: origin for _c, name, origin in blueprint_views(out)}
    assert origins["accelerometer (V)"] == "/sensors/voltage_V" and origins["strain (V)"] == "/sensors/strain/voltage_V"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(t0=st.floats(allow_nan=True, allow_infinity=True), period=st.floats(allow_nan=True, allow_infinity=True),
       n=st.integers(0, 50), good_first=st.booleans())
def test_any_sensor_clock_is_placed_or_skipped_never_raised(tmp_path, t0, period, n, good_first):
    """A sensor block's clock straight from a file (not the recorder's checks): a block that cannot be placed on
    the timeline is skipped and counted, and the good blocks around it are all kept."""
    from daq import wire
    from viewer.replay.log import ReplaySummary, RunLogger
    from daq.recording.validation import invalid_reason

    rec = rr.RecordingStream("vwt-test-rows")
    rec.save(tmp_path / "clock.rrd")
    summary = ReplaySummary(paths=[])
    logger = RunLogger(rec, summary, flush_samples=300)
    key = wire.sensor_key("r", "accelerometer")
    odd = wire.SensorBlock(rig="r", channel="accelerometer", run_id="x", sequence=1, t0_s=t0, sample_period_s=period,
                           values=np.zeros(n, np.float32), unit="V")
    good = [wire.SensorBlock(rig="r", channel="accelerometer", run_id="x", sequence=s, t0_s=float(block(k, 0)[0][0]),
                             sample_period_s=PERIOD_S, values=block(k, 0)[1].astype(np.float32), unit="V")
            for s, k in ((0, 0), (2, 5))]
    for m in ([good[0], odd, good[1]] if good_first else [odd, *good]):
        logger.handle(key, wire.parse_key(key), m)
    logger.flush()
    rec.flush()
    rec.disconnect()
    placed = invalid_reason("sensor", odd, arrays=False) is None
    assert summary.rejected == ({} if placed else {key: 1})
    assert summary.sensor_samples["accelerometer"] == 2 * BLOCK + (n if placed else 0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(blocks=st.lists(st.tuples(st.sampled_from(["accelerometer", "strain", "probe"]), st.integers(0, 40),
                                 st.integers(1, 300), st.booleans()), min_size=1, max_size=25),
       expected=st.sets(st.sampled_from(["accelerometer", "strain", "probe"])))
def test_any_blocks_any_sends_every_accepted_sample_once(tmp_path, blocks, expected):
    """Blocks of any channel, start (in 0.05 s steps, so overlapping and out of order) and length, with a send
    (not final) after any of them and any RunInfo: every sample of every accepted channel is read back exactly
    once, at its own time; a refused channel is refused from its first block on."""
    expect: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    refused: set[str] = set()

    def feed(rows: ChannelRows) -> None:
        rows.expect(expected)
        for i, (name, start, n, send) in enumerate(blocks):
            t = start * 0.05 + np.arange(n) * PERIOD_S
            v = np.full(n, float(i)) + np.arange(n) * 1e-3
            if not rows.accepts(name):
                assert name not in expect  # refused from its first block on
                refused.add(name)
            else:
                rows.add(name, t, v)
                expect.setdefault(name, []).append((t, v))
            if send:
                rows.flush(final=False)

    out = tmp_path / f"any-{abs(hash((tuple(blocks), tuple(sorted(expected)))))}.rrd"
    rows = write(out, feed)
    store = rrd_store(out)
    assert not refused & set(expect)
    for name, got in expect.items():
        t_in = np.concatenate([b[0] for b in got])
        v_in = np.concatenate([b[1] for b in got])
        t, v = series(store, "/sensors/voltage_V", label(name))
        pairs_in = sorted(zip(ns(t_in).tolist(), v_in.tolist()))
        assert sorted(zip(t.tolist(), v.tolist())) == pairs_in
        assert rows.total[name] == t_in.size
