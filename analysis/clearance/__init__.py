"""The analysis half of the clearance campaign (``tunnel-sim campaign --clearance``): a process that calibrates
from the calibration records and identifies and predicts after every dwell, from the ``.npz`` records the
campaign's link writes (:mod:`analysis.clearance.records`), over JSON lines on its stdin/stdout
(:mod:`analysis.clearance.service`). The same code as ``analysis calibrate`` and ``analysis predict-flutter``:
the records become an :class:`analysis.inputs.recording.Recording`.
"""

__all__: list[str] = []
