"""Trust boundaries of the files (issue 18, cases 7-10): damaged recordings are read, recovered and analysed
as far as they are intact, the damage is always reported, nothing wrong is returned silently, and every tool
answers a corrupt file with one line and a classed exit code.

The recordings are real MCAP files written by the DAQ's own recorder (:mod:`support.synthetic_mcap`: a sweep
of four dwells and a calibration run, in 128 KiB chunks so that one chunk is a few seconds of data). Every
damaged read is compared with the read of the undamaged file: what comes back must be either identical, or
a subset of it (each message that comes back is exactly the original) with the damage reported.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from daq import wire
from daq.recording.reader import load_recording
from daq.recording.recover import RecoverError, recover
from support.synthetic import DwellSpec, synthetic_calibration, synthetic_sweep
from support.synthetic_mcap import write_recording_mcap

H = 0.00239
ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------------------------------
# The recordings and what an undamaged read returns
# --------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("trust")
    specs = [DwellSpec(u, 0.0, (0.3 * H,) if u > 46 else (), 23.0, 27.0, 0.02, 0.05 * H, 0.0, 20.0)
             for u in (40.0, 44.0, 48.0, 52.0)]
    sweep = write_recording_mcap(synthetic_sweep(np.random.default_rng(1), specs), d / "sweep.mcap",
                                 chunk_size_bytes=128 * 1024)
    cal = write_recording_mcap(synthetic_calibration(np.random.default_rng(2)), d / "cal.mcap",
                               chunk_size_bytes=128 * 1024)
    from analysis.cli import main

    assert main(["calibrate", str(cal), "--out", str(d / "cal.json")]) == 0
    return d, sweep, cal, d / "cal.json"


@dataclass(frozen=True)
class Chunk:
    """A chunk of the undamaged file (from its index, read with the mcap library): bytes and time span."""

    offset: int
    length: int
    start_ns: int
    end_ns: int
    messages: int


def _chunks(path: Path) -> list[Chunk]:
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk as McapChunk
    from mcap.records import Message
    from mcap.stream_reader import breakup_chunk

    out = []
    with open(path, "rb") as f:
        for c in sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset):
            f.seek(c.chunk_start_offset + 9)
            n = sum(isinstance(r, Message) for r in breakup_chunk(McapChunk.read(ReadDataStream(f))))
            out.append(Chunk(c.chunk_start_offset, c.chunk_length, c.message_start_time, c.message_end_time, n))
    return out


def _total_messages(path: Path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return make_reader(f).get_summary().statistics.message_count


def _messages(path: Path, rec=None) -> dict[tuple[str, int], bytes]:
    """Every wire message of a recording read back: (topic, sequence) -> its re-encoded bytes."""
    rec = load_recording(path, segments=False) if rec is None else rec
    out: dict[tuple[str, int], bytes] = {}
    for run in rec.runs:
        for name, ch in run.sensors.items():
            starts = np.concatenate(([0], np.cumsum(ch.block_samples)))
            for k, seq in enumerate(ch.sequence):
                vals = ch.values_v[starts[k]:starts[k + 1]]
                out[(f"sensor/{name}", int(seq))] = (np.float64(ch.block_t0_s[k]).tobytes()
                                                     + np.float64(ch.sample_periods_s[k]).tobytes() + vals.tobytes())
        st_ = run.state
        if st_ is not None:
            for k, seq in enumerate(st_.sequence):
                out[("state", int(seq))] = np.array([st_.t_s[k], st_.speed_set_mps[k], st_.speed_mps[k],
                                                     st_.alpha_deg[k], st_.run_state[k]]).tobytes()
        for e in run.events:
            out[("event", e.sequence)] = json.dumps([e.t_s, e.kind, e.text, e.payload], sort_keys=True).encode()
        if run.info is not None:
            out[("run", 0)] = run.info.SerializeToString()
    return out


def _check_read(path: Path, baseline: dict[tuple[str, int], bytes]) -> str:
    """'identical' or 'reported'; fails when the read returns anything wrong, or loses data silently."""
    rec = load_recording(path, segments=False)
    got = _messages(path, rec)
    wrong = [k for k, v in got.items() if baseline.get(k) != v]
    assert not wrong, f"{len(wrong)} messages read back differ from the recording (e.g. {wrong[:3]})"
    if got == baseline:
        return "identical"
    assert rec.damage, f"{len(baseline) - len(got)} messages lost without any damage reported"
    assert all(str(path) in d.message() for d in rec.damage)
    return "reported"


# --------------------------------------------------------------------------------------------------
# Case 7: the reader verifies chunk CRCs and reports damage
# --------------------------------------------------------------------------------------------------

def test_60_single_bit_flips_across_a_chunk_are_detected_or_harmless(files, tmp_path):
    _d, sweep, _cal, _cj = files
    baseline = _messages(sweep)
    data = sweep.read_bytes()
    chunk = _chunks(sweep)[3]
    rng = np.random.default_rng(7)
    # offsets spread over the whole chunk record: opcode, length, times, sizes, CRC, compression, records
    offsets = [chunk.offset + i for i in (0, 1, 9, 17, 25, 33, 37, 41, 45, 49)]
    offsets += [chunk.offset + int(o) for o in np.linspace(60, chunk.length - 1, 50)]
    assert len(set(offsets)) == 60
    outcomes = {"identical": 0, "reported": 0}
    broken = tmp_path / "flip.mcap"
    for off in offsets[:60]:
        b = bytearray(data)
        b[off] ^= 1 << int(rng.integers(8))
        broken.write_bytes(bytes(b))
        outcomes[_check_read(broken, baseline)] += 1
    assert sum(outcomes.values()) == 60
    assert outcomes["reported"] >= 50  # all but the flips in the chunk's time fields, which nothing reads


def test_zeroed_ranges_and_damaged_chunk_lengths_are_reported_and_the_rest_is_read(files, tmp_path):
    _d, sweep, _cal, _cj = files
    baseline = _messages(sweep)
    data = sweep.read_bytes()
    chunks = _chunks(sweep)
    broken = tmp_path / "z.mcap"
    cases = []
    for c in (chunks[0], chunks[4], chunks[-1]):
        b = bytearray(data)
        mid = c.offset + c.length // 2
        b[mid:mid + 256] = bytes(256)
        cases.append(("zeroed 256 bytes", b))
        b = bytearray(data)
        b[c.offset + 1:c.offset + 9] = (c.length * 7).to_bytes(8, "little")  # its record length
        cases.append(("record length", b))
        b = bytearray(data)
        b[c.offset + 41 + 4:c.offset + 41 + 12] = (1 << 40).to_bytes(8, "little")  # its records length
        cases.append(("records length", b))
    for what, b in cases:
        broken.write_bytes(bytes(b))
        assert _check_read(broken, baseline) == "reported", what
        lost = len(baseline) - len(_messages(broken))
        assert 0 < lost < 0.2 * len(baseline), what  # one chunk's worth, not the file


def test_damaged_summary_footer_or_header_still_reads_everything_with_the_damage_reported(files, tmp_path):
    _d, sweep, _cal, _cj = files
    baseline = _messages(sweep)
    data = sweep.read_bytes()
    size = len(data)
    footer = size - 8 - 29
    (summary_start,) = np.frombuffer(data[footer + 9:footer + 17], "<u8")
    summary_start = int(summary_start)
    broken = tmp_path / "s.mcap"
    variants = {
        "summary bit": lambda b: b.__setitem__(summary_start + 40, b[summary_start + 40] ^ 0x10),
        "summary record length": lambda b: b.__setitem__(slice(summary_start + 1, summary_start + 9),
                                                         (1 << 50).to_bytes(8, "little")),
        "footer zeroed": lambda b: b.__setitem__(slice(footer, footer + 29), bytes(29)),
        "header zeroed": lambda b: b.__setitem__(slice(8, 60), bytes(52)),
    }
    for what, damage in variants.items():
        b = bytearray(data)
        damage(b)
        broken.write_bytes(bytes(b))
        assert _check_read(broken, baseline) == "identical", what  # the data section is intact
        rec = load_recording(broken, segments=False)
        assert rec.damage, f"{what}: not reported"
        assert rec.metadata  # the run description and summary metadata, found by the scan


# --------------------------------------------------------------------------------------------------
# Case 8: recovery resynchronises and rebuilds lost schemas and channels
# --------------------------------------------------------------------------------------------------

def test_recover_rebuilds_the_channels_of_a_lost_first_chunk_and_keeps_every_intact_message(files, tmp_path):
    _d, sweep, _cal, _cj = files
    data = sweep.read_bytes()
    chunks = _chunks(sweep)
    first = chunks[0]
    b = bytearray(data)
    b[first.offset + first.length // 2:first.offset + first.length // 2 + 64] = bytes(64)
    # with the summary (it holds the channels) and without it (recorder killed: the wire schema rebuilds them)
    for name, blob in (("summary", bytes(b)), ("truncated", bytes(b[:chunks[-1].offset]))):
        broken = tmp_path / f"first-{name}.mcap"
        broken.write_bytes(blob)
        out = tmp_path / f"fixed-{name}.mcap"
        report = recover(broken, out)
        expected = _total_messages(sweep) - first.messages
        if name == "truncated":
            expected -= chunks[-1].messages  # cut before the last chunk
            assert report.rebuilt_channels, "the lost channels were not rebuilt"
        assert report.chunks_damaged == 1 and report.damage
        assert report.total_messages == expected > 0
        assert report.unattributed_messages == 0
        baseline = _messages(sweep)
        got = _messages(out)
        assert all(baseline[k] == v for k, v in got.items())
        assert len(got) == expected


def test_recover_goes_on_after_a_corrupted_chunk_length(files, tmp_path):
    _d, sweep, _cal, _cj = files
    data = sweep.read_bytes()
    chunks = _chunks(sweep)
    for victim, length in ((chunks[0], 1 << 33), (chunks[2], chunks[2].length - 100), (chunks[5], 3)):
        b = bytearray(data)
        b[victim.offset + 1:victim.offset + 9] = length.to_bytes(8, "little")
        broken = tmp_path / "len.mcap"
        broken.write_bytes(bytes(b))
        out = tmp_path / "len-fixed.mcap"
        report = recover(broken, out, force=True)
        assert report.total_messages == _total_messages(sweep) - victim.messages
        assert report.chunks_damaged == 1 and report.chunks_recovered == len(chunks) - 1
        assert report.data_section_complete


# --------------------------------------------------------------------------------------------------
# Case 9: files at the edges
# --------------------------------------------------------------------------------------------------

def test_recover_onto_a_hard_link_of_its_input_is_refused_and_the_input_kept(files, tmp_path):
    _d, sweep, _cal, _cj = files
    src = tmp_path / "in.mcap"
    src.write_bytes(sweep.read_bytes())
    before = src.read_bytes()
    link = tmp_path / "link.mcap"
    os.link(src, link)
    with pytest.raises(RecoverError, match="the broken file itself"):
        recover(src, link, force=True)
    proc = _run("daq", "recover", str(src), str(link), "--force")
    assert proc.returncode == 4 and len(proc.stderr.strip().splitlines()) == 1 and str(link) in proc.stderr
    assert src.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary file left


def test_lco_on_a_recording_with_a_missing_chunk_analyses_the_intact_dwells(files, tmp_path):
    d, sweep, _cal, cal_json = files
    chunks = _chunks(sweep)
    from analysis.cli import main

    whole = _lco(main, sweep, cal_json)
    assert len(whole["dwells"]) == 4 and whole["skipped_dwells"] == []
    # the chunk in the middle of the 48 m/s dwell (settled from about 59 s to 70 s)
    victim = next(c for c in chunks if c.start_ns / 1e9 > 59.0)
    b = bytearray(sweep.read_bytes())
    b[victim.offset + victim.length // 2] ^= 0x01
    broken = tmp_path / "hole.mcap"
    broken.write_bytes(bytes(b))
    fixed = tmp_path / "hole-fixed.mcap"
    assert recover(broken, fixed).chunks_damaged == 1
    for path in (fixed, broken):  # recovered (a sequence gap), or read directly (the damaged chunk skipped)
        part = _lco(main, path, cal_json)
        skipped = part["skipped_dwells"]
        assert [s["speed_mps"] for s in skipped] == [48.0]
        assert skipped[0]["status"].startswith("skipped")
        lost = skipped[0]["lost_spans_s"]
        assert lost and lost[0][0] <= victim.end_ns / 1e9 and victim.start_ns / 1e9 <= lost[-1][1]
        by_speed = {r["speed_mps"]: r for r in whole["dwells"]}
        assert [r["speed_mps"] for r in part["dwells"]] == [40.0, 44.0, 52.0]
        for r in part["dwells"]:  # the intact dwells: the same numbers as from the undamaged file
            same = {k: v for k, v in by_speed[r["speed_mps"]].items() if k != "source"}
            assert {k: v for k, v in r.items() if k != "source"} == same


def _lco(main, path: Path, cal_json: Path) -> dict:
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["lco", str(path), "--calibration", str(cal_json), "--json"]) == 0
    return json.loads(buf.getvalue())


# --------------------------------------------------------------------------------------------------
# Case 10: one line and a classed exit code, never a traceback (the CLIs as subprocesses)
# --------------------------------------------------------------------------------------------------

def _run(*argv: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).parent / argv[0]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([str(exe), *argv[1:]], capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)


def _corrupt_files(files, tmp_path) -> dict[str, Path]:
    _d, sweep, cal, _cj = files
    data = sweep.read_bytes()
    chunks = _chunks(sweep)
    size = len(data)
    footer = size - 8 - 29
    summary_start = int.from_bytes(data[footer + 9:footer + 17], "little")
    out = {}

    def write(name: str, b: bytes | bytearray) -> None:
        p = tmp_path / f"{name}.mcap"
        p.write_bytes(bytes(b))
        out[name] = p

    b = bytearray(data)
    c = chunks[2]
    b[c.offset + 60:c.offset + 200] = bytes(140)  # zstd data: ZstdError before
    write("zstd", b)
    b = bytearray(data)
    b[summary_start + 1:summary_start + 9] = (1 << 50).to_bytes(8, "little")  # RecordLengthLimitExceeded
    write("summary", b)
    b = bytearray(data)
    b[8:8 + 9 + 40] = bytes(49)
    write("header", b)
    cdata = bytearray(cal.read_bytes())
    cc = _chunks(cal)[1]
    cdata[cc.offset + cc.length // 2:cc.offset + cc.length // 2 + 32] = bytes(32)
    write("cal-zstd", cdata)
    return out


def _one_line(proc: subprocess.CompletedProcess, path: Path) -> None:
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if line]
    assert lines and all(path.name in line for line in lines), proc.stderr


def test_cli_corrupt_files_give_one_line_per_problem_and_a_classed_exit_code(files, tmp_path, capsys):
    _d, sweep, cal, cal_json = files
    bad = _corrupt_files(files, tmp_path)
    from analysis.cli import main as analysis_main

    for name in ("zstd", "summary", "header"):
        proc = _run("daq", "info", str(bad[name]))
        _one_line(proc, bad[name])
        assert proc.returncode == 3, (name, proc.stderr)  # damaged: described, damage listed
        assert "damaged" in proc.stderr
        argv = ["lco", str(bad[name]), "--calibration", str(cal_json), "--json"]
        if name == "summary":  # one of them through the console script, the others in this process
            proc = _run("analysis", *argv)
            code, out, err = proc.returncode, proc.stdout, proc.stderr
        else:
            code = analysis_main(argv)
            out, err = capsys.readouterr()
        assert "Traceback" not in err and code == 0, (name, err)
        result = json.loads(out)
        assert len(result["dwells"]) + len(result["skipped_dwells"]) == 4
    proc = _run("daq", "info", str(sweep))
    assert proc.returncode == 0 and proc.stderr == ""
    # the calibration recording with a damaged chunk: calibrated from the intact data, or refused as damaged
    proc = _run("analysis", "calibrate", str(bad["cal-zstd"]), "--out", str(tmp_path / "c.json"), "--json")
    assert "Traceback" not in proc.stderr
    if proc.returncode == 0:
        assert json.loads(proc.stdout)["accelerometer_sensitivity_v_per_mps"] == pytest.approx(
            json.loads(cal_json.read_text())["accelerometer_sensitivity_v_per_mps"], rel=1e-3)
    else:
        assert proc.returncode == 3 and len(proc.stderr.strip().splitlines()) == 2  # warning + the error
    # recover on a zeroed header: everything comes back
    out = tmp_path / "from-header.mcap"
    proc = _run("daq", "recover", str(bad["header"]), str(out), "--json")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    assert json.loads(proc.stdout)["total_messages"] == len(load_recording(out).runs[0].events) + sum(
        ch.sequence.size for ch in load_recording(out).runs[0].sensors.values()) + \
        load_recording(out).runs[0].state.sequence.size + 1
    assert _messages(out) == _messages(sweep)
    # not a recording at all, and a missing file: exit 2; an output that exists: exit 4
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"\x89MCAP0\r\n" + bytes(64))
    for argv, code in ((("daq", "info", str(garbage)), 2), (("daq", "recover", str(garbage), str(tmp_path / "g.mcap")), 2),
                       (("daq", "info", str(tmp_path / "none.mcap")), 2),
                       (("daq", "recover", str(sweep), str(cal)), 4)):
        proc = _run(*argv)
        assert proc.returncode == code, (argv, proc.returncode, proc.stderr)
        assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) >= 1
    for prog in ("daq", "analysis"):
        assert "exit status" in _run(prog, "--help").stdout


# --------------------------------------------------------------------------------------------------
# The wire decoders: arbitrary bytes give a decoded message or a classed WireError, never another exception
# --------------------------------------------------------------------------------------------------

_JSONISH = st.one_of(
    st.binary(max_size=512),
    st.integers(1, 3000).map(lambda n: ("[" * n + "]" * n).encode()),
    st.integers(1, 3000).map(lambda n: ('{"a":' * n + "1" + "}" * n).encode()),
    st.integers(4000, 6000).map(lambda n: ('{"ok": true, "state": {"x": ' + "9" * n + "}}").encode()),
    st.text(max_size=200).map(str.encode),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(max_size=2048), name=st.sampled_from(sorted(wire.MESSAGE_CLASSES)))
def test_every_wire_message_decoder_gives_a_message_or_a_wire_error(data, name):
    cls = wire.MESSAGE_CLASSES[name]
    try:
        m = wire.decode(cls, data)
    except wire.WireError:
        return
    assert isinstance(m, cls)


@settings(max_examples=200, deadline=None)
@given(data=_JSONISH)
def test_the_reply_decoder_gives_a_reply_or_a_command_error(data):
    try:
        obj = wire.decode_reply(data)
    except wire.CommandError:
        return
    assert isinstance(obj, dict) and isinstance(obj["ok"], bool)


@settings(max_examples=300, deadline=None)
@given(text=st.one_of(st.text(max_size=80), st.lists(st.sampled_from(["vwt", "default", "sensor", "strain", "truth",
                                                                      "*", "", "run", "a b"]), max_size=5).map("/".join)))
def test_key_and_encoding_parsers_give_a_result_or_a_wire_error(text):
    for parse in (wire.parse_key, wire.message_class_for_encoding, wire.message_class_for_key):
        try:
            parse(text)
        except wire.WireError:
            pass
