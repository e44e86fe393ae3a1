"""Offline analysis that mirrors the experiment (Attar, Dowell & Tang, Sections 3-4).

Pure library on numpy arrays; the recording format is known only to :mod:`analysis.inputs.daq_input` and the command
line (:mod:`analysis.cli`, ``analysis calibrate | lco | flutter | report``) is a thin shell.

==============================  ==========================================================================
module                          concept
==============================  ==========================================================================
inputs.recording                the input types: Signal, TunnelStateSeries, Event, Recording (one run)
inputs.daq_input                daq.recording.reader runs -> Recording
calibration.factors             accelerometer sensitivity (piston), strain factor (static load), Calibration
calibration.io                  the calibration file (JSON)
calibration.records             finding the fixture records in a recording from its events
processing.conditioning         volts -> velocity -> displacement (FFT integration), strain -> static deflection
processing.segmentation         settled dwells of a sweep from the tunnel state and the events
processing.spectra              amplitude spectrum, Welch PSD, interpolated peaks, harmonic ratios
processing.lco                  per-dwell amplitude in thicknesses, frequency, harmonics, LCO/buffeting decision
processing.damping              damping of a mode from its random (turbulence-excited) response
processing.onset                flutter onset per angle; subcritical zero-damping extrapolation
report.pipeline                 the sweep analysis: dwells -> responses -> onset per angle
report.theory                   the theory data set to overlay (tunnel-sim theory output)
report.plots, report.document   the paper's figures (PNG) and the Markdown report
data                            open_recording -> RecordingFile; every sample as a table, pandas, xarray, a file
prediction                      modes identified per dwell (SSI-cov), flutter predicted from subcritical dwells
cli                             ``analysis calibrate | lco | flutter | report | export`` (thin shell)
==============================  ==========================================================================

The names a user imports are exported here (``from analysis import open_recording, analyse_dwells``), see
docs/API.md; they load on first use.
"""

# Public names, loaded on first use (PEP 562): importing the package stays cheap.

from typing import TYPE_CHECKING as _TYPE_CHECKING

from daq.faces import lazy_face as _lazy_face

if _TYPE_CHECKING:
    from analysis.data.opened import open_recording, RecordingFile
    from analysis.inputs.recording import Recording, Signal, TunnelStateSeries, Event, AnalysisInputError
    from analysis.calibration.factors import Calibration
    from analysis.calibration.io import load_calibration, save_calibration
    from analysis.calibration.records import calibrate_recording
    from analysis.processing.segmentation import Dwell, find_dwells
    from analysis.processing.spectra import amplitude_spectrum, welch_psd
    from analysis.report.pipeline import AnalysisSettings, DwellResult, AngleResult, analyse_dwells, analyse_flutter
    from analysis.report.theory import TheoryData, load_theory
    from analysis.report.document import write_report
    from analysis.data.samples import SampleTable, sample_table
    from analysis.data.export import export_table
    from analysis.data.frames import MissingOptionalDependency
    from analysis.report.figure_data import dwell_series, normalised_amplitude_data, onset_data
    from analysis.prediction.identify import IdentifiedMode, DwellIdentification, identify_dwell
    from analysis.prediction.predict import predict_flutter
    from analysis.prediction.result import FlutterPrediction
    from analysis.prediction.recording import predict_from_recording

_PUBLIC_MODULE_OF = {
    "open_recording": "data.opened",
    "RecordingFile": "data.opened",
    "Recording": "inputs.recording",
    "Signal": "inputs.recording",
    "TunnelStateSeries": "inputs.recording",
    "Event": "inputs.recording",
    "AnalysisInputError": "inputs.recording",
    "Calibration": "calibration.factors",
    "load_calibration": "calibration.io",
    "save_calibration": "calibration.io",
    "calibrate_recording": "calibration.records",
    "Dwell": "processing.segmentation",
    "find_dwells": "processing.segmentation",
    "amplitude_spectrum": "processing.spectra",
    "welch_psd": "processing.spectra",
    "AnalysisSettings": "report.pipeline",
    "DwellResult": "report.pipeline",
    "AngleResult": "report.pipeline",
    "analyse_dwells": "report.pipeline",
    "analyse_flutter": "report.pipeline",
    "TheoryData": "report.theory",
    "load_theory": "report.theory",
    "write_report": "report.document",
    "SampleTable": "data.samples",
    "sample_table": "data.samples",
    "export_table": "data.export",
    "MissingOptionalDependency": "data.frames",
    "dwell_series": "report.figure_data",
    "normalised_amplitude_data": "report.figure_data",
    "onset_data": "report.figure_data",
    "IdentifiedMode": "prediction.identify",
    "DwellIdentification": "prediction.identify",
    "identify_dwell": "prediction.identify",
    "FlutterPrediction": "prediction.result",
    "predict_flutter": "prediction.predict",
    "predict_from_recording": "prediction.recording",
}

__all__ = [
    "open_recording",
    "RecordingFile",
    "Recording",
    "Signal",
    "TunnelStateSeries",
    "Event",
    "AnalysisInputError",
    "Calibration",
    "load_calibration",
    "save_calibration",
    "calibrate_recording",
    "Dwell",
    "find_dwells",
    "amplitude_spectrum",
    "welch_psd",
    "AnalysisSettings",
    "DwellResult",
    "AngleResult",
    "analyse_dwells",
    "analyse_flutter",
    "IdentifiedMode",
    "DwellIdentification",
    "identify_dwell",
    "FlutterPrediction",
    "predict_flutter",
    "predict_from_recording",
    "TheoryData",
    "load_theory",
    "write_report",
    "SampleTable",
    "sample_table",
    "export_table",
    "MissingOptionalDependency",
    "dwell_series",
    "normalised_amplitude_data",
    "onset_data",
]


__getattr__, __dir__ = _lazy_face(globals(), _PUBLIC_MODULE_OF)
