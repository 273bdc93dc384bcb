"""The viewer's web server (aiohttp): the static page and one WebSocket per open page.

`/` serves viewer/static/index.html, `/static/*` its script and style, `/ws` the live
data (JSON text messages, see viewer/static/app.js for their shapes) and `/healthz` the
hello message as JSON.  A WebSocket is refused when its Origin is another site's, so a
web page elsewhere cannot drive the robots or the world through a viewer it knows the
port of (the viewer acts with its own Zenoh credentials).  Incoming messages are bounded in size and
rate and validated (viewer/commands.py); bad ones get an error reply and are counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from pathlib import Path
from urllib.parse import urlsplit

from aiohttp import WSCloseCode, WSMsgType, web

from viewer.commands import MAX_COMMAND_BYTES, parse_command
from viewer.errors import BadRequest
from viewer.sources import Source, View, reply
from world.guard import TokenBucket
from world.protocol import dumps

log = logging.getLogger("swarm.view")
STATIC = Path(__file__).with_name("static")
SEND_PERIOD_S = 0.1
"""A page gets at most ten state messages a second."""
COMMANDS_PER_S = 20.0
SOURCE_KEY = web.AppKey("source", Source)
SOCKETS_KEY = web.AppKey("sockets", set[web.WebSocketResponse])


def make_app(source: Source) -> web.Application:
    app = web.Application(client_max_size=64 << 10)
    app[SOURCE_KEY] = source
    app[SOCKETS_KEY] = set()
    app.on_shutdown.append(_close_sockets)
    app.router.add_get("/", _index)
    app.router.add_get("/ws", _websocket)
    app.router.add_get("/healthz", _health)
    app.router.add_static("/static", STATIC, show_index=False, follow_symlinks=False)
    return app


async def _close_sockets(app: web.Application) -> None:
    """Open pages are told the viewer is going, instead of holding up its shutdown."""
    sockets = app[SOCKETS_KEY]
    for ws in list(sockets):
        await ws.close(code=WSCloseCode.GOING_AWAY, message=b"swarm-view is stopping")


async def _index(_request: web.Request) -> web.FileResponse:
    return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})


async def _health(request: web.Request) -> web.Response:
    return web.json_response(request.app[SOURCE_KEY].hello())


def same_origin(request: web.Request) -> bool:
    """No Origin (not a browser) or the page's own origin."""
    origin = request.headers.get("Origin")
    return origin is None or urlsplit(origin).netloc == request.host


async def _websocket(request: web.Request) -> web.StreamResponse:
    if not same_origin(request):
        raise web.HTTPForbidden(text="cross-origin WebSocket refused")
    ws = web.WebSocketResponse(heartbeat=10.0, max_msg_size=MAX_COMMAND_BYTES * 4)
    await ws.prepare(request)
    request.app[SOCKETS_KEY].add(ws)
    source = request.app[SOURCE_KEY]
    view = source.open_view()
    bucket = TokenBucket(COMMANDS_PER_S, COMMANDS_PER_S)
    try:
        await ws.send_str(dumps(source.hello()).decode())
        sender = asyncio.create_task(_send_loop(ws, view), name="ws sender")
        try:
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue  # binary frames mean nothing here
                answer = await _answer(view, bucket, str(msg.data))
                await ws.send_str(dumps(answer).decode())
        finally:
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, ConnectionError):
                await sender
    except ConnectionError:
        pass
    finally:
        request.app[SOCKETS_KEY].discard(ws)
        view.close()
        await ws.close()
    return ws


async def _answer(view: View, bucket: TokenBucket, text: str) -> dict[str, object]:
    if not bucket.allow():
        return reply("?", False, f"more than {COMMANDS_PER_S:.0f} requests a second")
    try:
        cmd = parse_command(text)
    except BadRequest as exc:
        log.debug("bad request from a page: %s", exc)
        return reply("?", False, f"bad request: {exc}")
    return await view.command(cmd)


async def _send_loop(ws: web.WebSocketResponse, view: View) -> None:
    while not ws.closed:
        for message in view.poll():
            await ws.send_str(dumps(message).decode())
        await asyncio.sleep(SEND_PERIOD_S)


@contextlib.asynccontextmanager
async def serving(source: Source, host: str, port: int) -> AsyncIterator[str]:
    """Serve the page until the block ends; yields the URL (port 0 picks a free port)."""
    runner = web.AppRunner(make_app(source), access_log=None, shutdown_timeout=1.0)
    await runner.setup()
    try:
        site = web.TCPSite(runner, host, port)
        await site.start()
        bound = runner.addresses[0]
        yield f"http://{host}:{bound[1]}/"
    finally:
        await runner.cleanup()
