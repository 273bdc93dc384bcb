"""A tiny robot program for the radio tests, run as its own process (one process, one robot).

    python -m tests.robotics.radio_peer send --id 1 --world W --connect EP \\
        --unicast 2:20 --broadcast 200 --receivers 2,3
    python -m tests.robotics.radio_peer recv --id 2 --world W --connect EP --expect 220 \\
        [--loss 0.3 --seed 7]

Both run the real runtime (`run_robot`: Zenoh session, liveliness, registration,
lockstep acks).  Handshake before any counted message, so that nothing is sent before
the receivers' radio subscriptions are known to the sender.  It uses only radio keys,
which a secured robot may use (docs/protocol.md, "Security"), with foreign messages
(v = 99) that a Radio counts as foreign without drawing from its loss generator:
  - the sender pings `radio/to/all/from/<id>`;
  - a receiver whose Radio has counted a foreign message answers `pong` on
    `radio/to/<sender>/from/<id>`;
  - the sender also waits until its unicast keys match a subscriber.
A receiver prints one JSON line (its stats and what it got) when every expected
message is accounted for (received or lost), and answers `done` the same way; the
sender exits when every receiver is done.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys

import zenoh

from robotics.radio import RadioConfig
from robotics.runtime import Devices, RobotOptions, run_robot
from world import net
from world.protocol import dumps

WAIT_S = 60.0


def answer(devices: Devices, to: int, robot_id: int, what: str) -> None:
    devices.session.put(devices.keys.radio(to, robot_id), dumps({"v": 99, what: True}))


async def send(devices: Devices, args: argparse.Namespace) -> None:
    loop = asyncio.get_running_loop()
    receivers = [int(r) for r in args.receivers.split(",")]
    pongs: set[int] = set()
    done: set[int] = set()

    def on_reply(sample: zenoh.Sample) -> None:
        msg = json.loads(sample.payload.to_bytes())
        peer = int(str(sample.key_expr).rsplit("/", 1)[-1])
        for what, into in (("pong", pongs), ("done", done)):
            if msg.get(what):
                into.add(peer)

    subs = [
        devices.session.declare_subscriber(
            devices.keys.radio(args.id, "*"), net.to_loop(loop, on_reply)
        )
    ]
    unicast = [(int(to), int(n)) for to, n in (u.split(":") for u in args.unicast)]
    pubs = [devices.session.declare_publisher(devices.keys.radio(to, args.id)) for to, _ in unicast]
    ping = dumps({"v": 99, "ping": True})
    async with asyncio.timeout(WAIT_S):
        while not (set(receivers) <= pongs and all(p.matching_status.matching for p in pubs)):
            devices.session.put(devices.keys.radio("all", args.id), ping)
            await asyncio.sleep(0.02)
    for p in pubs:
        p.undeclare()
    for to, n in unicast:
        for i in range(n):
            devices.radio.send(to, {"n": i, "to": to})
    for i in range(args.broadcast):
        devices.radio.broadcast({"n": i, "to": "all"})
    print(json.dumps({"role": "send", "stats": dict(devices.radio.stats)}), flush=True)
    async with asyncio.timeout(WAIT_S):
        while not set(receivers) <= done:
            await asyncio.sleep(0.02)
    for sub in subs:
        sub.undeclare()


async def recv(devices: Devices, args: argparse.Namespace) -> None:
    radio, got = devices.radio, []
    accounted = ("received", "lost", "out_of_range", "overflow")
    senders: set[int] = set()
    pinged = devices.session.declare_subscriber(
        devices.keys.radio("all", "*"),
        lambda s: senders.add(int(str(s.key_expr).rsplit("/", 1)[-1])),
    )
    async with asyncio.timeout(WAIT_S):
        while radio.stats["foreign"] == 0 or not senders:
            await asyncio.sleep(0.01)
        for sender in sorted(senders):
            answer(devices, sender, args.id, "pong")
        while True:
            while (msg := await radio.receive(timeout=0.0)) is not None:
                got.append([msg.sender, msg.body.get("n"), msg.body.get("to"), msg.broadcast])
            if sum(radio.stats[k] for k in accounted) >= args.expect and not radio.pending():
                break
            await asyncio.sleep(0.005)
    print(json.dumps({"role": "recv", "stats": dict(radio.stats), "got": got}), flush=True)
    pinged.undeclare()
    for sender in sorted(senders):
        answer(devices, sender, args.id, "done")
    await asyncio.sleep(0.2)  # let the put leave before the session closes


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="radio_peer")
    p.add_argument("role", choices=("send", "recv"))
    p.add_argument("--id", type=int, required=True)
    p.add_argument("--world", required=True)
    p.add_argument("--unicast", action="append", default=[], metavar="TO:N")
    p.add_argument("--broadcast", type=int, default=0)
    p.add_argument("--receivers", default="")
    p.add_argument("--expect", type=int, default=0)
    p.add_argument("--loss", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    net.add_arguments(p)
    args = p.parse_args(argv)
    opts = RobotOptions(
        robot_id=args.id,
        world=args.world,
        net=net.options_from_args(args),
        radio=RadioConfig(loss=args.loss, seed=args.seed),
        connect_timeout_s=WAIT_S,
    )
    role = send if args.role == "send" else recv

    async def program(devices: Devices) -> None:
        await role(devices, args)

    asyncio.run(run_robot(opts, program))
    return 0


if __name__ == "__main__":
    sys.exit(main())
