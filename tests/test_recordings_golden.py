"""Golden tests: the shipped sample recording reads, and analyses, the same with today's code.

``recordings/samples/alpha0-onset/recording.mcap`` was made once with the product (see
``recordings/samples/README.md``: a calibration and a 42-52 m/s sweep at 0 deg, ROM aerodynamics, seed 1, wire
schema v1). The expected values below were computed ONCE from that file (by ``daq.recording.reader.load_recording`` and
``analysis calibrate/lco/flutter`` at the commit that added it) and typed in here as the golden reference: they
are not predictions of the physics but a record of what the file holds and what the analysis made of it. That
is the point of a golden test: the day a change to the wire schema, the reader or the analysis makes them fail,
the change altered how every existing recording reads, and that must be a decision, not an accident.

- Decoded content (run id, rig, per-channel sample counts, first/last sample times, SHA-256 of the decoded
  sample arrays, the event sequence) is asserted EXACTLY: a reader of schema v1 must return the published
  float32 volts bit for bit.
- Analysis numbers carry tolerances of the size of the measurement's own resolution: the calibration factors
  within their stated 1-sigma uncertainty (1.5e-4 V/(m/s), 6e-5 m/V), the LCO amplitude within 2 % and the
  frequency within 0.1 Hz (half the dwell's FFT bin, 0.21 Hz). An analysis change that moves them further has
  changed the results of every recording ever made: say so in its commit.

Deliberate regeneration (a format bump, or a new sample):
1. If the wire schema changed incompatibly: bump ``daq.wire.SCHEMA_VERSION`` (new package ``vwt.wire.v<N>``),
   keep this sample and this test as the fixture of the old version (the reader must still read it: add the
   old version's decoder and keep it in ``daq.recording.schema_compat.SUPPORTED_SCHEMA_VERSIONS``), and add a new sample
   directory with its own golden test.
2. Otherwise run ``recordings/samples/make_sample.sh``, then recompute the values with the snippet in
   ``recordings/samples/README.md`` ("Golden values") and replace them below in the same commit.

The test also checks the compatibility rule of ``docs/RECORDING_FORMAT.md`` on small hand-made files: a file
claiming a newer schema is refused with a one-line message by the reader, the analysis and the replay, and
described (not decoded) by ``daq info``; a v1 file with an unknown field and an unknown topic (compatible
additions) reads as before.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer

from daq import wire
from daq.recording.reader import load_recording
from daq.recording.schema_compat import SUPPORTED_SCHEMA_VERSIONS, UnsupportedSchemaError

SAMPLE_DIR = Path(__file__).resolve().parent.parent / "recordings" / "samples" / "alpha0-onset"
SAMPLE = SAMPLE_DIR / "recording.mcap"

# ---- golden reference: decoded content (exact) -------------------------------------------------------
RUN_ID = "campaign-default-seed1"
RIG = "default"
N_BLOCKS = 1410  # 0.1 s blocks over 141 s of simulation
SENSOR_SAMPLES = 282000  # per channel, 2 kHz
SENSOR_LAST_T_S = 140.9995
SENSOR_SHA256 = {
    "accelerometer": "6f980b751c0b29b348dd7bbc4a613f4f23e594accbf159d2701de7036185373a",
    "strain": "4cc0889a03ffe952486465768db870d1448761419dac6385f24e9eb668189cd3",
}
SENSOR_SUM_ABS_V = {"accelerometer": 168374.05792236328, "strain": 108735.56091308594}
TRUTH_SAMPLES, N_MODES = 28200, 10
TRUTH_Q_SHA256 = "a91eff60816e505e6c6b742a2ea14c7eb2cbf90de6e976864bc1aca5ca767d51"
SPEED_SET_POINTS_MPS = [0.0, 42.0, 44.0, 46.0, 48.0, 50.0, 52.0]
EVENT_KINDS = (["run_start"] + ["state_change", "calibration", "command"] + ["state_change", "command"]
               + ["state_change", "calibration", "command"] + ["calibration", "state_change", "command"]
               + ["command", "command", "state_change", "command"] + ["command"] * 5
               + ["state_change", "command", "run_end", "command"])
EVENT_TIMES_S = [0, 6, 6, 6, 12, 12, 18, 18, 18, 24, 24, 24, 30, 30, 30, 30, 45, 60, 75, 90, 105, 120, 120, 141, 141]

# ---- golden reference: analysis numbers (tolerances in the module docstring) ----------------------------
SENSITIVITY_V_PER_MPS, SENSITIVITY_TOL = 1.0000131581369147, 1.5e-4
STRAIN_FACTOR_M_PER_V, STRAIN_FACTOR_TOL = -0.03626481014133846, 6e-5
LCO_DWELLS = [  # speed m/s, is_lco, amplitude/h, frequency Hz (the 42 m/s dwell is the fan's spin-up: no window)
    (44.0, False, 1.9728579001332451, 24.0423878783907),
    (46.0, False, 3.1346453418711686, 23.761490215896),
    (48.0, True, 4.509120359795825, 23.873194906433586),
    (50.0, True, 6.05249852187275, 24.916164833929354),
    (52.0, True, 7.885973751933292, 25.536414379244974),
]
AMPLITUDE_REL_TOL, FREQUENCY_TOL_HZ = 0.02, 0.1
ONSET_SPEED_MPS = 48.0


def _sha256(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _cli(main, argv: list[str]) -> tuple[int, str]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(argv)
    return code, buf.getvalue()


@pytest.fixture(scope="module")
def sample_run():
    rec = load_recording(SAMPLE)
    assert len(rec.runs) == 1
    return rec, rec.runs[0]


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """``analysis calibrate`` then ``analysis lco --json`` and ``analysis flutter --json`` on the sample."""
    from analysis.cli import main

    cal = tmp_path_factory.mktemp("golden") / "calibration.json"
    code, _ = _cli(main, ["calibrate", str(SAMPLE), "--out", str(cal)])
    assert code == 0
    code, lco = _cli(main, ["lco", str(SAMPLE), "--calibration", str(cal), "--json"])
    assert code == 0
    code, flutter = _cli(main, ["flutter", str(SAMPLE), "--calibration", str(cal), "--json"])
    assert code == 0
    return json.loads(cal.read_text())["calibration"], json.loads(lco), json.loads(flutter)


def test_sample_is_small_and_written_by_schema_v1():
    assert SAMPLE.stat().st_size < 5e6, "the shipped sample must stay a few MB (git size)"
    assert 1 in SUPPORTED_SCHEMA_VERSIONS  # the promise: v1 files stay readable
    rec = load_recording(SAMPLE)
    meta = dict(rec.metadata)["recording"]
    assert meta["schema_version"] == "1" and meta["recorder"] == "vwt-daq (wire schema v1)"


def test_decoded_run_identity(sample_run):
    _rec, run = sample_run
    assert (run.rig, run.run_id, run.instance) == (RIG, RUN_ID, 0)
    assert run.info is not None and run.info.schema_version == 1 and run.info.seed == 1
    assert run.info.n_modes == N_MODES and run.info.node == "tunnel"
    assert [i.name for i in run.info.instruments] == ["accelerometer", "strain"]
    assert run.gaps == []


def test_decoded_sensor_channels_bit_for_bit(sample_run):
    _rec, run = sample_run
    assert sorted(run.sensors) == ["accelerometer", "strain"]
    for name, ch in run.sensors.items():
        assert ch.values_v.dtype == np.float32 and ch.values_v.size == SENSOR_SAMPLES, name
        assert ch.sequence.tolist() == list(range(N_BLOCKS)), name
        assert ch.sample_period_s == 0.0005 and ch.t_s[0] == 0.0, name
        assert ch.t_s[-1] == pytest.approx(SENSOR_LAST_T_S, abs=1e-9), name
        assert ch.unit == "V" and ch.bits == 16, name
        assert _sha256(ch.values_v) == SENSOR_SHA256[name], f"{name}: decoded samples differ from the golden file"
        assert float(np.abs(ch.values_v).sum(dtype=np.float64)) == pytest.approx(SENSOR_SUM_ABS_V[name], rel=1e-12)


def test_decoded_truth_state_and_events(sample_run):
    _rec, run = sample_run
    truth = run.truth
    assert truth.q_modal.shape == (TRUTH_SAMPLES, N_MODES) and truth.t_s[-1] == pytest.approx(140.995, abs=1e-9)
    assert _sha256(truth.q_modal) == TRUTH_Q_SHA256
    state = run.state
    assert state.t_s.size == N_BLOCKS
    assert sorted(set(state.speed_set_mps.tolist())) == SPEED_SET_POINTS_MPS
    assert set(state.alpha_deg.tolist()) == {0.0}
    assert [e.sequence for e in run.events] == list(range(len(EVENT_KINDS)))
    assert [e.kind for e in run.events] == EVENT_KINDS
    assert [e.t_s for e in run.events] == [float(t) for t in EVENT_TIMES_S]
    cal = [e.payload for e in run.events if e.kind == "calibration"]
    assert cal[0]["fixture"] == "piston" and cal[0]["displacement_amplitude_m"] == 0.002
    assert cal[1]["fixture"] == "static_load" and cal[1]["tip_deflection_m"] == 0.01


def test_calibration_numbers(analysed):
    cal, _lco, _flutter = analysed
    assert cal["accelerometer_sensitivity_v_per_mps"] == pytest.approx(SENSITIVITY_V_PER_MPS, abs=SENSITIVITY_TOL)
    assert cal["strain_factor_m_per_v"] == pytest.approx(STRAIN_FACTOR_M_PER_V, abs=STRAIN_FACTOR_TOL)
    # the shipped calibration.json is what the analysis made of the sample
    shipped = json.loads((SAMPLE_DIR / "calibration.json").read_text())["calibration"]
    assert shipped["accelerometer_sensitivity_v_per_mps"] == pytest.approx(SENSITIVITY_V_PER_MPS, abs=1e-12)
    assert shipped["strain_factor_m_per_v"] == pytest.approx(STRAIN_FACTOR_M_PER_V, abs=1e-15)


def test_lco_amplitude_and_frequency_at_each_dwell(analysed):
    _cal, lco, flutter = analysed
    dwells = [d for d in lco["dwells"] if d["alpha_deg"] == 0.0]
    assert [d["speed_mps"] for d in dwells] == [s for s, *_ in LCO_DWELLS]
    for d, (speed, is_lco, amp, freq) in zip(dwells, LCO_DWELLS):
        assert d["is_lco"] is is_lco, speed
        assert d["amplitude_over_h"] == pytest.approx(amp, rel=AMPLITUDE_REL_TOL), speed
        assert d["frequency_hz"] == pytest.approx(freq, abs=FREQUENCY_TOL_HZ), speed
    (angle,) = flutter["angles"]
    assert angle["onset_speed_mps"] == ONSET_SPEED_MPS


def test_daq_info_says_the_sample_is_fully_supported():
    from daq.cli import main

    code, out = _cli(main, ["info", str(SAMPLE), "--json"])
    info = json.loads(out)
    assert code == 0
    assert info["schema_version"] == 1 and info["schema_version_source"] == "metadata"
    assert info["recorder"] == "vwt-daq (wire schema v1)" and info["fully_supported"] is True
    assert info["support"] == "full" and info["reader_schema_versions"] == sorted(SUPPORTED_SCHEMA_VERSIONS)
    code, text = _cli(main, ["info", str(SAMPLE)])
    assert "wire schema v1" in text and "fully supported" in text


# ---- the compatibility rule on hand-made files ------------------------------------------------------------

def _sensor_block_bytes(sequence: int) -> bytes:
    m = wire.SensorBlock(rig="default", run_id="r1", sequence=sequence, t0_s=0.1 * sequence,
                         sample_period_s=0.05, unit="V", bits=16)
    m.values.extend([0.5, -0.25])
    return m.SerializeToString()


def _write_mcap(path: Path, *, version: int, schema_name: str, messages: list[tuple[str, bytes]]) -> None:
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library=f"vwt-daq (wire schema v{version})")
        sid = w.register_schema(name=schema_name, encoding="protobuf", data=wire.FILE_DESCRIPTOR_SET)
        channels: dict[str, int] = {}
        for i, (topic, data) in enumerate(messages):
            if topic not in channels:
                channels[topic] = w.register_channel(topic=topic, message_encoding="protobuf", schema_id=sid)
            w.add_message(channel_id=channels[topic], log_time=i * 100_000_000, publish_time=0, data=data,
                          sequence=i)
        w.add_metadata("recording", {"recorder": f"vwt-daq (wire schema v{version})",
                                     "schema_version": str(version)})
        w.finish()


@pytest.fixture
def newer_file(tmp_path):
    newer = wire.SCHEMA_VERSION + 1
    path = tmp_path / "from-the-future.mcap"
    _write_mcap(path, version=newer, schema_name=f"vwt.wire.v{newer}.SensorBlock",
                messages=[("vwt/default/sensor/strain", _sensor_block_bytes(k)) for k in range(3)])
    return path, newer


def test_newer_schema_is_refused_by_the_reader_with_a_clear_message(newer_file):
    path, newer = newer_file
    with pytest.raises(UnsupportedSchemaError) as exc:
        load_recording(path)
    msg = str(exc.value)
    assert f"wire schema v{newer}" in msg and f"v{wire.SCHEMA_VERSION}" in msg and "upgrade" in msg
    assert "\n" not in msg


def test_newer_schema_is_described_but_not_decoded_by_daq_info(newer_file):
    from daq.cli import main

    path, newer = newer_file
    code, out = _cli(main, ["info", str(path), "--json"])
    info = json.loads(out)
    assert code == 0
    assert info["schema_version"] == newer and info["support"] == "newer" and info["fully_supported"] is False
    assert info["recorder"] == f"vwt-daq (wire schema v{newer})"
    assert info["messages"] == 3 and info["gaps"] == []  # counted from the index, not decoded
    code, text = _cli(main, ["info", str(path)])
    assert f"wire schema v{newer}" in text and "NOT supported" in text


def test_newer_schema_is_a_one_line_error_for_analysis_and_replay(newer_file, tmp_path, capsys):
    from analysis.cli import main as analysis_main
    from daq.cli import main as daq_main

    path, newer = newer_file
    assert analysis_main(["calibrate", str(path), "--out", str(tmp_path / "cal.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert f"wire schema v{newer}" in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert daq_main(["replay", str(path), "--save", str(tmp_path / "x.rrd"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert f"wire schema v{newer}" in err and "Traceback" not in err


def test_version_is_taken_from_the_schema_package_without_metadata(tmp_path):
    from mcap.reader import make_reader

    from daq.recording.schema_compat import schema_support

    path = tmp_path / "no-metadata.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="someone else's recorder")
        sid = w.register_schema(name="vwt.wire.v7.SensorBlock", encoding="protobuf", data=b"")
        w.register_channel(topic="vwt/default/sensor/strain", message_encoding="protobuf", schema_id=sid)
        w.finish()
    with open(path, "rb") as f:
        s = schema_support(make_reader(f))
    assert (s.schema_version, s.source, s.recorder, s.status) == (7, "schema", "someone else's recorder", "newer")
    with pytest.raises(UnsupportedSchemaError):
        load_recording(path)


def test_compatible_additions_read_as_before(tmp_path):
    """An unknown field, an unknown topic and an unknown enum value (what compatible v1 changes add) are skipped."""
    unknown_field = b"\xa0\x06\x2a"  # field 100, varint 42: not in this reader's SensorBlock
    plain = [("vwt/default/sensor/strain", _sensor_block_bytes(k)) for k in range(3)]
    new_kind = wire.Event(rig="default", run_id="r1", sequence=0, t_s=0.3, kind=99, text="a new kind of event")
    extended = [(t, d + unknown_field) for t, d in plain] + [("vwt/default/new_topic", b"\x08\x01"),
                                                             ("vwt/default/event", new_kind.SerializeToString())]
    a, b = tmp_path / "plain.mcap", tmp_path / "extended.mcap"
    _write_mcap(a, version=1, schema_name=f"{wire.PACKAGE}.SensorBlock", messages=plain)
    _write_mcap(b, version=1, schema_name=f"{wire.PACKAGE}.SensorBlock", messages=extended)
    ra, rb = load_recording(a).run(), load_recording(b).run()
    sa, sb = ra.sensors["strain"], rb.sensors["strain"]
    assert np.array_equal(sa.values_v, sb.values_v) and np.array_equal(sa.t_s, sb.t_s)
    assert sb.values_v.tolist() == [0.5, -0.25] * 3 and sb.sequence.tolist() == [0, 1, 2]
    assert [(e.kind, e.text) for e in rb.events] == [("unknown(99)", "a new kind of event")]
