"""Offline analysis that mirrors the experiment (Attar, Dowell & Tang, Sections 3-4).

Pure library on numpy arrays; the recording format is known only to :mod:`analysis.inputs.daq_input` and the command
line (:mod:`analysis.cli`, ``analysis calibrate | lco | flutter | report``) is a thin shell.

==============================  ==========================================================================
module                          concept
==============================  ==========================================================================
inputs.recording                the input types: Signal, TunnelStateSeries, Event, Recording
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
cli                             ``analysis calibrate | lco | flutter | report`` (thin shell)
==============================  ==========================================================================
"""
