"""A robot process for the meeting test: it explores until it meets a robot, then communicates.

    python -m tests.clustering.meeting_robot --id 2 --world W --connect EP \\
        --frame=0.3,-0.5,70 --density=0.3 --founded=40 [--rule=denser|older]

It runs the real runtime (`run_robot`) and the real Explorer (with the closing watch)
and Communicator of strategy `local`, starting with a cluster point already known: the
origin of a frame in which it stands at `--frame`.  It prints one JSON line with the two
results and exits.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys

import numpy as np

from clustering.behavior import Status
from clustering.closing import ClosingWatch
from clustering.cluster import ClusterPoint
from clustering.communicator import Communicator
from clustering.explorer import Explorer
from clustering.hello import HelloInbox, Rule
from clustering.main import pose
from clustering.sir import SIR
from clustering.vision import default_tables
from robotics.runtime import Devices, RobotOptions, run_robot, until_world
from world import net


async def meet(devices: Devices, args: argparse.Namespace) -> None:
    await until_world(devices)
    await devices.timer.started.wait()
    x, y, th = args.frame
    await devices.drive.set_position(x, y, math.degrees(th))
    status = Status(devices.robot_id, "local")
    sir = SIR(devices, default_tables())
    cluster = ClusterPoint(True, args.density, args.founded)
    inbox = HelloInbox(devices.radio)
    rng = np.random.default_rng(args.id)
    explorer = Explorer(devices, sir, cluster, status, rng, ClosingWatch())
    communicator = Communicator(devices, sir, cluster, status, inbox, Rule(args.rule))
    async with asyncio.TaskGroup() as tg:
        tasks = [tg.create_task(sir.run()), tg.create_task(inbox.run())]
        met = await explorer.run()
        talked = await communicator.run()
        for task in tasks:
            task.cancel()
    print(
        json.dumps(
            {"id": args.id, "explore": met.value, "communicate": talked.value, "note": status.note}
        ),
        flush=True,
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="meeting_robot")
    p.add_argument("--id", type=int, required=True)
    p.add_argument("--world", required=True)
    p.add_argument("--frame", type=pose, required=True, metavar="X,Y,THETA_DEG")
    p.add_argument("--density", type=float, required=True)
    p.add_argument("--founded", type=float, required=True)
    p.add_argument("--rule", choices=[r.value for r in Rule], default=Rule.DENSER.value)
    net.add_arguments(p)
    args = p.parse_args(argv)
    opts = RobotOptions(
        robot_id=args.id,
        world=args.world,
        net=net.options_from_args(args),
        connect_timeout_s=60.0,
    )
    asyncio.run(run_robot(opts, lambda devices: meet(devices, args)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
