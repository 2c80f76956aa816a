"""World: ground-target motion scripts, wind, and the target sensors (range-bearing, gimbal
camera with its MAVLink components, the cooperative target's GNSS and radio)."""
