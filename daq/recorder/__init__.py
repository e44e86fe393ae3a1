"""The recorder: Zenoh callbacks into a bounded queue (intake), each message checked and written into the
open segment (dispatch), runs bound to the session that started them (trust, source_binding), foreign and
rejected samples (quarantine), its options and locked MCAP segments (files), its lifecycle (recorder).

Uses :mod:`daq.recording` and :mod:`daq.wire`; never the physics or the analysis.
"""

__all__: list[str] = []

_OLD_MODULE_NAMES = frozenset({"RecorderOptions", "Gap", "SequenceTracker", "SegmentSummary", "RecordingSummary",
                               "Recorder", "segment_path", "existing_segments", "record", "RecorderError"})
"""The public names of the flat layout's ``daq.recorder`` module, which is now this package's ``recorder``."""


def __getattr__(name: str) -> object:
    if name in _OLD_MODULE_NAMES:
        raise ImportError(f"daq.recorder.{name} moved to daq.recorder.recorder.{name} (see docs/ARCHITECTURE.md)",
                          name=__name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
