"""Drive a running rig from Python: the live calibration, an angle, a speed, the emergency stop and its reset.

Start a node first (another shell)::

    tunnel-sim run --model rom                       # real time, listens on tcp/127.0.0.1:7447
    daq record --until-run-end                       # optional: record it

then::

    python examples/drive_the_rig.py [--connect tcp/127.0.0.1:7447] [--rig default] [--end-run]

Every step prints the node's answer in one line; a refusal is a :class:`tunnel_sim.client.Refused` naming the
interlock.
"""

from __future__ import annotations

import argparse
import time

from tunnel_sim.client import Refused, Tunnel


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the node's Zenoh endpoint")
    p.add_argument("--rig", default="default")
    p.add_argument("--speed", type=float, default=30.0, help="tunnel speed for the demonstration, m/s")
    p.add_argument("--end-run", action="store_true", help="end the run at the end (the node then exits)")
    args = p.parse_args()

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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
