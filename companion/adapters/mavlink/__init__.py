"""MAVLink adapter: codec per peer, asyncio transports, vehicle state, command sender."""
