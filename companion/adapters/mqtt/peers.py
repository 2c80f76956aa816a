"""Peers as the swarm bus reports them: freshness, last wills and clock offsets.

Sans-io: fed with decoded payloads and the local receive time (``now_s`` on
the service clock); no sockets, no sleeps. Each peer stamps its payloads with
its own clock, which may be offset from ours by any amount; a per-peer
:class:`~companion.core.timesync.StampMapper` maps those stamps onto our clock.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from companion.adapters.mqtt.payloads import PeerState
from companion.core.timesync import StampMapper


@dataclass(frozen=True, slots=True)
class PeerView:
    """A peer's latest state with its time mapped onto our clock."""

    state: PeerState
    state_t_s: float  # the payload's stamp on our clock
    received_t_s: float


@dataclass
class PeerTable:
    """Latest state of every peer; stale or offline peers drop out of :meth:`active`.

    The table is bounded: it knows at most ``max_peers`` peer ids. A new id is
    taken in place of a peer gone quiet (no state for ``timeout_s``, or announced
    offline), else refused (``too_many_peers``), so a stream of invented ids
    cannot grow it. A state claiming our own id or MAVLink system id
    (``own_identity``), or the sysid of another active peer (``sysid_conflict``),
    is refused: the coordination laws order the ring by sysid.
    """

    own_id: str
    timeout_s: float = 3.0
    max_peers: int = 16
    own_sysid: int | None = None
    _latest: dict[str, PeerView] = field(default_factory=dict)
    _offsets: dict[str, StampMapper] = field(default_factory=dict)  # every id known
    out_of_order: int = 0
    refused: Counter[str] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        if self.timeout_s <= 0.0:
            raise ValueError("peer timeout_s must be > 0")
        if self.max_peers < 1:
            raise ValueError("max_peers must be >= 1")

    def on_state(self, state: PeerState, now_s: float) -> str | None:
        """Record a peer state received at ``now_s``: None if taken, else why it was not
        (``out_of_order``: not newer than the one held; or a refusal of the class docstring).
        """
        reason = self._refusal(state, now_s)
        if reason is not None:
            self.refused[reason] += 1
            return reason
        mapper = self._offsets.get(state.uav_id)
        if mapper is None:
            mapper = self._offsets[state.uav_id] = StampMapper()
        state_t_s = mapper.map(state.stamp_s, now_s)
        held = self._latest.get(state.uav_id)
        if held is not None and state.seq <= held.state.seq and \
                state.stamp_s <= held.state.stamp_s:
            self.out_of_order += 1
            return "out_of_order"
        self._latest[state.uav_id] = PeerView(state, state_t_s, now_s)
        return None

    def _refusal(self, state: PeerState, now_s: float) -> str | None:
        if state.uav_id == self.own_id or state.sysid == self.own_sysid:
            return "own_identity"
        for uav_id, view in self._latest.items():
            if view.state.sysid == state.sysid and uav_id != state.uav_id and \
                    self._fresh(view, now_s):
                return "sysid_conflict"
        if state.uav_id in self._offsets or len(self._offsets) < self.max_peers:
            return None
        gone = [uav_id for uav_id in self._offsets
                if uav_id not in self._latest or not self._fresh(self._latest[uav_id], now_s)]
        if not gone:
            return "too_many_peers"
        quietest = min(gone, key=lambda u: self._latest[u].received_t_s
                       if u in self._latest else -math.inf)
        self._forget(quietest)
        return None

    def _fresh(self, view: PeerView, now_s: float) -> bool:
        return now_s - view.received_t_s <= self.timeout_s

    def _forget(self, uav_id: str) -> None:
        self._offsets.pop(uav_id, None)
        self._latest.pop(uav_id, None)

    def on_status(self, uav_id: str, online: bool, now_s: float) -> None:
        """A retained status or a last will: an offline peer drops out at once."""
        if not online:
            self._latest.pop(uav_id, None)  # back with its next state

    def known(self) -> int:
        """Peer ids the table holds (at most ``max_peers``)."""
        return len(self._offsets)

    def active(self, now_s: float) -> list[PeerView]:
        """Peers heard from within the timeout and not announced offline, by id."""
        return [view for _, view in sorted(self._latest.items()) if self._fresh(view, now_s)]

    def offset_s(self, uav_id: str) -> float | None:
        """Our clock minus the peer's, as estimated so far (None if never heard)."""
        off = self._offsets.get(uav_id)
        return None if off is None else off.offset_s
