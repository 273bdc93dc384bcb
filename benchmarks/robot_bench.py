"""Robot runtime benchmark: memory, start-up latency and lockstep throughput of robot processes.

    python benchmarks/robot_bench.py                     # all figures, a few minutes
    python benchmarks/robot_bench.py --robots 8 --window 5 --first-psd-runs 3

Figures (each from real `swarm-world` and `swarm-robot` processes on loopback):
  1. VmRSS of one idle robot process (no --autostart), read from /proc once it has a body.
  2. Wall time from just before a robot process is spawned to its first PSD reading: a tiny
     robot program (this file, `--child-first-psd`) prints the wall clock when the reading
     arrives.
  3. With N robot processes running the wander test controller (`--autostart`) against a
     lockstep world started with --no-noise: simulated seconds per wall second, measured
     from the world's clock messages over a fixed wall window after every robot has
     registered (and a short warm-up), with lockstep rounds per second and stragglers.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import zenoh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from robotics.launcher import Launcher  # noqa: E402
from world import net  # noqa: E402
from world.protocol import Keys, dumps  # noqa: E402

REGISTER_TIMEOUT_S = 300.0


# the tiny robot program of figure 2 ----------------------------------------------------------
def child_first_psd(argv: list[str]) -> int:
    from robotics.runtime import Devices, RobotOptions, run_robot, until_world

    p = argparse.ArgumentParser(prog="robot_bench.py --child-first-psd")
    p.add_argument("--id", type=int, required=True)
    p.add_argument("--world", required=True)
    net.add_arguments(p)
    args = p.parse_args(argv)

    async def program(devices: Devices) -> None:
        await until_world(devices)
        reading = await devices.psds.read()
        print(json.dumps({"first_psd_wall": time.time(), "front": reading.front}), flush=True)

    opts = RobotOptions(robot_id=args.id, world=args.world, net=net.options_from_args(args))
    asyncio.run(run_robot(opts, program))
    return 0


# helpers ----------------------------------------------------------------------------------------
def vm_rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for pid {pid}")


def cpu_s(pid: int) -> float:
    """User + system CPU seconds a process has used (from /proc/<pid>/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Swarm:
    """One world process, its robots, and a Zenoh session of this benchmark to watch them."""

    def __init__(self, world_args: list[str]) -> None:
        self.launcher = Launcher(world_name=f"bench{os.getpid()}x{time.monotonic_ns() % 10**6}")
        self.launcher.echo = False
        self.keys = Keys(self.launcher.world_name)
        self.world_args = world_args
        self.session: zenoh.Session | None = None

    async def __aenter__(self) -> Swarm:
        await self.launcher.start_world(["--log-level", "WARNING", *self.world_args])
        opts = net.NetOptions(connect=(self.launcher.endpoint,))
        deadline = time.monotonic() + 30.0
        while True:
            try:
                self.session = await asyncio.to_thread(net.open_session, opts)
                if list(self.session.info.peers_zid()):
                    break
                self.session.close()
            except zenoh.ZError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("cannot reach the world process")
            await asyncio.sleep(0.1)
        await self.status()  # the world answers
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self.session is not None:
            self.session.close()
        await self.launcher.shutdown()

    async def status(self, timeout: float = 30.0) -> dict[str, Any]:
        assert self.session is not None
        deadline = time.monotonic() + timeout
        while True:
            replies = await net.query(self.session, self.keys.admin("status"), dumps({}), 5.0)
            if replies and replies[0].ok is not None:
                data: dict[str, Any] = json.loads(replies[0].ok.payload.to_bytes())
                return data
            if time.monotonic() > deadline:
                raise RuntimeError("the world does not answer admin/status")
            await asyncio.sleep(0.1)

    async def wait_alive(self, ids: set[int], timeout: float = REGISTER_TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout
        while True:
            robots = (await self.status())["robots"]
            alive = {r["id"] for r in robots if r["status"] == "alive"}
            if ids <= alive:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"robots {sorted(ids - alive)} never registered")
            await asyncio.sleep(0.2)


# figures ----------------------------------------------------------------------------------------
async def idle_rss(world_args: list[str]) -> tuple[float, float]:
    async with Swarm(world_args) as swarm:
        child = await swarm.launcher.start_robot(1, ["--log-level", "WARNING"])
        await swarm.wait_alive({1})
        await asyncio.sleep(1.0)  # let the idle robot settle after registering
        world = swarm.launcher.children["world"].process.pid
        return vm_rss_mib(child.process.pid), vm_rss_mib(world)


async def first_psd(world_args: list[str], runs: int) -> list[float]:
    latencies = []
    async with Swarm(world_args) as swarm:
        for rid in range(1, runs + 1):
            t0 = time.time()
            proc = await asyncio.create_subprocess_exec(
                sys.executable,
                str(Path(__file__).resolve()),
                "--child-first-psd",
                "--id",
                str(rid),
                "--world",
                swarm.keys.world,
                "--connect",
                swarm.launcher.endpoint,
                stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.DEVNULL,
                env={**os.environ, "PYTHONPATH": str(REPO)},
            )
            out, _ = await asyncio.wait_for(proc.communicate(), 60.0)
            line = next(ln for ln in out.decode().splitlines() if ln.startswith("{"))
            latencies.append(json.loads(line)["first_psd_wall"] - t0)
    return latencies


async def throughput(n: int, world_args: list[str], warmup: float, window: float) -> dict[str, Any]:
    side = 2.0 * max(1.0, math.sqrt(n / 16.0))
    args = [*world_args, "--arena", f"{side:.1f}x{side:.1f}"]
    async with Swarm(args) as swarm:
        t_spawn = time.monotonic()
        for rid in range(1, n + 1):
            await swarm.launcher.start_robot(
                rid, ["--autostart", "--strategy", "wander", "--log-level", "WARNING"]
            )
        await swarm.wait_alive(set(range(1, n + 1)))
        t_registered = time.monotonic() - t_spawn
        clocks: list[tuple[float, float, int]] = []
        metrics: list[dict[str, Any]] = []
        loop = asyncio.get_running_loop()

        def on_clock(sample: zenoh.Sample) -> None:
            msg = json.loads(sample.payload.to_bytes())
            clocks.append((time.monotonic(), float(msg["t"]), int(msg["seq"])))

        assert swarm.session is not None
        subs = [
            swarm.session.declare_subscriber(swarm.keys.clock, net.to_loop(loop, on_clock)),
            swarm.session.declare_subscriber(
                swarm.keys.metrics,
                net.to_loop(loop, lambda s: metrics.append(json.loads(s.payload.to_bytes()))),
            ),
        ]
        await asyncio.sleep(warmup)
        pids = {name: c.process.pid for name, c in swarm.launcher.children.items()}
        cpu0 = {name: cpu_s(pid) for name, pid in pids.items()}
        start, m_start = len(clocks), len(metrics)
        await asyncio.sleep(window)
        end = len(clocks)
        cpu1 = {name: cpu_s(pid) for name, pid in pids.items()}
        status = await swarm.status()
        for sub in subs:
            sub.undeclare()
        if end - start < 2:
            raise RuntimeError(f"{n} robots: fewer than two clock messages in the window")
        (w0, t0, q0), (w1, t1, q1) = clocks[start], clocks[end - 1]
        events = [m.get("straggler_events", 0) for m in metrics]
        before = events[m_start - 1] if m_start else 0
        rss = [vm_rss_mib(c.process.pid) for c in swarm.launcher.children.values()]
        span = w1 - w0
        world_cpu = (cpu1["world"] - cpu0["world"]) / span
        robots_cpu = sum(cpu1[k] - cpu0[k] for k in pids if k != "world") / span
        return {
            "robots": n,
            "arena": side,
            "registered_s": t_registered,
            "sim_per_wall": (t1 - t0) / (w1 - w0),
            "rounds_per_s": (q1 - q0) / (w1 - w0),
            "ms_per_round": 1000.0 * (w1 - w0) / max(1, q1 - q0),
            "straggler_events": (events[-1] - before) if events else 0,
            "alive": sum(r["status"] == "alive" for r in status["robots"]),
            "total_rss_mib": sum(rss),
            "world_cpu": world_cpu,
            "robots_cpu": robots_cpu,
        }


async def bench(args: argparse.Namespace) -> None:
    world_args = ["--no-noise", "--cubes", str(args.cubes), "--seed", str(args.seed)]
    import importlib.metadata as md

    print(
        f"robot runtime benchmark: {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"eclipse-zenoh {md.version('eclipse-zenoh')}, load average at start "
        f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )
    t_all = time.monotonic()
    robot_mib, world_mib = await idle_rss(world_args)
    print(
        f"idle robot process VmRSS:   {robot_mib:7.1f} MiB   (world process: {world_mib:.1f} MiB)"
    )
    lat = await first_psd(world_args, args.first_psd_runs)
    print(
        f"spawn to first PSD reading: median {statistics.median(lat):.2f} s, "
        f"min {min(lat):.2f} s, max {max(lat):.2f} s ({len(lat)} runs)"
    )
    print(
        f"lockstep throughput, wander controller, world --no-noise --cubes {args.cubes}, "
        f"{args.warmup:.0f} s warm-up, {args.window:.0f} s window:"
    )
    header = (
        f"{'robots':>6} {'arena m':>8} {'register s':>10} {'sim s/wall s':>12} "
        f"{'rounds/s':>9} {'ms/round':>9} {'stragglers':>10} {'RSS MiB':>8} "
        f"{'CPU world':>9} {'CPU robots':>10}"
    )
    print(header)
    for n in args.robots:
        r = await throughput(n, world_args, args.warmup, args.window)
        print(
            f"{r['robots']:>6} {r['arena']:>5.1f}^2 {r['registered_s']:>10.1f} "
            f"{r['sim_per_wall']:>12.2f} {r['rounds_per_s']:>9.0f} {r['ms_per_round']:>9.2f} "
            f"{r['straggler_events']:>10} {r['total_rss_mib']:>8.0f} "
            f"{r['world_cpu']:>9.0%} {r['robots_cpu']:>10.0%}"
        )
    print(f"total benchmark wall time: {time.monotonic() - t_all:.0f} s")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child-first-psd"]:
        return child_first_psd(argv[1:])
    p = argparse.ArgumentParser(prog="robot_bench.py", description=__doc__.split("\n")[0])
    p.add_argument(
        "--robots",
        type=lambda s: [int(v) for v in s.split(",")],
        default=[8, 32, 64],
        help="comma-separated swarm sizes for the throughput figure (default 8,32,64)",
    )
    p.add_argument("--window", type=float, default=10.0, help="measuring window, wall s")
    p.add_argument("--warmup", type=float, default=2.0, help="wall s after registration")
    p.add_argument("--first-psd-runs", type=int, default=5, help="start-up latency samples")
    p.add_argument("--cubes", type=int, default=30, help="cubes in the arena (default 30)")
    p.add_argument("--seed", type=int, default=1, help="world seed")
    args = p.parse_args(argv)
    asyncio.run(bench(args))
    return 0


if __name__ == "__main__":
    sys.exit(main())
