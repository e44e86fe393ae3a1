"""Drive a rig from Python: the live calibration, an angle, a speed, the emergency stop and its reset.

Without ``--connect`` the script starts its own node on a free loopback port (ROM aerodynamics, real time) and
ends its run at the end; about 25 s::

    python drive_the_rig.py

With ``--connect`` it drives a node that is already running (another shell: ``tunnel-sim run --model rom``,
optionally ``daq record --until-run-end``)::

    python drive_the_rig.py --connect tcp/127.0.0.1:7447 [--rig default] [--end-run]

Every step prints the node's answer in one line; a refusal is a :class:`tunnel_sim.client.Refused` naming the
interlock.
"""

from __future__ import annotations

import argparse
import socket
import threading
import time

from tunnel_sim.client import Refused, Tunnel


def own_node(rig: str):
    """A node of our own on a free loopback port, real time, ROM aerodynamics: (endpoint, node, thread, session)."""
    from daq import open_session, zenoh_config
    from tunnel_sim import RigSimulation, SimConfig, TunnelNode, build_setup

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    session = open_session(zenoh_config(listen=[endpoint]))
    node = TunnelNode(session, RigSimulation(build_setup(SimConfig()), seed=1, aero_model="rom"), rig=rig)
    thread = threading.Thread(target=node.run, daemon=True)
    thread.start()
    return endpoint, node, thread, session


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default=None, help="a running node's Zenoh endpoint (default: start our own node)")
    p.add_argument("--rig", default="default")
    p.add_argument("--speed", type=float, default=30.0, help="tunnel speed for the demonstration, m/s")
    p.add_argument("--end-run", action="store_true", help="end the run at the end (the node then exits)")
    args = p.parse_args()
    mine = None
    if args.connect is None:
        mine = own_node(args.rig)
        args.connect, args.end_run = mine[0], True
    try:
        drive(args)
    finally:
        if mine is not None:
            _, node, thread, session = mine
            node.stop_requested.set()  # (the run has ended already unless a step failed)
            thread.join(30)
            node.close()
            session.close()
    return 0


def drive(args: argparse.Namespace) -> None:
    with Tunnel(connect=args.connect, rig=args.rig) as tunnel:
        print("status:", tunnel.status().summary())
        # Live calibration, tunnel off: the piston on the accelerometer, then the static tip load on the gauge.
        print("piston:", tunnel.calibrate_accelerometer(amplitude_m=0.001, frequency_hz=10.0).summary())
        time.sleep(2.0)
        print("end:", tunnel.calibrate_end().summary())
        print("static load:", tunnel.calibrate_strain(tip_deflection_m=0.005).summary())
        time.sleep(2.0)
        print("end:", tunnel.calibrate_end().summary())
        # The angle first (the mount slews; the angle interlock allows it only at low speed), then the fan.
        tunnel.set_alpha(1.0)
        tunnel.wait_for(lambda s: not s.mount_moving)
        tunnel.set_speed(args.speed)
        print("start:", tunnel.start().summary())
        state = tunnel.wait_for(lambda s: abs(s.speed_mps - args.speed) < 0.5, timeout_s=60)
        print("at speed:", state.summary())
        try:
            tunnel.set_alpha(2.0)
        except Refused as exc:
            print(f"refused by interlock {exc.interlock}: {exc}")
        # The emergency stop latches: start is refused until reset, and reset waits for the fan to stop.
        print("e-stop:", tunnel.emergency_stop().summary())
        try:
            tunnel.start()
        except Refused as exc:
            print(f"refused by interlock {exc.interlock}")
        tunnel.wait_for(lambda s: s.speed_mps < 2.0, timeout_s=60)
        print("reset:", tunnel.reset().summary())
        if args.end_run:
            print("end:", tunnel.end_run().summary())


if __name__ == "__main__":
    raise SystemExit(main())
