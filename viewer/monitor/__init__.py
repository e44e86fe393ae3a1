"""The live monitor: a rig's Zenoh channels into the replay's Rerun layout (live), its options and a run's
state (run_state), the accelerometer's spectrum of the last window (spectrum).
"""

__all__: list[str] = []
