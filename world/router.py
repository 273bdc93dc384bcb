"""`swarm-router`: a Zenoh session in router mode, the rendezvous that outlives the world.

Robots, the world and observers on other hosts connect to it (explicit TCP endpoints,
multicast off).  Robot-to-robot radio and liveliness go on through it while the world is
down or restarting (DESIGN rule 2; docs/decisions.md, "A router for multi-host runs").
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import signal
import sys

from world import net
from world.argtypes import endpoint

log = logging.getLogger("swarm.router")
DEFAULT_LISTEN = "tcp/0.0.0.0:7447"
PARENT_ENV = "SWARM_PARENT_PID"
"""Set by a launcher (swarm-chaos): the router stops when its launcher is gone."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-router",
        description="Zenoh router for multi-host swarms: robots, world and observers connect "
        "to it, and robot-to-robot radio keeps working while the world is down.",
    )
    p.add_argument(
        "--listen",
        action="append",
        type=endpoint,
        metavar="ENDPOINT",
        help=f"endpoint to listen on, repeatable (default {DEFAULT_LISTEN})",
    )
    p.add_argument(
        "--connect",
        action="append",
        type=endpoint,
        default=[],
        metavar="ENDPOINT",
        help="another router to connect to, repeatable (default none)",
    )
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="a Zenoh JSON5 config file; --listen and --connect override its endpoints",
    )
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    return p


async def serve(stop: asyncio.Event, ready: str) -> None:
    """Wait for SIGINT/SIGTERM, or for the launcher that set SWARM_PARENT_PID to go.
    `ready` is logged once the signal handlers are in place (a launcher may wait for it)."""
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    log.info("%s", ready)
    parent = os.environ.get(PARENT_ENV, "")
    while not stop.is_set():
        if parent.isdigit() and os.getppid() != int(parent):
            log.warning("launcher %s is gone; stopping", parent)
            break
        try:
            async with asyncio.timeout(0.5):
                await stop.wait()
        except TimeoutError:
            continue


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(asctime)s router %(levelname)s %(message)s")
    listen = tuple(args.listen or ([] if args.zenoh_config else [DEFAULT_LISTEN]))
    opts = net.NetOptions(
        connect=tuple(args.connect), listen=listen, config_file=args.zenoh_config, mode="router"
    )
    try:
        session = net.open_session(opts)
    except Exception as exc:  # zenoh raises ZError, a bad config file FileNotFoundError
        print(f"swarm-router: cannot open the Zenoh router: {exc}", file=sys.stderr)
        return 3
    ready = f"router {session.zid()} listening on {', '.join(listen) or '(config file)'}"
    try:
        asyncio.run(serve(asyncio.Event(), ready))
    finally:
        session.close()
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
