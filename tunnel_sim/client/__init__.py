"""Driving the rig from Python: :class:`Tunnel` sends the node's commands over Zenoh and returns its state.

    from tunnel_sim.client import Refused, Tunnel

    with Tunnel(connect="tcp/127.0.0.1:7447", rig="default") as tunnel:
        tunnel.set_speed(20.0)
        state = tunnel.start()            # a RigState
        try:
            tunnel.set_alpha(2.0)         # above the angle interlock's speed
        except Refused as exc:
            print(exc.interlock)          # "alpha_speed"

The client speaks only the command contract (:mod:`daq.wire`); the node never imports it. The CLI
(``tunnel-sim cmd``) and the web console (``tunnel-sim console``) go through it. See docs/API.md, "Driving the
rig from Python".
"""

from tunnel_sim.client.state import RigState
from tunnel_sim.client.tunnel import NoReply, Refused, Tunnel, TunnelError, query_node

__all__ = ["NoReply", "Refused", "RigState", "Tunnel", "TunnelError", "query_node"]
