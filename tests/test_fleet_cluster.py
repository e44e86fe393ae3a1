"""The fleet's LocalCluster: its workers run without the bookkeeping the fleet does not use (measured in
``benchmarks/bench_fleet.py``), the heartbeat's variable is on its scheduler while the fleet runs, and a
member watching a heartbeat that stops is orphaned after the timeout (a real scheduler, no member process)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from tunnel_sim.fleet.heartbeat import Heartbeat, HeartbeatWatch
from tunnel_sim.fleet.runner import LOCAL_CLUSTER_QUIET, FleetOptions, FleetCluster


def _config_on_worker(keys: tuple[str, ...], dask_worker=None) -> dict[str, object]:
    """Run by ``Client.run`` in the worker process (which passes the worker as ``dask_worker``)."""
    import dask

    return {**{k: dask.config.get(k) for k in keys}, "profiling": "profile" in dask_worker.periodic_callbacks}


def _watch_on_worker(name: str, timeout_s: float) -> list[tuple[float, bool]]:
    """On a worker, as a member does: watch the heartbeat ``name``; return (time, orphaned) readings."""
    from tunnel_sim.fleet.heartbeat import worker_client_or_none

    watch = HeartbeatWatch(worker_client_or_none(), name, None, period_s=0.2, timeout_s=timeout_s)
    readings = []
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 3.0 * timeout_s:
            readings.append((time.monotonic() - t0, watch.orphaned()))
            if watch.orphaned():
                break
            time.sleep(0.1)
    finally:
        watch.stop()
    return readings


@pytest.mark.e2e
def test_the_local_cluster_is_quiet_and_a_stopped_heartbeat_orphans_a_member(tmp_path: Path):
    cluster = FleetCluster(FleetOptions(out_dir=tmp_path, workers=1))
    try:
        client = cluster.client
        (config,) = client.run(_config_on_worker, tuple(LOCAL_CLUSTER_QUIET)).values()
        assert config["distributed.worker.profile.enabled"] is False
        assert not config["profiling"]  # the worker runs no stack sampler
        for key in ("distributed.admin.tick.interval", "distributed.worker.memory.monitor-interval"):
            assert config[key] == LOCAL_CLUSTER_QUIET[key]
        # a beating heartbeat keeps the member; once it stops, the member is orphaned after the timeout
        beat = Heartbeat(client, "test-heartbeat", period_s=0.2)
        watching = client.submit(_watch_on_worker, "test-heartbeat", 1.5, pure=False)
        time.sleep(2.5)
        assert not watching.done()  # 2.5 s of beats: not orphaned (timeout 1.5 s)
        t_stop = time.monotonic()
        beat.stop()
        readings = watching.result(timeout=30)
        stopped_after = time.monotonic() - t_stop
        assert readings[-1][1], readings[-3:]
        assert 1.5 <= stopped_after <= 1.5 + 3.0, stopped_after
        assert not any(orphaned for t, orphaned in readings if t < 2.5), "orphaned while the heartbeat beat"
    finally:
        cluster.close()
