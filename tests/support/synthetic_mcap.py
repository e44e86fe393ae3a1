"""Write a synthetic :class:`~analysis.inputs.recording.Recording` as a wire-schema MCAP file (tests, benchmark).

The messages are those of :mod:`daq.wire` (SensorBlock of 200 samples, TunnelState, Event, RunInfo with the
configuration TOML), written through the DAQ's own offline recorder (:class:`daq.recorder.recorder.Recorder` with
``session=None``), so the file is read back by :func:`daq.recording.reader.load_recording` exactly as a recording of
the real nodes would be. It is not the tunnel node: the signals are the synthetic ones of
:mod:`support.synthetic`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from analysis.inputs.recording import Recording
from daq.wire import strict_json

__all__ = ["write_recording_mcap"]


def write_recording_mcap(recording: Recording, out: str | Path, rig: str = "default", run_id: str = "synthetic-run",
                         block_samples: int = 200, range_v: float = 10.0, bits: int = 16,
                        chunk_size_bytes: int = 1024 * 1024, block_values: Callable | None = None,
                        drop: Callable[[str, float], bool] | None = None) -> Path:
    """Write ``recording`` to ``out`` (overwrites) and return the path.

    Sensor samples are assumed on a uniform clock; the configuration TOML of the RunInfo is the defaults
    updated with ``recording.description``. ``chunk_size_bytes``: the recorder's MCAP chunk size (smaller
    chunks: more of them, for the corruption tests). ``block_values(channel, sequence, values) -> values``
    changes what a sensor block carries (a faulty DAQ: blocks of the wrong length); ``drop(kind, t_s)``
    leaves out the sensor (kind ``"sensor"``), state and event messages it is true for (lost in a gap:
    their sequence numbers are missing, as on the wire).
    """
    from daq import wire
    from daq.recorder.recorder import Recorder, RecorderOptions
    from tunnel_sim.config_toml import config_from_dict, dump_toml

    out = Path(out)
    messages: list[tuple[float, int, str, bytes]] = []  # (time, order, key, bytes)
    info = wire.RunInfo(rig=rig, run_id=run_id, node="synthetic", description="tests/support/synthetic_mcap.py",
                        config_toml=dump_toml(config_from_dict(dict(recording.description))),
                        schema_version=wire.SCHEMA_VERSION)
    messages.append((-1.0, 0, wire.run_key(rig), info.SerializeToString()))
    lsb = 2.0 * range_v / 2**bits
    for name, sig in (("accelerometer", recording.accelerometer_v), ("strain", recording.strain_v)):
        if sig is None:
            continue
        period = 1.0 / sig.sample_rate_hz
        key = wire.sensor_key(rig, name)
        for seq, i0 in enumerate(range(0, sig.times_s.size, block_samples)):
            vals = sig.values[i0 : i0 + block_samples]
            if block_values is not None:
                vals = np.asarray(block_values(name, seq, vals))
            if drop is not None and drop("sensor", float(sig.times_s[i0])):
                continue
            msg = wire.SensorBlock(rig=rig, channel=name, run_id=run_id, sequence=seq, t0_s=float(sig.times_s[i0]),
                                   sample_period_s=period, values=vals.astype(np.float32).tolist(), unit="V",
                                   range_min_v=-range_v, range_max_v=range_v, resolution_v=lsb, bits=bits)
            messages.append((float(sig.times_s[i0]), 1, key, msg.SerializeToString()))
    if recording.tunnel is not None:
        st = recording.tunnel
        key = wire.state_key(rig)
        segment = 0
        for k in range(st.times_s.size):
            if k and (st.speed_set_mps[k] != st.speed_set_mps[k - 1] or st.alpha_deg[k] != st.alpha_deg[k - 1]):
                segment += 1
            msg = wire.TunnelState(
                rig=rig, run_id=run_id, sequence=k, t_s=float(st.times_s[k]), speed_set_mps=float(st.speed_set_mps[k]),
                speed_mps=float(st.speed_mps[k]), alpha_deg=float(st.alpha_deg[k]), air_density_kg_m3=1.225,
                run_state=wire.RunState.RUNNING if st.running[k] else wire.RunState.IDLE, segment_id=segment,
            )
            if drop is None or not drop("state", float(st.times_s[k])):
                messages.append((float(st.times_s[k]), 2, key, msg.SerializeToString()))
    key = wire.event_key(rig)
    events = sorted(recording.events, key=lambda e: e.time_s)
    end_t = max([m[0] for m in messages] + [e.time_s for e in events]) + 0.1
    for seq, e in enumerate(events):
        try:
            kind = wire.EventKind.value(e.kind)
        except wire.WireError:
            kind = wire.EventKind.COMMAND
        msg = wire.Event(rig=rig, run_id=run_id, sequence=seq, t_s=float(e.time_s), kind=kind, text=e.kind,
                         payload_json=strict_json.dumps(dict(e.payload)))
        if drop is None or not drop("event", float(e.time_s)):
            messages.append((float(e.time_s), 3, key, msg.SerializeToString()))
    end = wire.Event(rig=rig, run_id=run_id, sequence=len(events), t_s=end_t, kind=wire.EventKind.RUN_END,
                     text="run end", payload_json="{}")
    messages.append((end_t, 4, key, end.SerializeToString()))
    messages.sort(key=lambda m: (m[0], m[1]))
    rec = Recorder(None, RecorderOptions(out=out, rig=rig, force=True, chunk_size_bytes=chunk_size_bytes),
                   log=lambda line: None)
    rec.start()
    for _, _, k, data in messages:
        rec.write_sample(k, data)
    rec.stop()
    return out
