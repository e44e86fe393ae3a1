"""Issue 32, case 2: ``analysis lco`` reads a recording dwell by dwell; its memory does not grow with the length.

Two synthetic sweeps (real MCAP files from the DAQ's recorder) differ only in their number of dwells (4 and
16, same dwell length). The streamed analysis (:func:`analysis.inputs.daq_input.load_recordings` with
``stream=True``) must give exactly the results of the whole-file load, and its peak of traced allocations
(``tracemalloc``, which numpy reports to) must grow far less than the whole-file load's, which holds every sample.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from analysis.calibration.factors import Calibration
from analysis.inputs.daq_input import load_recordings
from analysis.report.pipeline import analyse_dwells
from support.synthetic import DwellSpec, synthetic_sweep
from support.synthetic_mcap import write_recording_mcap

H = 0.00239
CAL = Calibration(1.0, 1e-4, 0.3, 1.0 / 40.0, 1e-4, 0.0, H)


def _sweep(n_dwells: int, path):
    speeds = np.linspace(40.0, 52.0, n_dwells)
    specs = [DwellSpec(float(u), 0.0, (0.3 * H,) if u > 46 else (), 23.0, 27.0, 0.02, 0.05 * H, 0.0, 20.0)
             for u in speeds]
    return write_recording_mcap(synthetic_sweep(np.random.default_rng(3), specs), path)


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    d = tmp_path_factory.mktemp("stream")
    return _sweep(4, d / "short.mcap"), _sweep(16, d / "long.mcap")


def _peak_bytes(path, stream: bool) -> tuple[int, list]:
    tracemalloc.start()
    try:
        (rec,) = load_recordings(path, stream=stream)
        results = analyse_dwells(rec, CAL)
        del rec
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak, results


def test_streamed_analysis_gives_the_whole_load_results_exactly(sweeps):
    for path in sweeps:
        (whole,) = load_recordings(path)
        (streamed,) = load_recordings(path, stream=True)
        assert type(streamed.accelerometer_v).__name__ == "StreamedSignal"
        a, b = analyse_dwells(whole, CAL), analyse_dwells(streamed, CAL)
        assert [r.to_json() for r in a] == [r.to_json() for r in b]
        assert len(a) == (4 if path.name == "short.mcap" else 16)


def test_streamed_peak_does_not_grow_with_the_recording(sweeps):
    short, long = sweeps
    whole_short, _ = _peak_bytes(short, stream=False)
    whole_long, _ = _peak_bytes(long, stream=False)
    stream_short, _ = _peak_bytes(short, stream=True)
    stream_long, _ = _peak_bytes(long, stream=True)
    # the whole-file load holds every sample: its peak follows the length (the test can tell)
    assert whole_long / whole_short > 2.0, (whole_short, whole_long)
    # the streamed one holds a dwell's samples and a fixed number of chunks (3) and windows (4 per channel):
    # it grows only while those caches fill (the short file has fewer chunks than the cache holds)
    assert stream_long - stream_short < 0.3 * (whole_long - whole_short), (stream_short, stream_long)
    assert stream_long < 0.5 * whole_long


def test_window_reader_serves_the_samples_the_whole_load_has(sweeps):
    from daq.recording.reader import load_recording
    from daq.recording.reader import window_reader_for

    _, long = sweeps
    whole = load_recording(long, include_truth=False)
    lean = load_recording(long, include_truth=False, sensor_values=False)
    run = lean.runs[0]
    assert run.sensors["accelerometer"].values_v.size == 0
    np.testing.assert_array_equal(run.sensors["accelerometer"].block_samples,
                                  whole.runs[0].sensors["accelerometer"].block_samples)
    reader = window_reader_for(lean, run, 200)
    ch = whole.runs[0].sensors["strain"]
    for a, b in ((0.0, 3.0), (123.4567, 150.0), (200.0, 1e9)):
        t, v = reader.read("strain", a, b)
        sel = (ch.t_s >= a) & (ch.t_s < b)
        np.testing.assert_array_equal(t, ch.t_s[sel])
        np.testing.assert_array_equal(v, ch.values_v[sel])


def test_streamed_analysis_decodes_the_file_once(sweeps, tmp_path):
    """The samples decoded by the load's one pass are read back from its spill: the file itself is not read
    again (here it is gone before the dwells are analysed), and the results are the whole load's."""
    import shutil

    _, long = sweeps
    copy = tmp_path / long.name  # the same name: the results name their source
    shutil.copyfile(long, copy)
    (whole,) = load_recordings(long)
    (streamed,) = load_recordings(copy, stream=True)
    copy.unlink()
    assert [r.to_json() for r in analyse_dwells(streamed, CAL)] == [r.to_json() for r in analyse_dwells(whole, CAL)]
    assert streamed.accelerometer_v.reader.reads > 0


def test_spilled_windows_of_a_file_with_a_malformed_block_and_a_gap_are_the_whole_load_samples(tmp_path):
    """The spill serves exactly the blocks of the accounting: a short block (kept out) and a lost one (a gap)."""
    from daq.recording.reader import load_recording, window_reader_for
    from support.synthetic_mcap import write_recording_mcap

    specs = [DwellSpec(44.0, 0.0, (), 23.0, 27.0, 0.02, 0.05 * H, 0.0, 12.0)]
    path = write_recording_mcap(synthetic_sweep(np.random.default_rng(5), specs), tmp_path / "r.mcap",
                                block_values=lambda name, seq, v: v[:140] if (name, seq) == ("accelerometer", 11) else v,
                                drop=lambda kind, t: kind == "sensor" and 3.0 <= t < 3.1)
    whole = load_recording(path, include_truth=False).runs[0]
    lean = load_recording(path, include_truth=False, sensor_values=False)
    reader = window_reader_for(lean, lean.runs[0], 200)
    for name in ("accelerometer", "strain"):
        ch = whole.sensors[name]
        assert ch.malformed_sequence.size == (name == "accelerometer") and len(ch.gaps) == 1
        for a, b in ((0.0, 1.0), (0.3, 0.9), (0.95, 7.77), (5.0, 1e9), (-1.0, 0.0)):
            t, v = reader.read(name, a, b)
            sel = (ch.t_s >= a) & (ch.t_s < b)
            np.testing.assert_array_equal(t, ch.t_s[sel])
            np.testing.assert_array_equal(v, ch.values_v[sel])


def test_no_room_for_the_samples_temporary_file_is_a_classed_error_naming_it(sweeps, tmp_path, monkeypatch):
    import tempfile

    from analysis.inputs.recording import AnalysisInputError

    short, _ = sweeps
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "gone"))
    with pytest.raises(AnalysisInputError, match="cannot write the samples' temporary file .*set TMPDIR"):
        load_recordings(short, stream=True)
