"""The live view's HTTP side: ``/`` serves the page, ``/state.json`` the latest snapshot.

An aiohttp server in the service's own event loop, for ground tests: a browser
on the bench (or, with a host configured, on the ground station's network)
polls ``/state.json`` about five times a second and draws it
(:mod:`companion.adapters.live.page`). The tracking loop is never waited on:

- a snapshot is built only when a page asks for one, and at most once every
  ``MIN_REBUILD_S`` (wall) however many pages poll; in between the same bytes
  are served again;
- the JSON is finite: NaN and infinities become ``null`` (:func:`finite_json`);
- a snapshot that raises is a 500 for that request and a log line (rate
  limited), never an exception in the loop; a client that goes away mid-request
  is aiohttp's to handle;
- :meth:`LiveServer.close` returns within ``STOP_TIMEOUT_S``.

The page loads nothing from elsewhere (inline script and style, one canvas), and
the ``Content-Security-Policy`` header forbids it to, so it works offline.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from aiohttp import web

from companion.adapters.live.address import DEFAULT_HOST, DEFAULT_PORT
from companion.adapters.live.page import PAGE_HTML

log = logging.getLogger("companion.live.server")

MIN_REBUILD_S = 0.1  # wall: at most ten snapshots a second, whatever the clients
STOP_TIMEOUT_S = 0.5  # close() returns within this (wall)
HANDLER_GRACE_S = 0.2  # requests still being answered when closing get this long
ERROR_LOG_PERIOD_S = 10.0  # a failing snapshot is logged at most this often
CSP = ("default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; "
       "connect-src 'self'; img-src 'self' data:")

Snapshot = Callable[[], Mapping[str, Any]]


def finite_json(value: Any) -> Any:
    """``value`` with every non-finite float as None, numpy scalars and arrays as Python."""
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite_json(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return finite_json(float(value))
    return str(value)


def encode_snapshot(snapshot: Mapping[str, Any]) -> bytes:
    """The snapshot as strict JSON (``allow_nan=False``: a NaN that slipped through raises)."""
    return json.dumps(finite_json(snapshot), allow_nan=False,
                      separators=(",", ":")).encode()


class LiveServer:
    """``/`` and ``/state.json`` on ``host:port`` (port 0: a free one; see :attr:`port`).

    Use as ``async with LiveServer(snapshot, host, port) as server: ...``; the
    snapshot callable runs in the loop, on request, and must be cheap.
    """

    def __init__(self, snapshot: Snapshot, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 page: str = PAGE_HTML) -> None:
        self._snapshot = snapshot
        self.host = host
        self.requested_port = port
        self._page = page.encode()
        self._runner: web.AppRunner | None = None
        self._body = b""
        self._built_at = -math.inf
        self._error_logged_at = -math.inf
        self.port = 0
        self.snapshots = 0  # built
        self.requests = 0  # /state.json answered (built or cached)
        self.errors = 0  # snapshots that raised

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    async def start(self) -> None:
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/state.json", self._state)
        runner = web.AppRunner(app, access_log=None, handle_signals=False,
                               shutdown_timeout=HANDLER_GRACE_S)
        await runner.setup()
        try:
            site = web.TCPSite(runner, self.host, self.requested_port)
            await site.start()
        except BaseException:
            await runner.cleanup()
            raise
        self._runner = runner
        self.port = int(runner.addresses[0][1])
        log.debug("live event=listening url=%s", self.url)

    async def close(self) -> None:
        """Stop listening and drop the connections, within ``STOP_TIMEOUT_S``."""
        runner, self._runner = self._runner, None
        if runner is None:
            return
        cleanup = asyncio.ensure_future(runner.cleanup())
        done, _ = await asyncio.wait({cleanup}, timeout=STOP_TIMEOUT_S)
        if not done:
            cleanup.cancel()
            log.error("live event=stop_timeout bound_s=%.1f", STOP_TIMEOUT_S)
        elif not cleanup.cancelled() and cleanup.exception() is not None:
            log.debug("live event=cleanup_failed error=%r", cleanup.exception())

    async def __aenter__(self) -> LiveServer:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # -- handlers ------------------------------------------------------------
    async def _index(self, _request: web.Request) -> web.Response:
        return web.Response(body=self._page, content_type="text/html", charset="utf-8",
                            headers={"Cache-Control": "no-store",
                                     "Content-Security-Policy": CSP})

    async def _state(self, _request: web.Request) -> web.Response:
        now = asyncio.get_running_loop().time()
        if now - self._built_at >= MIN_REBUILD_S:
            try:
                self._body = encode_snapshot(self._snapshot())
            except Exception as exc:  # nothing a snapshot does may reach the loop
                self.errors += 1
                if now - self._error_logged_at >= ERROR_LOG_PERIOD_S:
                    self._error_logged_at = now
                    log.warning("live event=snapshot_failed error=%r", exc)
                return web.Response(status=500, text=f"snapshot failed: {type(exc).__name__}",
                                    headers={"Cache-Control": "no-store"})
            self._built_at = now
            self.snapshots += 1
        self.requests += 1
        return web.Response(body=self._body, content_type="application/json",
                            headers={"Cache-Control": "no-store"})


__all__ = ["LiveServer", "encode_snapshot", "finite_json"]
