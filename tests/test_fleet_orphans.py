"""A fleet client killed with SIGKILL while it submits to an external cluster leaves no member behind.

Dask cannot stop a running task, and the external worker lives on after the client: only the client's heartbeat
(:mod:`tunnel_sim.fleet.heartbeat`) tells a running member that nobody will read its result. Here a ``dask
scheduler`` and a ``dask worker`` are started on loopback, ``tunnel-sim fleet --scheduler`` submits long ROM
members to them and is SIGKILLed mid-member: within the heartbeat's timeout and a margin, no process of the
fleet (guard, campaign, tunnel node, recorder, analysis) is left, while the worker and the scheduler -- which are
not the fleet's -- still run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from support.dask_cluster import fleet_processes, guards, process_alive, start_external_cluster, stop_all
from support.waiting import wait_until
from tunnel_sim.fleet.heartbeat import TIMEOUT_S

LONG_MEMBERS = ["--model", "rom", "--alphas", "0", "--speeds", "10:50:2", "--dwell", "20", "--no-theory",
                "--no-replay", "--no-model-flutter"]
"""Members of about a minute each: far longer than the test waits for them to go."""


def _kill_groups(pgids: set[int]) -> None:
    for g in pgids:
        try:
            os.killpg(g, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


@pytest.mark.e2e
def test_members_end_themselves_when_their_fleet_client_is_sigkilled(tmp_path):
    address, cluster = start_external_cluster(tmp_path, 1)
    out = tmp_path / "orphaned"
    groups: set[int] = set()
    fleet = subprocess.Popen([sys.executable, "-m", "tunnel_sim.cli", "fleet", "--seeds", "1:2", "--scheduler",
                              address, "--out", str(out)] + LONG_MEMBERS,
                             stdout=subprocess.DEVNULL, stderr=(tmp_path / "fleet.log").open("w"),
                             start_new_session=True)
    try:
        wait_until(lambda: guards(out) and (out / "members" / "seed1" / "node-default.log").exists(),
                   timeout_s=90, interval_s=0.2, describe="a member flying on the external worker")
        (guard,) = guards(out)  # one worker thread: one member at a time
        groups.add(guard.pid)  # the guard leads its member's process group
        member_tree = [guard] + guard.children(recursive=True)
        assert len(member_tree) >= 3, member_tree  # guard, campaign, and the campaign's node/recorder
        os.kill(fleet.pid, signal.SIGKILL)
        fleet.wait(timeout=10)
        t_killed = time.monotonic()
        wait_until(lambda: not fleet_processes(out), timeout_s=TIMEOUT_S + 15.0, interval_s=0.2,
                   describe="no process of the fleet left", value=lambda: fleet_processes(out))
        gone_after_s = time.monotonic() - t_killed
        alive = [p for p in member_tree if process_alive(p)]
        assert not alive, alive
        # the member ended itself: the cluster that ran it is still there, and started nothing else of the fleet
        assert all(p.poll() is None for p in cluster), "the external scheduler or worker died"
        time.sleep(2.0)
        assert not fleet_processes(out), "the scheduler started the released member again"
        assert not (out / "members" / "seed2" / "node-default.log").exists()
        print(f"members gone {gone_after_s:.1f} s after the fleet client's SIGKILL (heartbeat timeout {TIMEOUT_S:g} s)")
    finally:
        if fleet.poll() is None:
            os.killpg(fleet.pid, signal.SIGKILL)
            fleet.wait()
        _kill_groups(groups | {g.pid for g in guards(out)})
        stop_all(cluster)
