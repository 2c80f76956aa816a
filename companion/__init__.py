"""Standoff tracking of a moving ground target by fixed-wing UAVs.

Layers: ``companion.core`` (pure mathematics: estimation, guidance,
coordination), ``companion.adapters`` (MAVLink, MQTT), ``companion.service``
(the onboard daemon), ``companion.eval`` (offline evaluation of the paper's
scenarios). See the README for the commands.
"""

__version__ = "0.1.0"
