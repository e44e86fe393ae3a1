"""``tunnel-sim console``: a web page on 127.0.0.1 that shows a running rig live and drives it.

The page shows the rig's state (run state, speed and set point, angle, the e-stop latch and its cause, the
node's liveliness), the two signals live in physical units with their oscillation ("no oscillation" when the
window holds none: :mod:`tunnel_sim.console.signals`) and the node's events, and drives speed, angle, start,
stop, emergency stop and reset through the same Zenoh commands as ``tunnel-sim cmd`` (the client,
:mod:`tunnel_sim.client`); a refusal is shown as the node words it.

The web stack, and why: the standard library's :mod:`http.server` (a threading server), server-sent events for
the live stream, and one static HTML page with one script and one style sheet, no build step and no framework
(:mod:`tunnel_sim.console.server`). The console has one page, one stream and one command endpoint; a framework
would add dependencies and their updates to a tool whose job is to stop a tunnel, and an ASGI stack would
bring an event loop next to Zenoh's threads for nothing. Server-sent events are one-way HTTP that every
browser reconnects by itself; commands are plain POSTs, so each has exactly one answer, shown on the page.

Security (details in :mod:`tunnel_sim.console.server`): loopback by default; any other address needs TLS and
a login, and says so loudly; every command carries the page's per-start random token, and a cross-origin
request is refused; a command while the node is gone is refused at once, never queued.

Rooms: :mod:`~tunnel_sim.console.signals` (pure: units and the oscillation), :mod:`~tunnel_sim.console.live`
(the Zenoh subscriptions and the snapshot), :mod:`~tunnel_sim.console.server` (HTTP), ``static/`` (the page).
"""

__all__: list[str] = []
