"""`swarm-ctl`: list live robots, press their keys, stop them, and operate the world."""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import sys
import time
from typing import Any

import zenoh

from robotics import watch
from world import net
from world.argtypes import non_negative, positive
from world.errors import PayloadError
from world.protocol import Keys, dumps, robot_id_from_key

LCD_LISTEN_S = 1.0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-ctl", description="Operate a running swarm.")
    p.add_argument("--world", default="default", help="world name (default: default)")
    net.add_arguments(p)
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="live robots with their body status and LCD")
    k = sub.add_parser("key", help="press an EyeBot key (1 start, 2 LCD page, 4 stop)")
    k.add_argument("key", type=int, choices=(1, 2, 3, 4))
    target = k.add_mutually_exclusive_group(required=True)
    target.add_argument("--id", type=int)
    target.add_argument("--all", action="store_true")
    s = sub.add_parser(
        "stop", help="shut a robot process down gracefully (needs the operator's login)"
    )
    s.add_argument("--id", type=int, required=True)
    w = sub.add_parser(
        "world",
        help="world admin: status, pause, pause_at, resume, speed, snapshot, checkpoint",
    )
    w.add_argument(
        "op",
        choices=("status", "pause", "pause_at", "resume", "speed", "snapshot", "checkpoint"),
    )
    w.add_argument(
        "value",
        nargs="?",
        help="speed factor, simulated seconds to pause at, or the snapshot/checkpoint name "
        "(relative to the world's --out-dir)",
    )
    pw = sub.add_parser("watch", help="print a progress line every SIM_SECONDS, and events")
    pw.add_argument(
        "--every",
        type=positive,
        default=10.0,
        metavar="SIM_SECONDS",
        help="simulated seconds between progress lines (default 10)",
    )
    pw.add_argument(
        "--snapshot",
        metavar="PNG",
        help="also have the world write this PNG at every line, by a name relative to its "
        "--out-dir, replacing the last one (needs the operator's login)",
    )
    return p


async def admin(
    session: zenoh.Session, keys: Keys, op: str, fields: dict[str, Any]
) -> dict[str, Any]:
    replies = await net.query(session, keys.admin(op), dumps(fields), timeout=5.0)
    if not replies:
        raise RuntimeError(
            "the world does not answer (it is down, or this login may not call admin "
            "operations: only the operator's may)"
        )
    reply = replies[0]
    if reply.ok is None:
        raise RuntimeError(reply.err.payload.to_bytes().decode() if reply.err else "refused")
    data: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
    return data


async def admin_patiently(
    session: zenoh.Session, keys: Keys, op: str, fields: dict[str, Any], wait_s: float
) -> dict[str, Any]:
    """An admin operation, asked again for up to `wait_s` while the world is still starting
    and not answering, or answers Zenoh's own "Timeout" (too busy, on a loaded machine).
    The world's own refusals (JSON errors) raise RuntimeError at once."""
    deadline = time.monotonic() + wait_s
    while True:
        replies = await net.query(session, keys.admin(op), dumps(fields), timeout=10.0)
        if replies and replies[0].ok is not None:
            data: dict[str, Any] = json.loads(replies[0].ok.payload.to_bytes())
            return data
        if replies and replies[0].err is not None:
            text = replies[0].err.payload.to_string()
            if text.startswith("{"):
                raise RuntimeError(f"the world refused admin {op}: {text}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"the world did not answer admin {op} within {wait_s:.0f} s")
        await asyncio.sleep(0.1)


async def list_robots(session: zenoh.Session, keys: Keys) -> list[dict[str, Any]]:
    loop = asyncio.get_running_loop()
    lcds: dict[int, list[str]] = {}

    def on_lcd(sample: zenoh.Sample) -> None:
        with contextlib.suppress(PayloadError, ValueError, KeyError):
            lcds[robot_id_from_key(str(sample.key_expr), "robot")] = json.loads(
                sample.payload.to_bytes()
            )["lines"]

    sub = session.declare_subscriber(f"{keys.root}/robot/*/lcd", net.to_loop(loop, on_lcd))
    tokens: list[zenoh.Reply] = []
    done = loop.create_future()
    session.liveliness().get(
        f"{keys.root}/alive/*",
        net.to_loop(loop, tokens.append, lambda: done.set_result(None)),
    )
    await done
    try:
        status = {
            r["id"]: r["status"] for r in (await admin(session, keys, "status", {}))["robots"]
        }
    except RuntimeError:
        status = {}
    await asyncio.sleep(LCD_LISTEN_S)
    sub.undeclare()
    ids = sorted(
        {robot_id_from_key(str(t.ok.key_expr), "alive") for t in tokens if t.ok} | set(status)
    )
    return [
        {
            "id": i,
            "process": "live"
            if any(t.ok and str(t.ok.key_expr).endswith(f"/{i}") for t in tokens)
            else "gone",
            "body": status.get(i, "none"),
            "lcd": lcds.get(i, []),
        }
        for i in ids
    ]


async def run(args: argparse.Namespace) -> int:
    keys = Keys(args.world)
    session = net.open_session(net.options_from_args(args))
    try:
        await asyncio.sleep(0.3)  # let the session find its peers
        if args.command == "watch":
            return await watch.run(
                session, keys, every=args.every, snapshot=args.snapshot, out=sys.stdout
            )
        if args.command == "list":
            for r in await list_robots(session, keys):
                lcd = " | ".join(line for line in r["lcd"] if line)
                print(f"robot {r['id']:>4}  process {r['process']:<4}  body {r['body']:<6}  {lcd}")
        elif args.command == "key":
            key = keys.key_all if args.all else keys.key(args.id)
            session.put(key, dumps({"key": args.key}))
        elif args.command == "stop":
            session.put(keys.ctl(args.id), dumps({"op": "shutdown"}))
        else:
            fields: dict[str, Any] = {}
            if args.op == "speed":
                fields["speed"] = args.value
            elif args.op == "pause_at":
                fields["t"] = args.value
            elif args.op in ("snapshot", "checkpoint") and args.value:
                fields["path"] = args.value  # a name inside the world's --out-dir
            print(json.dumps(await admin(session, keys, args.op, fields), indent=1))
        await asyncio.sleep(0.2)  # let puts leave before the session closes
    except RuntimeError as exc:
        print(f"swarm-ctl: {exc}", file=sys.stderr)
        return 1
    finally:
        session.close()
    return 0


NUMERIC_OPS = {"speed": positive, "pause_at": non_negative}
"""World operations whose value is a number, with its check."""


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "world" and args.op in NUMERIC_OPS:
        if args.value is None:
            parser.error(f"world {args.op} needs a value")
        try:
            args.value = NUMERIC_OPS[args.op](args.value)
        except argparse.ArgumentTypeError as exc:
            parser.error(f"world {args.op}: {exc}")
    return asyncio.run(run(args))


if __name__ == "__main__":
    sys.exit(main())
