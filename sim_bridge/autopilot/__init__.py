"""Autopilot personalities: ArduPlane and PX4 (sans-io; the endpoint moves the bytes).

- ``modes``: mode numbers and HEARTBEAT encoding of both firmwares;
- ``params``: their parameter tables and PARAM_VALUE encodings;
- ``l1``: the autopilot's own loiter (ArduPilot's L1 ``update_loiter``);
- ``core``: the state machine (modes, GUIDED/OFFBOARD set-points, timeouts,
  failsafes, commands) producing the inner-loop set-points;
- ``telemetry``: message builders and stream intervals;
- ``vehicle``: one vehicle (aircraft + autopilot + sensor component) driven by
  decoded messages and simulated time.
"""
