"""Peers as the swarm bus reports them: freshness, last wills and clock offsets.

Sans-io: fed with decoded payloads and the local receive time (``now_s`` on
the service clock); no sockets, no sleeps. Each peer stamps its payloads with
its own clock, which may be offset from ours by any amount; a per-peer
:class:`~companion.core.timesync.StampMapper` maps those stamps onto our clock.
"""

from __future__ import annotations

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
    """Latest state of every peer; stale or offline peers drop out of :meth:`active`."""

    own_id: str
    timeout_s: float = 3.0
    _latest: dict[str, PeerView] = field(default_factory=dict)
    _offsets: dict[str, StampMapper] = field(default_factory=dict)
    _offline: set[str] = field(default_factory=set)
    out_of_order: int = 0

    def __post_init__(self) -> None:
        if self.timeout_s <= 0.0:
            raise ValueError("peer timeout_s must be > 0")

    def on_state(self, state: PeerState, now_s: float) -> bool:
        """Record a peer state received at ``now_s``; False if it is older than the one held."""
        if state.uav_id == self.own_id:
            return False
        state_t_s = self._offsets.setdefault(state.uav_id, StampMapper()).map(state.stamp_s, now_s)
        held = self._latest.get(state.uav_id)
        if held is not None and state.seq <= held.state.seq and \
                state.stamp_s <= held.state.stamp_s:
            self.out_of_order += 1
            return False
        self._offline.discard(state.uav_id)
        self._latest[state.uav_id] = PeerView(state, state_t_s, now_s)
        return True

    def on_status(self, uav_id: str, online: bool, now_s: float) -> None:
        """A retained status or a last will: an offline peer drops out at once."""
        if not online:
            self._offline.add(uav_id)
            self._latest.pop(uav_id, None)

    def active(self, now_s: float) -> list[PeerView]:
        """Peers heard from within the timeout and not announced offline, by id."""
        return [view for uav_id, view in sorted(self._latest.items())
                if uav_id not in self._offline and now_s - view.received_t_s <= self.timeout_s]

    def offset_s(self, uav_id: str) -> float | None:
        """Our clock minus the peer's, as estimated so far (None if never heard)."""
        off = self._offsets.get(uav_id)
        return None if off is None else off.offset_s
