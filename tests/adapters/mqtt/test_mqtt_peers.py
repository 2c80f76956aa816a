from __future__ import annotations

import pytest

from companion.adapters.mqtt.payloads import PeerState
from companion.adapters.mqtt.peers import PeerTable


def _state(uav: str, seq: int, stamp: float) -> PeerState:
    return PeerState(uav, int(uav[-1]), seq, stamp, 0.5, 0.125, 200.0, 47.0, 8.0, 500.0, 25.0,
                     25.0, False, True, None)


def test_peer_time_is_mapped_onto_our_clock() -> None:
    table = PeerTable("uav1")
    table.on_state(_state("uav2", 1, 5000.0), now_s=10.1)  # peer clock offset by -4990 s
    (view,) = table.active(10.2)
    assert view.state_t_s == pytest.approx(10.1)
    assert table.offset_s("uav2") == pytest.approx(10.1 - 5000.0)
    table.on_state(_state("uav2", 2, 5001.0), now_s=11.4)  # a delayed one: offset holds
    assert table.active(11.5)[0].state_t_s == pytest.approx(11.1)


def test_stale_and_offline_peers_drop_out() -> None:
    table = PeerTable("uav1", timeout_s=2.0)
    table.on_state(_state("uav2", 1, 100.0), now_s=0.0)
    table.on_state(_state("uav3", 1, 100.0), now_s=0.0)
    table.on_state(_state("uav1", 1, 100.0), now_s=0.0)  # own echo ignored
    assert [v.state.uav_id for v in table.active(1.0)] == ["uav2", "uav3"]
    table.on_status("uav3", False, 1.0)  # last will
    assert [v.state.uav_id for v in table.active(1.0)] == ["uav2"]
    assert table.active(2.5) == []
    table.on_state(_state("uav3", 2, 103.0), now_s=3.0)  # back again
    assert [v.state.uav_id for v in table.active(3.0)] == ["uav3"]


def test_out_of_order_states_are_ignored() -> None:
    table = PeerTable("uav1")
    assert table.on_state(_state("uav2", 5, 105.0), now_s=1.0)
    assert not table.on_state(_state("uav2", 4, 104.0), now_s=1.1)
    assert table.out_of_order == 1
    assert table.active(1.2)[0].state.seq == 5
