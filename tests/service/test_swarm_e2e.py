"""End to end: three companions, the emulator's three paper-5.4 vehicles and a real Mosquitto.

Three :class:`TrackingService` instances in one process, each with its own
MAVLink link (UDP loopback) to its emulated ArduPlane and its own MQTT client,
on the emulator's accelerated simulated clock shifted per companion by 0,
+1000.25 and -37.5 s (so every stamp on the wire needs the receiver's offset
estimate). Figures come from the emulator's truth (companion.demo_swarm's
metrics, as ``companion eval coordination`` defines them). Bounds are the
issue's acceptance figures, fixed before these runs were looked at.
"""

from __future__ import annotations

import asyncio
import math

from companion.adapters.mqtt.broker import MosquittoBroker
from companion.demo_swarm import SwarmRunConfig, fly_swarm, metrics

SEED = 1



def _common(m: dict[str, object], run_services: list[object]) -> None:
    comps = m["companions"]
    assert isinstance(comps, list)
    for c in comps:
        assert c["non_finite"] == 0, c
        assert c["mqtt_rejected"] == {}, c
    # Each companion's estimate of the others' clock offsets: ours - theirs + latency.
    truth = {"uav1": 0.0, "uav2": 1000.25, "uav3": -37.5}
    for c in comps:
        for peer, off in c["clock_offset_estimates_s"].items():
            expected = truth[c["uav_id"]] - truth[peer]
            assert off is not None and 0.0 <= off - expected < 1.0, (c["uav_id"], peer, off)


def _print(name: str, m: dict[str, object]) -> None:
    keys = ("settle_time_s", "phase_error_rms_deg", "phase_error_max_deg", "recover_time_s",
            "radial_error_rms_m", "min_separation_m", "estimate_rmse_own_m",
            "estimate_rmse_fused_m", "broker_outage", "wall_s", "cpu_s")
    print(f"\nswarm e2e {name}: " + ", ".join(f"{k}={m.get(k)}" for k in keys))


def test_three_companions_space_evenly_and_survivors_re_space_when_one_is_killed(
        demo_broker: MosquittoBroker) -> None:
    # Killed as a crash: no goodbye, the broker's last will tells the others.
    cfg = SwarmRunConfig(duration_s=190.0, seed=SEED, drop_uav=(2, 120.0), drop_crash=True)
    run = asyncio.run(fly_swarm(cfg, demo_broker))
    m = metrics(run)
    _print("drop", m)
    _common(m, run.services)
    assert m["settled"] and m["settle_time_s"] is not None and m["settle_time_s"] < 120.0
    assert m["phase_error_rms_deg"] is not None and m["phase_error_rms_deg"] <= 10.0
    for j, r in enumerate(m["radial_error_rms_m"]):
        assert r is not None and r <= 10.0, (j, r)
    # The survivors re-space to 2 pi / 2 and hold it to the end.
    assert m["recover_time_s"] is not None and m["recover_time_s"] < 60.0
    assert run.alive[-1].tolist() == [True, False, True]
    assert run.events[0][1] == "companion uav2 crashed (last will)"
    assert run.services[1].swarm is not None and run.services[1].swarm.bus.stopped
    assert all(run.tracking[-1, [0, 2]])
    # Fusion: reported beside the own-only estimate of the same run (no bound; see README).
    own, fused = m["estimate_rmse_own_m"], m["estimate_rmse_fused_m"]
    assert all(math.isfinite(v) for v in own + fused)


def test_broker_killed_mid_run_companions_fly_alone_reconnect_and_recover(
        demo_broker: MosquittoBroker) -> None:
    fly_broker_restart_and_check(demo_broker, "broker")


def fly_broker_restart_and_check(broker: MosquittoBroker, name: str) -> dict[str, object]:
    """The broker killed at 85 s and back at 110 s; the acceptance bounds checked."""
    cfg = SwarmRunConfig(duration_s=175.0, seed=SEED, kill_broker=(85.0, 110.0))
    run = asyncio.run(fly_swarm(cfg, broker))
    m = metrics(run)
    _print(name, m)
    _common(m, run.services)
    out = m["broker_outage"]
    assert isinstance(out, dict)
    # Alone but never idle: every tick of the outage commanded the orbit, close to R.
    assert out["tracking_fraction"] == [1.0, 1.0, 1.0]
    assert out["connected_fraction"] < 0.2
    assert all(r is not None and r < 30.0 for r in out["radial_error_max_m"]), out
    for c in m["companions"]:
        assert c["mqtt_connects"] >= 2 and c["mqtt_connection_failures"] >= 1, c
    assert all(run.connected[-1])
    # Coordination came back: the ring is within 10 deg again and stays there.
    assert m["recover_time_s"] is not None and m["recover_time_s"] < 60.0
    assert m["phase_error_rms_deg"] is not None and m["phase_error_rms_deg"] <= 10.0
    for j, r in enumerate(m["radial_error_rms_m"]):
        assert r is not None and r <= 10.0, (j, r)
    return m
