"""The DAQ node: records a tunnel node's Zenoh channels to MCAP, reads them back, recovers broken files.

Rooms (``docs/ARCHITECTURE.md``), bottom up: :mod:`daq.wire` (the contract shared with the tunnel node: messages,
keys, encodings, commands, Zenoh session defaults, strict JSON), :mod:`daq.recording` (the MCAP file, the reader,
recover, info), :mod:`daq.recorder` (the recorder node) and :mod:`daq.cli` (the ``daq`` command line). The
replay into Rerun and the live monitor (``daq replay``, ``daq monitor``) are the :mod:`viewer` package's.
"""

from daq.moved import install as _install_moved

_MOVED_MODULES: dict[str, str] = {
    "daq.info": "daq.recording.info",
    "daq.mcap_layout": "daq.recording.layout",
    "daq.mcap_records": "daq.recording.records",
    "daq.mcap_scan": "daq.recording.scan",
    "daq.mcapfile": "daq.recording.mcapfile",
    "daq.message_stream": "daq.recording.message_stream",
    "daq.monitor": "viewer.monitor.live",
    "daq.monitor_cli": "viewer.cli.monitor",
    "daq.monitor_run": "viewer.monitor.run_state",
    "daq.monitor_spectrum": "viewer.monitor.spectrum",
    "daq.reader": "daq.recording.reader",
    "daq.recorder_dispatch": "daq.recorder.dispatch",
    "daq.recorder_files": "daq.recorder.files",
    "daq.recorder_intake": "daq.recorder.intake",
    "daq.recorder_quarantine": "daq.recorder.quarantine",
    "daq.recorder_trust": "daq.recorder.trust",
    "daq.recording_types": "daq.recording.types",
    "daq.recordings_home": "daq.recording.home",
    "daq.recover": "daq.recording.recover",
    "daq.replay": "viewer.replay.convert",
    "daq.replay_cli": "viewer.cli.replay",
    "daq.rerun_layout": "viewer.replay.layout",
    "daq.rerun_log": "viewer.replay.log",
    "daq.rerun_plate": "viewer.replay.plate",
    "daq.schema_compat": "daq.recording.schema_compat",
    "daq.segments": "daq.recording.segments",
    "daq.sequence": "daq.recording.sequence",
    "daq.session": "daq.wire.session",
    "daq.source_binding": "daq.recorder.source_binding",
    "daq.strict_json": "daq.wire.strict_json",
    "daq.validation": "daq.recording.validation",
    "daq.wire_commands": "daq.wire.commands",
    "daq.wire_encoding": "daq.wire.encoding",
    "daq.wire_keys": "daq.wire.keys",
    "daq.wire_messages": "daq.wire.messages",
}
"""Old dotted paths of the flat layout -> their new rooms; importing an old path names the new one."""

_install_moved(_MOVED_MODULES)

# Public names, loaded on first use (PEP 562): importing the package stays cheap.

from typing import TYPE_CHECKING as _TYPE_CHECKING

from daq.faces import lazy_face as _lazy_face

if _TYPE_CHECKING:
    from daq.recording.reader import load_recording
    from daq.recording.types import McapRecording, Run
    from daq.recording.info import describe
    from daq.recorder.recorder import Recorder
    from daq.recorder.files import RecorderOptions
    from daq.wire.session import open_session, zenoh_config

_PUBLIC_MODULE_OF = {
    "load_recording": "recording.reader",
    "McapRecording": "recording.types",
    "Run": "recording.types",
    "describe": "recording.info",
    "Recorder": "recorder.recorder",
    "RecorderOptions": "recorder.files",
    "open_session": "wire.session",
    "zenoh_config": "wire.session",
}

__all__ = [
    "load_recording",
    "McapRecording",
    "Run",
    "describe",
    "Recorder",
    "RecorderOptions",
    "open_session",
    "zenoh_config",
]


__getattr__, __dir__ = _lazy_face(globals(), _PUBLIC_MODULE_OF)
