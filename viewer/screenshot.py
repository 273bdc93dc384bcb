"""Screenshots of the viewer in headless Chromium, and `python -m viewer.screenshot`.

`python -m viewer.screenshot` regenerates docs/viewer.png: it starts a realtime world and
four clustering robots (robotics.launcher), a `swarm-view` on a free port, waits until
the robots have been working for a while, and takes the picture.  The browser tests use
`ensure_chromium` and `chrome` from here too.  Debian's chromium and chromium-driver are
installed with apt-get when missing (as root, without questions); selenium (the `test`
extra) drives them, always with the system's driver, so nothing is downloaded.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

APT_PACKAGES = ("chromium", "chromium-driver")
WINDOW = (1480, 1180)
REPO = Path(__file__).resolve().parents[1]


def ensure_chromium() -> tuple[str, str]:
    """Paths of chromium and chromedriver, installing Debian's packages if they are missing."""
    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if browser and driver:
        return browser, driver
    if os.geteuid() != 0:
        raise RuntimeError(
            "chromium and chromedriver are missing; install them with "
            "`apt-get install chromium chromium-driver` (needs root)"
        )
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run(["apt-get", "update", "-q"], check=True, env=env, stdin=subprocess.DEVNULL)
    subprocess.run(
        ["apt-get", "install", "-y", "-q", "--no-install-recommends", *APT_PACKAGES],
        check=True,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if not (browser and driver):
        raise RuntimeError("apt-get installed chromium, but chromium or chromedriver is not found")
    return browser, driver


def chrome(window: tuple[int, int] = WINDOW) -> Any:
    """A headless Chromium driven by selenium (blocking API: call it from a thread)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    browser, driver = ensure_chromium()
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-extensions",
        f"--window-size={window[0]},{window[1]}",
    ):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(executable_path=driver), options=options)


def wait_js(driver: Any, script: str, timeout: float, every: float = 0.1) -> Any:
    """Run `script` until it returns something truthy; that value (TimeoutError otherwise)."""
    deadline = time.monotonic() + timeout
    while True:
        value = driver.execute_script(script)
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"page never satisfied: {script}")
        time.sleep(every)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m viewer.screenshot",
        description="Regenerate the README's screenshot of swarm-view (docs/viewer.png).",
    )
    p.add_argument("--out", default=str(REPO / "docs" / "viewer.png"), help="PNG to write")
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--cubes", type=int, default=20)
    p.add_argument("--seed", type=int, default=3)
    p.add_argument("--speed", type=float, default=3.0, help="realtime speed of the world")
    p.add_argument("--sim", type=float, default=90.0, help="simulated seconds before the picture")
    return p


async def _take(args: argparse.Namespace) -> int:
    from robotics.launcher import Launcher, free_port

    launcher = Launcher(world_name="screenshot", echo=False)
    view_port = free_port()
    try:
        await launcher.start_world(
            [
                "--arena=1.6x1.6",
                f"--cubes={args.cubes}",
                f"--seed={args.seed}",
                "--clock=realtime",
                f"--speed={args.speed}",
                "--no-noise",
                "--log-level=WARNING",
            ]
        )
        for rid in range(1, args.robots + 1):
            await launcher.start_robot(
                rid, ["--strategy=implicit", "--autostart", f"--seed={args.seed}"]
            )
        await launcher.spawn(
            "viewer",
            "viewer.cli",
            ["--world=screenshot", *launcher.net_flags("operator"), f"--port={view_port}"],
        )
        url = f"http://127.0.0.1:{view_port}/"
        await asyncio.to_thread(_capture, url, args.out, args.sim)
        print(f"wrote {args.out}")
        return 0
    finally:
        await launcher.shutdown()


def _capture(url: str, out: str, sim: float) -> None:
    driver = chrome()
    try:
        deadline = time.monotonic() + 60
        while True:  # the viewer process may still be starting
            try:
                driver.get(url)
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        wait_js(
            driver,
            f"const s = window.viewer.state; return s && s.t >= {sim} && "
            "document.querySelectorAll('canvas.camera[data-t]').length > 0",
            timeout=sim * 2 + 120,
        )
        time.sleep(1.5)  # the chart refreshes once a second
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(out)
    finally:
        driver.quit()


def main(argv: list[str] | None = None) -> int:
    return asyncio.run(_take(build_parser().parse_args(argv)))


if __name__ == "__main__":
    sys.exit(main())
