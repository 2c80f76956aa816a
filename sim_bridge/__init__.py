"""sim_bridge: a pure-Python fixed-wing vehicle, ground target and target sensor.

It is the companion's stand-in for hardware: dynamics and world models used by
the offline evaluation, and (in ``endpoint``) a MAVLink vehicle that real
clients accept. It never imports ``companion``.
"""

__version__ = "0.1.0"
