"""Live view adapter: a small HTTP server for a browser on the ground (aiohttp)."""
