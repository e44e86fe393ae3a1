"""A tunnel node and a DAQ recorder started from Python, talking over Zenoh on loopback; then the recording opened.

The node flies a short script (start the tunnel at 30 m/s, 0 deg, for 4 s of simulated time, fast clock); the
recorder writes ``loopback.mcap`` in the current directory and stops when the run ends. About 20 s::

    python node_and_recorder.py
"""

from __future__ import annotations

import socket
import threading
from pathlib import Path

from analysis import open_recording
from daq import Recorder, RecorderOptions, open_session, zenoh_config
from tunnel_sim import RigSimulation, SimConfig, TunnelNode, build_setup, parse_script


def free_loopback_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


endpoint = free_loopback_endpoint()
out = Path("loopback.mcap")

cfg = SimConfig()
sim = RigSimulation(build_setup(cfg), seed=1)  # the rig: wing, tunnel, instruments, DAQ card
script = parse_script([{"t_s": 0.0, "action": "set_speed", "speed_mps": 30.0},
                       {"t_s": 0.0, "action": "start"}])

node_session = open_session(zenoh_config(listen=[endpoint]))
recorder_session = open_session(zenoh_config(connect=[endpoint]))
try:
    recorder = Recorder(recorder_session, RecorderOptions(out=out, rig="default", force=True), log=print)
    recorder.start()  # subscribes to vwt/default/**; ends the file when the run ends
    # wait_subscriber_s: the node waits (up to 10 s) for the recorder to match before its first block
    node = TunnelNode(node_session, sim, rig="default", fast=True, duration_s=4.0, script=script,
                      wait_subscriber_s=10.0)
    thread = threading.Thread(target=node.run)
    thread.start()
    thread.join(120.0)
    if not recorder.wait(30.0):
        print("the recorder did not see the run end; stopping it")
    summary = recorder.stop()
    print("recorder:", summary.end_reason if hasattr(summary, "end_reason") else summary)
finally:
    node_session.close()
    recorder_session.close()

rec = open_recording(out)
run = rec.run()
print(f"{out}: run {run.run_id}, channels {rec.channels}, "
      f"{run.accelerometer_v.values.size} accelerometer samples at {run.accelerometer_v.sample_rate_hz:g} Hz, "
      f"turbulence intensity {run.turbulence_intensity}, accelerometer at "
      f"({run.instruments['accelerometer']['x_m']}, {run.instruments['accelerometer']['y_m']}) m")
