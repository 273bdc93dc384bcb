"""The viewer in a real browser: headless Chromium against a live realtime world with robots.

World, robots (their whole program: UI, Starter, SIR, Commander) and viewer all run on the
test's loop; selenium's blocking calls run in a thread.  Chromium is installed with
apt-get when missing (viewer.screenshot.ensure_chromium).  The screenshot is left in
tests/artifacts/viewer.png.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from clustering.main import program
from tests import helpers
from tests.robotics.conftest import RobotFactory
from viewer.live import LiveFeed
from viewer.screenshot import chrome, ensure_chromium, wait_js
from viewer.sources import LiveSource
from viewer.state import LiveState
from viewer.web import serving
from world import scenario
from world.model import NoiseModel

WAIT_S = 60.0
"""Upper bound of every wait in the page: generous for a loaded 2-core machine."""
CUBES = 12

BODIES = "return [...document.querySelectorAll('#robot-bodies .robot-body')]"
POSITIONS = BODIES + ".map(g => [g.dataset.id, +g.dataset.x, +g.dataset.y])"


async def in_thread(fn: Callable[..., Any], *args: Any) -> Any:
    return await asyncio.to_thread(fn, *args)


def moved(before: list[list[Any]]) -> Callable[[Any], Any]:
    start = {rid: (x, y) for rid, x, y in before}

    def check(driver: Any) -> Any:
        now = driver.execute_script(POSITIONS)
        return any(
            rid in start and abs(x - start[rid][0]) + abs(y - start[rid][1]) > 0.01
            for rid, x, y in now
        )

    return check


def until(driver: Any, predicate: Callable[[Any], Any], timeout: float = WAIT_S) -> Any:
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, timeout, poll_frequency=0.2).until(predicate)


@pytest.mark.slow
async def test_the_page_shows_the_swarm_and_its_keys_drive_the_robots(
    world_factory: Any, robot_factory: RobotFactory, artifacts: Path
) -> None:
    await in_thread(ensure_chromium)  # may apt-get install it on a fresh machine
    scen = scenario.generate(1.5, 1.5, CUBES, seed=4, noise=NoiseModel.off())
    world = await world_factory(scen, mode="realtime", speed=2.0)
    robots = [await robot_factory(world, rid) for rid in (1, 2)]
    programs = [
        asyncio.create_task(program("implicit", True)(d), name=f"robot {d.robot_id}")
        for d in robots
    ]
    session = helpers.client_session(world.port, world.session.zid())
    feed = LiveFeed(session, world.keys, LiveState())
    feed.declare()
    cameras = asyncio.create_task(feed.run_cameras(), name="cameras")
    driver = await in_thread(chrome)
    try:
        async with serving(LiveSource(feed), "127.0.0.1", 0) as url:
            await in_thread(driver.get, url)
            # robots and cubes are drawn
            await in_thread(
                wait_js,
                driver,
                f"return document.querySelectorAll('#cubes rect.cube').length == {CUBES} && "
                "document.querySelectorAll('#robot-bodies .robot-body').length == 2",
                WAIT_S,
            )
            assert await in_thread(
                driver.execute_script, "return document.getElementById('banner').hidden"
            )
            # ... and they move
            before = await in_thread(driver.execute_script, POSITIONS)
            await in_thread(until, driver, moved(before))
            # every robot's card: LCD text, a camera frame, and its behaviour
            await in_thread(
                wait_js,
                driver,
                "const c = [...document.querySelectorAll('.robot')]; return c.length == 2 && "
                "c.every(n => n.querySelector('.lcd').textContent.includes('beh:') && "
                "n.querySelector('canvas.camera').dataset.t && "
                "n.querySelector('.beh').textContent)",
                WAIT_S,
            )
            # KEY2 on robot 1's card switches its LCD page; robot 2's stays as it was
            lcd = ".robot[data-id='{}'] .lcd"
            click = "document.querySelector(\".robot[data-id='1'] button[data-key='2']\").click()"
            await in_thread(driver.execute_script, click)
            await in_thread(
                wait_js,
                driver,
                f'return document.querySelector("{lcd.format(1)}").textContent.includes("pose ")',
                WAIT_S,
            )
            assert "beh:" in await in_thread(
                driver.execute_script,
                f'return document.querySelector("{lcd.format(2)}").textContent',
            )
            # the chart has both series
            await in_thread(
                wait_js,
                driver,
                "return document.querySelector('#chart .series-fraction') && "
                "document.querySelector('#chart .series-clusters')",
                WAIT_S,
            )
            await in_thread(driver.save_screenshot, str(artifacts / "viewer.png"))
            assert (artifacts / "viewer.png").stat().st_size > 10_000
            # pause from the page: the world's clock stops
            await in_thread(driver.execute_script, "document.getElementById('pause').click()")
            await helpers.wait_until(lambda: world.server.status()["paused"], WAIT_S)
            await in_thread(driver.execute_script, "document.getElementById('resume').click()")
            await helpers.wait_until(lambda: not world.server.status()["paused"], WAIT_S)
            # a robot dies: its body is marked dead on the arena and on its card
            programs[1].cancel()
            await asyncio.gather(programs[1], return_exceptions=True)
            robots[1].link.close()  # its liveliness token goes, as when the process dies
            await in_thread(
                wait_js,
                driver,
                "return document.querySelector(\"#robot-bodies .robot-body[data-id='2']\")"
                ".dataset.status == 'inert' && "
                "document.querySelector(\".robot[data-id='2']\").classList.contains('dead')",
                WAIT_S,
            )
            # the world goes away: the page says so
            for task in programs:
                task.cancel()
            await asyncio.gather(*programs, return_exceptions=True)
            await world.stop()
            await in_thread(
                wait_js,
                driver,
                "const b = document.getElementById('banner'); "
                "return !b.hidden && b.textContent.includes('World unreachable')",
                WAIT_S,
            )
    finally:
        for task in [*programs, cameras]:
            task.cancel()
        await asyncio.gather(*programs, cameras, return_exceptions=True)
        await in_thread(driver.quit)
        feed.close()
        with contextlib.suppress(Exception):
            session.close()
