"""`swarm-keys`: issue a deployment's credentials (docs/protocol.md, "Security").

`swarm-keys init DIR --robots N` writes a CA, the router's TLS certificate, a password
per process and one Zenoh config per process: `router.json5` (with the access policy),
`world.json5`, `operator.json5`, `observer.json5` and `robot-<id>.json5`.  Each
process is then started with `--zenoh-config DIR/<name>.json5`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from world.argtypes import endpoint
from world.protocol import MAX_ROBOT_ID
from world.security import DEFAULT_LISTEN, SECURE_TRANSPORTS, Deployment, DeploymentError


def robot_count_or_ids(text: str) -> list[int]:
    """`4` is robots 1..4; `0-3` or `1,5,9` name the ids."""
    return list(range(1, int(text) + 1)) if text.isdigit() else robot_ids(text)


def robot_ids(text: str) -> list[int]:
    """`9`, `9-12` or `1,5,9-12`: the ids named."""
    try:
        ids: list[int] = []
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            ids += range(int(lo), int(hi or lo) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a robot id list like 9 or 1-4,9: {text!r}") from None
    if not ids or min(ids) < 0 or max(ids) > MAX_ROBOT_ID:
        raise argparse.ArgumentTypeError(f"robot ids must lie in 0..{MAX_ROBOT_ID}: {text!r}")
    return ids


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="swarm-keys",
        description="Issue a CA and the router's certificate (for QUIC or TLS), passwords and access-controlled Zenoh configs "
        "for a router, a world, an operator, an observer and N robots.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    init = sub.add_parser("init", help="make a new deployment directory")
    init.add_argument("dir", type=Path)
    init.add_argument(
        "--robots",
        type=robot_count_or_ids,
        default=robot_count_or_ids("8"),
        metavar="N|IDS",
        help="robots to issue: a count (ids 1..N) or ids like 0-3,7 (default 8)",
    )
    init.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="NAME",
        help="a name or address the router is reached by, repeatable; the first is "
        "what clients dial (default localhost)",
    )
    init.add_argument(
        "--listen",
        type=endpoint,
        default=DEFAULT_LISTEN,
        metavar="ENDPOINT",
        help=f"the router's endpoint, tls/ or quic/ (default {DEFAULT_LISTEN}; "
        "tls/0.0.0.0:7447 for other hosts)",
    )
    init.add_argument(
        "--connect",
        type=endpoint,
        default=None,
        metavar="ENDPOINT",
        help="what clients dial (default <listen protocol>/<first --host>:<listen port>)",
    )
    add = sub.add_parser("add-robot", help="issue more robots (restart the router after)")
    add.add_argument("dir", type=Path)
    add.add_argument("ids", type=robot_ids, metavar="IDS", help="ids like 9 or 9-12,20")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.command == "init":
            protocols = {e.split("/", 1)[0] for e in (args.listen, args.connect) if e}
            if not protocols <= set(SECURE_TRANSPORTS):
                print(
                    "swarm-keys: endpoints must be tls/HOST:PORT or quic/HOST:PORT",
                    file=sys.stderr,
                )
                return 2
            dep = Deployment.init(
                args.dir, args.robots, hosts=args.host, listen=args.listen, connect=args.connect
            )
        else:
            dep = Deployment(args.dir.resolve())
            dep.add_robots(args.ids)
    except DeploymentError as exc:
        print(f"swarm-keys: {exc}", file=sys.stderr)
        return 1
    print(f"deployment in {dep.root}: robots {_span(dep.robot_ids)}; clients dial {dep.connect}")
    return 0


def _span(ids: list[int]) -> str:
    """`1-4,9 (5)`: the ids as the --robots syntax writes them."""
    runs: list[list[int]] = []
    for n in ids:
        if runs and n == runs[-1][1] + 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    text = ",".join(f"{a}-{b}" if b > a else str(a) for a, b in runs)
    return f"{text} ({len(ids)})" if ids else "none"


if __name__ == "__main__":
    sys.exit(main())
