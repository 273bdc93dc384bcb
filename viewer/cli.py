"""`swarm-view`: the swarm in the browser, live from a world or replayed from a recording."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import signal
import sys
from pathlib import Path

from viewer.errors import RecordingError
from viewer.live import LiveFeed
from viewer.recording import Recording
from viewer.sources import LiveSource, ReplaySource, Source
from viewer.state import LiveState
from viewer.web import serving
from world import net
from world.protocol import Keys

log = logging.getLogger("swarm.view")
PARENT_ENV = "SWARM_PARENT_PID"
DEFAULT_PORT = 8080


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-view",
        description="Serve a web page showing the swarm live (arena, robots with their camera, "
        "LCD and keys, clustering metrics), or replaying a recording.",
    )
    p.add_argument("--world", default="default", help="world name (keys under swarm/<world>/)")
    p.add_argument("--host", default="127.0.0.1", help="HTTP address (default 127.0.0.1)")
    p.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"HTTP port (default {DEFAULT_PORT})"
    )
    p.add_argument(
        "--read-only",
        action="store_true",
        help="offer no world controls or key presses (for observer credentials: the "
        "router only lets the operator's pause, resume, speed and keys through)",
    )
    p.add_argument(
        "--replay", metavar="FILE.mcap", help="replay a recording (swarm-world --record)"
    )
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    net.add_arguments(p)
    return p


async def serve(source: Source, host: str, port: int, feed: LiveFeed | None) -> None:
    """Serve until SIGINT or SIGTERM (or the launcher that started us is gone)."""
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    async with serving(source, host, port) as url, asyncio.TaskGroup() as tg:
        print(f"swarm-view: serving {url}", flush=True)
        tasks = []
        if feed is not None:
            tasks.append(tg.create_task(feed.run_cameras(), name="cameras"))
        parent = os.environ.get(PARENT_ENV, "")
        if parent.isdigit():
            tasks.append(tg.create_task(_watch_parent(int(parent), stop), name="parent"))
        await stop.wait()
        for task in tasks:
            task.cancel()


async def _watch_parent(parent: int, stop: asyncio.Event) -> None:
    """A viewer started by swarm-demo ends with it, even after a kill -9."""
    while os.getppid() == parent:
        await asyncio.sleep(0.5)
    stop.set()


async def run_live(args: argparse.Namespace) -> int:
    session = net.open_session(net.options_from_args(args))
    feed = LiveFeed(session, Keys(args.world), LiveState(), admin=not args.read_only)
    try:
        feed.declare()
        await serve(LiveSource(feed), args.host, args.port, feed)
    finally:
        feed.close()
        session.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s view %(levelname)s %(message)s")
    if not 0 <= args.port <= 65535:
        print("swarm-view: --port must be in 0..65535", file=sys.stderr)
        return 2
    try:
        if args.replay:
            recording = Recording.load(args.replay)
            source = ReplaySource(recording, Path(args.replay).name)
            asyncio.run(serve(source, args.host, args.port, None))
            return 0
        return asyncio.run(run_live(args))
    except RecordingError as exc:
        print(f"swarm-view: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:  # a --zenoh-config that is not there
        print(f"swarm-view: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the port is taken, the address is wrong
        print(f"swarm-view: cannot serve on {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        with contextlib.suppress(Exception):
            sys.stderr.write("\n")
        return 0


if __name__ == "__main__":
    sys.exit(main())
