from __future__ import annotations

import pytest

from companion.adapters.mqtt.payloads import PeerState
from companion.adapters.mqtt.peers import PeerTable


def _state(uav: str, seq: int, stamp: float, sysid: int | None = None) -> PeerState:
    return PeerState(uav, int(uav[-1]) if sysid is None else sysid, seq, stamp, 0.5, 0.125,
                     200.0, 47.0, 8.0, 500.0, 25.0, 25.0, False, True, None)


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
    assert table.on_state(_state("uav1", 1, 100.0), now_s=0.0) == "own_identity"
    assert [v.state.uav_id for v in table.active(1.0)] == ["uav2", "uav3"]
    table.on_status("uav3", False, 1.0)  # last will
    assert [v.state.uav_id for v in table.active(1.0)] == ["uav2"]
    assert table.active(2.5) == []
    table.on_state(_state("uav3", 2, 103.0), now_s=3.0)  # back again
    assert [v.state.uav_id for v in table.active(3.0)] == ["uav3"]


def test_out_of_order_states_are_ignored() -> None:
    table = PeerTable("uav1")
    assert table.on_state(_state("uav2", 5, 105.0), now_s=1.0) is None
    assert table.on_state(_state("uav2", 4, 104.0), now_s=1.1) == "out_of_order"
    assert table.out_of_order == 1
    assert table.active(1.2)[0].state.seq == 5


def test_a_peer_claiming_our_uav_id_or_sysid_is_refused() -> None:
    table = PeerTable("uav1", own_sysid=1)
    assert table.on_state(_state("uav1", 1, 100.0), now_s=0.0) == "own_identity"
    assert table.on_state(_state("uav7", 1, 100.0, sysid=1), now_s=0.0) == "own_identity"
    assert table.active(0.0) == [] and table.known() == 0
    assert table.refused == {"own_identity": 2}


def test_a_second_peer_with_an_active_peers_sysid_is_refused_until_that_one_is_gone() -> None:
    table = PeerTable("uav1", timeout_s=2.0)
    assert table.on_state(_state("uav2", 1, 100.0), now_s=0.0) is None
    assert table.on_state(_state("uav9", 1, 100.0, sysid=2), now_s=1.0) == "sysid_conflict"
    assert [v.state.uav_id for v in table.active(1.0)] == ["uav2"]
    assert table.on_state(_state("uav9", 2, 103.0, sysid=2), now_s=3.0) is None  # uav2 stale


def test_the_table_knows_at_most_max_peers_ids() -> None:
    table = PeerTable("uav0", timeout_s=1.0, max_peers=3)
    for k in range(1, 4):
        assert table.on_state(_state(f"uav{k}", 1, 100.0), now_s=0.0) is None
    # A stream of invented ids while the three are active: refused, nothing grows.
    for k in range(1000):
        assert table.on_state(_state(f"fake{k}", 1, 100.0, sysid=100 + k % 100),
                              now_s=0.5) == "too_many_peers"
    assert table.known() == 3 and table.refused == {"too_many_peers": 1000}
    assert [v.state.uav_id for v in table.active(0.5)] == ["uav1", "uav2", "uav3"]
    # One goes offline: a new peer takes its place; the others stay.
    table.on_status("uav2", False, 0.6)
    assert table.on_state(_state("uav4", 1, 100.0), now_s=0.7) is None
    assert table.known() == 3 and table.offset_s("uav2") is None
    assert [v.state.uav_id for v in table.active(0.7)] == ["uav1", "uav3", "uav4"]
    # All gone quiet: the quietest is forgotten first.
    table.on_state(_state("uav3", 2, 101.0), now_s=0.9)
    assert table.on_state(_state("uav5", 1, 100.0), now_s=2.5) is None
    assert table.offset_s("uav1") is None and table.offset_s("uav3") is not None
