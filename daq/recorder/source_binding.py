"""Which Zenoh session a rig's run belongs to: the recorder binds each run to the node that publishes it.

Zenoh tells a subscriber who published a sample: the timestamp of every sample the node publishes is made by
its session (``session.new_timestamp()``), so ``timestamp.get_id()`` is that session's id (a
:class:`zenoh.ZenohId`); a publisher may also attach a :class:`zenoh.SourceInfo` whose ``source_id.zid`` is
its session id; a query reply names its replier (``Reply.replier_id``). :func:`sample_source` reads them.

:class:`SourceBinder` keeps, per rig, the session (``zid``) of the node whose run is being recorded:

- a rig is bound by a RunInfo: published on ``vwt/<rig>/run`` (the node started while the recorder listened)
  or served by the run queryable (the recorder joined a running node). Data that arrives before any RunInfo
  is *pending*: the recorder holds it, asks the queryable, and judges it once the rig is bound;
- a sample from the bound session is the run's (a new ``run_id`` from that same session is its next run);
- a sample from any other session is *foreign*: recorded apart, never able to start, rotate or end a run;
- once the bound node has gone (its liveliness token dropped and its session no longer connected), a RunInfo
  from another session re-binds the rig: a restarted node. Between the two (token dropped, session still
  connected) samples of other sessions are held as pending.

What this does not do: a peer that copies the node's session id into its own samples (a Rust client can make
a timestamp with any id) is not told apart. Zenoh's per-sample source is declared by the publisher, not
proven; against a hostile peer use the authenticated set-up (user/password or TLS with access control).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

__all__ = ["sample_source", "Binding", "Verdict", "SourceBinder"]


def sample_source(timestamp: Any, source_info: Any, replier_id: Any = None) -> tuple[str | None, str]:
    """The publishing session's id of a sample, and ``""`` or why it cannot be trusted.

    Parameters
    ----------
    timestamp : zenoh.Timestamp or None
    source_info : zenoh.SourceInfo or None
    replier_id : zenoh.EntityGlobalId or None
        For a query reply: the replier.

    Returns
    -------
    (zid, problem)
        ``zid`` as text (None when the sample names no source); ``problem`` is non-empty when the ids the
        sample carries disagree (such a sample is foreign).
    """
    ids = []
    if replier_id is not None:
        ids.append(str(replier_id.zid))
    if source_info is not None:
        ids.append(str(source_info.source_id.zid))
    if timestamp is not None:
        ids.append(str(timestamp.get_id()))
    if not ids:
        return None, ""
    if len(set(ids)) > 1:
        return ids[0], f"the sample names several sources ({', '.join(sorted(set(ids)))})"
    return ids[0], ""


@dataclass
class Binding:
    """The node whose run of one rig is recorded."""

    zid: str  # its Zenoh session id
    run_id: str
    node: str  # its node name (RunInfo.node; its liveliness token is vwt/<rig>/alive/<node>)
    token_gone: bool = False  # its liveliness token was dropped
    gone_since: float | None = None  # monotonic s at which it was found gone (token dropped, session closed)


class Verdict(NamedTuple):
    """How the recorder treats one sample: ``"own"``, ``"foreign"`` or ``"pending"``."""

    kind: str
    reason: str = ""
    bound: bool = False  # this sample (a RunInfo) bound or re-bound the rig


class SourceBinder:
    """Per rig, the session of the node whose run is recorded (see the module docstring)."""

    def __init__(self) -> None:
        self.bindings: dict[str, Binding] = {}

    def judge(self, rig: str, zid: str | None, run_id: str, run_info_node: str | None) -> Verdict:
        """Judge one decoded sample of ``rig`` published by session ``zid``.

        ``run_info_node`` is the RunInfo's node name when the sample is a RunInfo, None for any other message.
        """
        if zid is None:
            return Verdict("foreign", "the sample names no source session (no timestamp, no source info)")
        b = self.bindings.get(rig)
        is_run_info = run_info_node is not None
        if b is None or (b.gone_since is not None and zid != b.zid):
            if not is_run_info:
                return Verdict("pending")
            self.bindings[rig] = Binding(zid=zid, run_id=run_id, node=run_info_node or "")
            return Verdict("own", bound=True)
        if b.token_gone and zid != b.zid:
            return Verdict("pending")  # the bound node dropped its token: held until its session is gone too
        if zid == b.zid:
            b.token_gone, b.gone_since = False, None  # it is talking: not gone
            if run_id != b.run_id:
                b.run_id = run_id
            if is_run_info:
                b.node = run_info_node or b.node
            return Verdict("own")
        return Verdict("foreign", f"published by session {zid}, not by node {b.node!r} (session {b.zid}) whose run "
                                  f"{b.run_id} is recorded")

    def token_dropped(self, rig: str, node: str) -> bool:
        """The liveliness token of ``node`` on ``rig`` was dropped; True if it is the bound node's."""
        b = self.bindings.get(rig)
        if b is None or (b.node and node != b.node):
            return False
        b.token_gone = True
        return True

    def confirm_gone(self, connected_zids: set[str] | None, now_s: float) -> list[tuple[str, Binding]]:
        """Mark gone every bound node whose token was dropped and whose session is not connected any more
        (``connected_zids`` None: not known, the token decides); returns the ones newly found gone."""
        found = []
        for rig, b in self.bindings.items():
            if b.token_gone and b.gone_since is None and (connected_zids is None or b.zid not in connected_zids):
                b.gone_since = now_s
                found.append((rig, b))
        return found
