"""DAQ benchmark: recording throughput and the load time of a one-hour recording (prints ratios).

1. Live recording: the test-fixture publisher (tests/support/fixtures_publisher.py, publishing like the tunnel node:
   sequence-numbered protobuf blocks, BLOCK congestion control) runs in its own process as fast as it can;
   the recorder records it in this process through a real Zenoh session on loopback. Printed: simulated
   seconds recorded per wall second (real-time factor), messages per second, gaps (must be 0).
2. Writer alone: the recorder's write path (decode, bookkeeping, MCAP chunking, zstd) fed offline.
3. One hour of the default rig (2 kHz x 2 sensors in 0.1 s blocks, truth at 200 Hz x 10 modes, state at
   10 Hz), written with the recorder's writer, then loaded with daq.recording.reader: the ratio hour / load time.

4. The real tunnel node (``tunnel-sim run --fast``) recorded: its real-time factor and the gap count.

Usage (from the repository root): python -m benchmarks.bench_daq [--live-seconds 600] [--node-seconds 60] [--hour-seconds 3600] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import tests.support.fixtures_publisher as fx
from daq import wire
from daq.recording.reader import load_recording
from daq.recorder.recorder import Recorder, RecorderOptions
from daq.wire.session import open_session, zenoh_config

ROOT = Path(__file__).resolve().parents[1]

BLOCK_S = fx.BLOCK_SAMPLES / fx.SAMPLE_RATE_HZ


def bench_live(tmp: Path, sim_seconds: float) -> dict:
    blocks = int(round(sim_seconds / BLOCK_S))
    endpoint = fx.free_tcp_endpoint()
    session = open_session(zenoh_config(listen=[endpoint]))
    out = tmp / "live.mcap"
    first_last: list[float] = []

    def log(line: str) -> None:
        if "run " in line and " of rig " in line and not first_last:
            first_last.append(time.perf_counter())

    rec = Recorder(session, RecorderOptions(out=out, force=True), log=log)
    rec.start()
    t0 = time.perf_counter()
    pub = subprocess.Popen([sys.executable, str(ROOT / "tests" / "support" / "fixtures_publisher.py"), "--connect", endpoint,
                            "--blocks", str(blocks)], stdout=subprocess.PIPE, text=True)
    done = False
    while not done and pub.poll() is None:
        done = rec.wait(0.5)
    if not done:  # the publisher exited: give the last messages a moment
        done = rec.wait(10.0)
    t_end = time.perf_counter()
    summary = rec.stop()
    try:
        pub_out, _ = pub.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        pub.kill()
        pub_out, _ = pub.communicate()
    session.close()
    if pub.returncode != 0:
        raise RuntimeError(f"the fixture publisher failed (exit code {pub.returncode})")
    start = first_last[0] if first_last else t0
    wall = t_end - start
    n_msgs = sum(summary.messages.values())
    return {"done": done, "blocks": blocks, "sim_seconds": blocks * BLOCK_S, "wall_seconds": wall,
            "real_time_factor": blocks * BLOCK_S / wall, "messages_per_s": n_msgs / wall,
            "gaps": len(summary.gaps), "messages": n_msgs, "expected_messages": blocks * 4 + 3,
            "queue_high_watermark": summary.queue_high_watermark, "publisher": json.loads(pub_out.strip() or "{}")}


def bench_node(tmp: Path, sim_seconds: float) -> dict:
    """The real tunnel node in fast mode (its own process) recorded by this process."""
    endpoint = fx.free_tcp_endpoint()
    session = open_session(zenoh_config(connect=[endpoint]))
    out = tmp / "node.mcap"
    rec = Recorder(session, RecorderOptions(out=out, force=True), log=lambda _l: None)
    rec.start()
    node = subprocess.Popen([str(Path(sys.executable).parent / "tunnel-sim"), "run", "--fast", "--speed", "40",
                             "--duration", str(sim_seconds), "--listen", endpoint, "--wait-subscriber", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    done = False
    while not done and node.poll() is None:
        done = rec.wait(0.5)
    if not done:
        done = rec.wait(10.0)
    summary = rec.stop()
    node_out, _ = node.communicate(timeout=60)
    session.close()
    finished = json.loads([line for line in node_out.splitlines() if '"finished"' in line][-1])
    return {"done": done, "sim_seconds": finished["sim_time_s"], "node_wall_s": finished["wall_time_s"],
            "node_real_time_factor": finished["real_time_factor"], "blocks": finished["blocks"],
            "messages": sum(summary.messages.values()), "gaps": len(summary.gaps),
            "strain_blocks": summary.messages.get(wire.sensor_key("default", "strain"), 0),
            "queue_high_watermark": summary.queue_high_watermark}


def write_synthetic(out: Path, sim_seconds: float, prebuilt: bool = False) -> dict:
    """Write ``sim_seconds`` of the default rig with the recorder's writer; returns timings."""
    blocks = int(round(sim_seconds / BLOCK_S))
    rec = Recorder(None, RecorderOptions(out=out, force=True), log=lambda _l: None)
    rec.start()
    info = wire.RunInfo(rig="default", run_id="synthetic-hour", node="bench", n_modes=fx.N_MODES,
                        schema_version=wire.SCHEMA_VERSION)
    rec.write_sample(wire.run_key("default"), info.SerializeToString())
    t_build = 0.0
    t_write = 0.0
    for k in range(blocks):
        tb = time.perf_counter()
        msgs = [(key, m.SerializeToString()) for key, m in fx.block_messages("default", "synthetic-hour", k)]
        tw = time.perf_counter()
        for key, data in msgs:
            rec.write_sample(key, data, publish_time_ns=k * 100_000_000)
        t_build += tw - tb
        t_write += time.perf_counter() - tw
    rec.stop()
    return {"blocks": blocks, "messages": blocks * 4 + 1, "build_seconds": t_build, "write_seconds": t_write,
            "bytes": out.stat().st_size}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--live-seconds", type=float, default=600.0, help="simulated seconds published in the live test")
    ap.add_argument("--node-seconds", type=float, default=60.0,
                    help="simulated seconds of the real tunnel node in fast mode (0: skip)")
    ap.add_argument("--hour-seconds", type=float, default=3600.0, help="length of the synthetic recording, s")
    ap.add_argument("--keep", type=Path, default=None, help="directory to keep the files in")
    a = ap.parse_args()
    tmp_ctx = tempfile.TemporaryDirectory() if a.keep is None else None
    tmp = Path(tmp_ctx.name) if tmp_ctx else a.keep
    tmp.mkdir(parents=True, exist_ok=True)

    live = bench_live(tmp, a.live_seconds)
    print(f"live recording: {live['sim_seconds']:.0f} s of the default rig in {live['wall_seconds']:.2f} s wall: "
          f"real-time factor {live['real_time_factor']:.1f}x, {live['messages_per_s']:.0f} msg/s, "
          f"{live['messages']}/{live['expected_messages']} messages, gaps {live['gaps']}, "
          f"queue high-water {live['queue_high_watermark']}")

    if a.node_seconds > 0:
        node = bench_node(tmp, a.node_seconds)
        print(f"real tunnel node, fast mode: {node['sim_seconds']:.0f} s simulated in {node['node_wall_s']:.1f} s "
              f"(node real-time factor {node['node_real_time_factor']:.1f}x) recorded with "
              f"{node['strain_blocks']}/{node['blocks']} strain blocks, {node['messages']} messages, "
              f"gaps {node['gaps']}, queue high-water {node['queue_high_watermark']}")

    hour = tmp / "hour.mcap"
    w = write_synthetic(hour, a.hour_seconds)
    print(f"writer alone: {w['messages']} messages in {w['write_seconds']:.2f} s "
          f"({w['messages'] / w['write_seconds']:.0f} msg/s, real-time factor "
          f"{a.hour_seconds / w['write_seconds']:.0f}x); file {w['bytes'] / 1e6:.1f} MB "
          f"(message building by the fixture: {w['build_seconds']:.1f} s, not counted)")

    t = time.perf_counter()
    rec = load_recording(hour)
    load_s = time.perf_counter() - t
    run = rec.run()
    n_samples = sum(ch.values_v.size for ch in run.sensors.values())
    print(f"load: {a.hour_seconds:.0f} s recording ({n_samples} sensor samples, truth {run.truth.q_modal.shape}, "
          f"{run.state.t_s.size} states) in {load_s:.2f} s: hour / load time = {a.hour_seconds / load_s:.0f}")
    t = time.perf_counter()
    load_recording(hour, include_truth=False)
    load_nt = time.perf_counter() - t
    print(f"load without truth: {load_nt:.2f} s: ratio {a.hour_seconds / load_nt:.0f}")
    if tmp_ctx:
        tmp_ctx.cleanup()
    return 0 if live["gaps"] == 0 and live["messages"] == live["expected_messages"] else 1


if __name__ == "__main__":
    sys.exit(main())
