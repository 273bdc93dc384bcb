"""Zenoh plumbing shared by every process: session configuration and the asyncio bridge.

Zenoh calls back on its own threads.  Everything here hands a sample to the event loop
with ``loop.call_soon_threadsafe`` and never blocks or calls Zenoh from a callback
(DESIGN.md, "Thread to task mapping").
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
LEASE_MS = 3000
"""Short lease, so a hung or partitioned robot's liveliness token goes within seconds."""


@dataclass(frozen=True)
class NetOptions:
    """How a process joins the Zenoh network (see `add_arguments`)."""

    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config_file: str | None = None
    mode: str | None = "peer"
    """None: the mode of `config_file` (Zenoh's default, peer, if it names none)."""
    extra: dict[str, Any] = field(default_factory=dict)


def add_arguments(
    parser: Any,
    *,
    listen_default: tuple[str, ...] = (),
    connect_default: tuple[str, ...] = (DEFAULT_ENDPOINT,),
    mode_default: str = "peer",
) -> None:
    """The connection flags every entry point shares."""
    g = parser.add_argument_group("network (Eclipse Zenoh)")
    g.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        default=None,
        help=f"endpoint to connect to, repeatable (default: {', '.join(connect_default) or 'none'})",
    )
    g.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        default=None,
        help=f"endpoint to listen on, repeatable (default: {', '.join(listen_default) or 'an ephemeral loopback port'})",
    )
    g.add_argument(
        "--zenoh-config",
        metavar="FILE",
        default=None,
        help="a Zenoh JSON5 config file; --connect and --listen override its endpoints",
    )
    g.add_argument(
        "--mode",
        choices=("peer", "client", "router"),
        default=None,
        help=f"Zenoh session mode (default: {mode_default}, or the mode of the --zenoh-config file)",
    )
    parser.set_defaults(
        _listen_default=listen_default, _connect_default=connect_default, _mode_default=mode_default
    )


def options_from_args(args: Any) -> NetOptions:
    connect = tuple(args.connect) if args.connect else tuple(args._connect_default)
    listen = (
        tuple(args.listen)
        if args.listen
        else (() if args.zenoh_config else tuple(args._listen_default))
    )
    if args.zenoh_config and not args.connect:
        connect = ()
    mode = args.mode or (None if args.zenoh_config else args._mode_default)
    return NetOptions(connect=connect, listen=listen, config_file=args.zenoh_config, mode=mode)


def make_config(opts: NetOptions) -> zenoh.Config:
    """Explicit endpoints, multicast scouting off, short lease."""
    if opts.config_file:
        if not Path(opts.config_file).is_file():
            raise FileNotFoundError(f"Zenoh config file {opts.config_file} does not exist")
        conf = zenoh.Config.from_file(opts.config_file)
    else:
        conf = zenoh.Config()
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("transport/link/tx/lease", str(LEASE_MS))
        conf.insert_json5("transport/link/tx/keep_alive", "4")
    if opts.mode is not None:
        conf.insert_json5("mode", json.dumps(opts.mode))
    if opts.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(opts.connect)))
    listen = list(opts.listen) or (
        ["tcp/127.0.0.1:0"] if opts.mode == "peer" and not opts.config_file else []
    )
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    for key, value in opts.extra.items():
        conf.insert_json5(key, json.dumps(value))
    return conf


def authenticated(opts: NetOptions) -> bool:
    """Whether the session logs in (a `swarm-keys` config): then the router's access
    policy, not the payloads, decides what it may do (docs/protocol.md, "Security")."""
    if not opts.config_file or not Path(opts.config_file).is_file():
        return False
    user = zenoh.Config.from_file(opts.config_file).get_json("transport/auth/usrpwd/user")
    return json.loads(user) is not None


def has_subscribers(publisher: zenoh.Publisher) -> bool:
    """Whether anyone subscribes to what `publisher` puts (so its message is worth making).

    zenoh-python's stub says `matching_status` is a bool; at run time it is a
    `MatchingStatus` with a `matching` flag."""
    status: Any = publisher.matching_status
    return bool(status.matching)


def open_session(opts: NetOptions) -> zenoh.Session:
    return zenoh.open(make_config(opts))


def to_loop(
    loop: asyncio.AbstractEventLoop,
    fn: Callable[[Any], None],
    drop: Callable[[], None] | None = None,
) -> zenoh.handlers.Callback[Any]:
    """A Zenoh handler that only schedules `fn(sample)` (and `drop()`) on the event loop.

    It runs directly on Zenoh's network thread (`indirect=False`): scheduling never blocks
    Zenoh, and no Python thread is started for it.  The default, indirect callbacks, starts
    one thread per handler, which for a handler per query costs a thread start on every
    sensor read and, under load, has been seen to block the event loop in `Thread.start`.
    """

    def schedule(call: Callable[..., None], *args: Any) -> None:
        # The loop may have closed while Zenoh was shutting down.
        with contextlib.suppress(RuntimeError):
            loop.call_soon_threadsafe(call, *args)

    on_drop = None if drop is None else (lambda: schedule(drop))
    return zenoh.handlers.Callback(lambda item: schedule(fn, item), on_drop, indirect=False)


async def query(
    session: zenoh.Session,
    key: str,
    payload: bytes | None = None,
    timeout: float = 2.0,
    attachment: bytes | None = None,
) -> list[zenoh.Reply]:
    """A Zenoh get awaited on the event loop; returns every reply that came before `timeout`."""
    return await _replies(
        lambda handler: session.get(
            key,
            handler,
            payload=payload,
            timeout=timeout,
            attachment=attachment,
            target=zenoh.QueryTarget.ALL,
        )
    )


async def liveliness_get(session: zenoh.Session, key: str, timeout: float) -> list[zenoh.Reply]:
    """The liveliness tokens matching `key` now, awaited on the event loop (as `query`)."""
    return await _replies(lambda handler: session.liveliness().get(key, handler, timeout=timeout))


async def _replies(start: Callable[[zenoh.handlers.Callback[Any]], object]) -> list[zenoh.Reply]:
    """Start a get with a handler that collects on the loop; all replies once it is done."""
    loop = asyncio.get_running_loop()
    replies: list[zenoh.Reply] = []
    finished = loop.create_future()

    def finish() -> None:
        if not finished.done():
            finished.set_result(None)

    start(to_loop(loop, replies.append, finish))
    await finished
    return replies
