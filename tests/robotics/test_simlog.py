"""A robot's log lines carry its simulated time (`robotics.simlog`)."""

from __future__ import annotations

import asyncio
import io
import logging
from dataclasses import dataclass

from robotics import simlog


@dataclass
class FixedClock:
    t: float

    def now(self) -> float:
        return self.t


def capture() -> tuple[logging.Logger, io.StringIO]:
    out = io.StringIO()
    handler = logging.StreamHandler(out)
    handler.setFormatter(logging.Formatter("t=%(sim_t)s %(message)s"))
    handler.addFilter(simlog.SimTime())
    logger = logging.getLogger("test.simlog")
    logger.handlers = [handler]
    logger.propagate = False
    logger.setLevel(logging.INFO)
    return logger, out


async def test_each_robots_tasks_log_its_own_simulated_time() -> None:
    logger, out = capture()

    async def robot(t: float, name: str) -> None:
        simlog.CURRENT.set(FixedClock(t))  # what open_devices does for its robot

        async def behaviour() -> None:
            logger.info("%s behaviour", name)

        await asyncio.create_task(behaviour())  # a task the robot starts inherits its clock

    await asyncio.gather(robot(12.34, "one"), robot(3.0, "two"))
    logger.info("outside")
    assert out.getvalue().splitlines() == [
        "t=12.3 one behaviour",
        "t=3.0 two behaviour",
        "t=- outside",
    ]
