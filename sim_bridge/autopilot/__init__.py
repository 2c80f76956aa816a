"""Autopilot personalities: ArduPlane and PX4 (sans-io; the endpoint moves the bytes).

Frame throughout: local NED about home, radians and SI units.

- ``personality``: one policy object per firmware (``ARDUPLANE``, ``PX4``):
  everything that differs between them, assembled from the modules below;
- ``modes``: mode numbers, HEARTBEAT encoding and what each mode flies;
- ``params``: their parameter tables, where the flown quantities are in them,
  and PARAM_VALUE encodings;
- ``attitude``: SET_ATTITUDE_TARGET decoded, and the interface of a
  personality's attitude-target semantics: ``guided`` (ArduPlane GUIDED,
  GUIDED_TIMEOUT) and ``offboard`` (PX4 set-point stream, OFFBOARD entry,
  COM_OF_LOSS_T / COM_OBL_RC_ACT failsafe);
- ``l1``: the autopilot's own loiter (ArduPilot's L1 ``update_loiter``);
- ``core``: the state machine (modes, commands, failsafes, control laws)
  producing the inner-loop set-points; it runs either policy;
- ``telemetry``: message builders and stream intervals;
- ``vehicle``: one vehicle (aircraft + autopilot + sensor component) driven by
  decoded messages and simulated time.
"""
