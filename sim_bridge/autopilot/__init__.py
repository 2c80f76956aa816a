"""Autopilot personalities: ArduPlane and PX4."""
