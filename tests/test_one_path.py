"""One path that flies: the offline evaluation's step is the service's step.

Fed the same inputs, the tracking step the evaluation composes (its configs'
``step_config``) and the one the service composes (``CommandShaper.command`` on
telemetry, an estimate and the peers) give the same command, bit for bit: the
service only adds where the inputs come from and where the command goes.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.core import guidance as gd
from companion.core.coordination import CoordinationGains, PeerReport
from companion.core.step import StepInputs, decide
from companion.core.types import TargetEstimate, VehicleState
from companion.eval.closed_loop import LAWS, ClosedLoopConfig
from companion.eval.coordination import COORD_LAWS, CoordinationConfig
from companion.service.loop import TrackingService
from companion.service.settings import settings_from_dict
from sim_bridge.world.target import straight_target

LIMITS = gd.CommandLimits()  # 45 deg, 60 deg/s: the service's at a 45 deg autopilot limit


class _Clock:
    def now_s(self) -> float:
        return 0.0

    async def sleep(self, dt_s: float) -> None:  # pragma: no cover - never awaited here
        raise AssertionError


def _service(tracking: dict[str, object], swarm: dict[str, object] | None = None,
             sysid: int = 1) -> TrackingService:
    s = settings_from_dict({
        "vehicle": {"sysid": sysid}, "tracking": tracking,
        "limits": {"bank_limit_deg": 45.0, "bank_rate_limit_deg_s": 60.0},
        "swarm": {"enabled": True, **swarm} if swarm is not None else {}})
    svc = TrackingService(s, _Clock())
    svc.tracker.params["ROLL_LIMIT_DEG"] = 45.0
    return svc


def _vehicle(t_s: float, north_m: float, east_m: float, course_rad: float, roll_rad: float
             ) -> VehicleState:
    v = 25.0
    return VehicleState(t_s, north_m, east_m, 100.0, course_rad, v, v, roll_rad, course_rad,
                        v * math.cos(course_rad), v * math.sin(course_rad), "GUIDED", True)


def _estimate(t_s: float) -> TargetEstimate:
    return TargetEstimate(t_s, np.array([40.0, -30.0, 0.6, 9.0]), np.diag([4.0, 4.0, 0.01, 0.2]),
                          0.02, 1e-6)


GEOMETRIES = [(150.0, 80.0, 1.2, 0.3), (-260.0, 40.0, -2.0, -0.2), (20.0, -210.0, 0.1, 0.0),
              (400.0, 400.0, 3.0, 0.5)]

SERVICE_LAW = {"mcg": {"guidance": "mcg", "iclgl_inside": "paper"},
               "iclgl": {"guidance": "iclgl", "iclgl_inside": "paper"},
               "iclgl_sym": {"guidance": "iclgl", "iclgl_inside": "symmetric"},
               # ICLGL's gains play no part here; the evaluation keeps eq. 21's.
               "lvfg": {"guidance": "lvfg", "iclgl_inside": "paper"},
               "l1": {"guidance": "l1", "iclgl_inside": "paper"}}


def _eval_inputs(vs: VehicleState, est: TargetEstimate, prev_bank_rad: float, dt_s: float,
                 peers: tuple[PeerReport, ...] = ()) -> StepInputs:
    """What the evaluation hands the step, here from the same telemetry and estimate."""
    return StepInputs(vs.t_s, gd.own_from_vehicle_state(vs), gd.target_from_estimate(est),
                      (0.0, 0.0), vs.roll_rad, prev_bank_rad, dt_s, peers)


@pytest.mark.parametrize("law", LAWS)
def test_closed_loop_step_is_the_service_step(law: str) -> None:
    tracking = {**SERVICE_LAW[law], "wind_estimate": False}
    cl = ClosedLoopConfig(law=law, target=straight_target(0.0, 0.0, 0.0, 8.0),  # type: ignore[arg-type]
                          duration_s=1.0, limits=LIMITS)
    svc = _service(tracking)
    # Alone (no coordination), the ring id and the coordination gains play no part.
    shaper = svc.shaper
    assert shaper.config() == replace(cl.step_config, uav_id=1,
                                      coordination_gains=shaper.config().coordination_gains)
    memory = None
    for k, (n, e, course, roll) in enumerate(GEOMETRIES * 3):
        t_s = 10.0 + 0.05 * k
        vs, est = _vehicle(t_s, n, e, course, roll), _estimate(t_s)
        inputs = shaper.inputs(t_s, vs, est)
        assert inputs == _eval_inputs(vs, est, inputs.prev_bank_rad, inputs.dt_s)
        cmd_svc, accel_svc = shaper.command(t_s, vs, est)
        out = decide(cl.step_config, inputs, memory)
        memory = out.memory
        assert cmd_svc is not None and out.command is not None
        assert (cmd_svc, accel_svc) == (out.command, out.accel_m_s2)
        shaper.sent(t_s, cmd_svc)


@pytest.mark.parametrize("law", COORD_LAWS)
def test_coordination_step_is_the_swarm_service_step(law: str,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    sysid = 2
    gains = CoordinationGains(peer_timeout_s=3.0, min_separation_m=50.0)
    cc = replace(CoordinationConfig(law=law, limits=LIMITS, gains=gains),  # type: ignore[arg-type]
                 iclgl_gains=gd.IclglGains())
    svc = _service({"guidance": "iclgl", "wind_estimate": False,
                    "iclgl_inside": "symmetric" if law == "improved" else "paper"},
                   {"law": law, "peer_timeout_s": 3.0, "min_separation_m": 50.0}, sysid)
    assert svc.swarm is not None
    shaper = svc.shaper
    assert shaper.config() == cc.step_config(sysid)
    for k, (n, e, course, roll) in enumerate(GEOMETRIES):
        t_s = 20.0 + 0.05 * k
        peers = (PeerReport(1, t_s - 0.2, 0.4, 0.12, n + 60.0, e - 20.0, 20.0, 10.0),
                 PeerReport(3, t_s - 0.1, 2.5, 0.12, -150.0, 90.0, -5.0, 24.0))
        # The peers' reports as the bus would have them (its tests cover how they get there).
        monkeypatch.setattr(svc.swarm, "reports", lambda _t, p=peers: list(p))
        vs, est = _vehicle(t_s, n, e, course, roll), _estimate(t_s)
        inputs = shaper.inputs(t_s, vs, est)
        own = replace(gd.own_from_vehicle_state(vs),
                      airspeed_rate_m_s2=svc.swarm.airspeed_rate_m_s2(vs))
        assert inputs == replace(_eval_inputs(vs, est, inputs.prev_bank_rad, inputs.dt_s, peers),
                                 own=own, peers=list(peers))
        cmd_svc, accel_svc = shaper.command(t_s, vs, est)
        out = decide(cc.step_config(sysid), inputs)
        assert cmd_svc is not None and out.command is not None
        assert (cmd_svc, accel_svc) == (out.command, out.accel_m_s2)
        shaper.sent(t_s, cmd_svc)
