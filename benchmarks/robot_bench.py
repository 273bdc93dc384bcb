"""Robot runtime benchmark: memory, start-up latency and lockstep throughput of robot processes.

    python benchmarks/robot_bench.py                       # all figures, several minutes
    python benchmarks/robot_bench.py --throughput-only --cases implicit6 --span 20

Figures (each from real `swarm-world` and `swarm-robot` processes on loopback):
  1. VmRSS of one idle robot process (no --autostart), read from /proc once it has a body.
  2. Wall time from just before a robot process is spawned to its first PSD reading: a tiny
     robot program (this file, `--child-first-psd`) prints the wall clock when the reading
     arrives.
  3. Lockstep throughput of the cases: 6 robots of strategy `implicit` in the 2x2 m,
     30-cube arena of `swarm-demo`, and 8, 32 and 64 robots of the `wander` test
     controller (the arena grows with the swarm beyond 16 robots).  Measured over a span
     of simulated time after a warm-up: simulated seconds per wall second, lockstep rounds
     per simulated second, and CPU milliseconds per simulated second of the world and of
     the median robot, read from /proc.  The CPU figures are the ones to compare between
     runs and machines; wall speed depends on the load, which is printed beside them.
  4. With `--security both`: every case with security on (TLS, logins, the router's access
     policy; the default) and off, and the round trip of a robot's PSD query through the
     router with and without, interleaved; printed as on/off ratios.

    python benchmarks/robot_bench.py --throughput-only --cases implicit6 --security both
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from robotics.ctl import admin_patiently  # noqa: E402
from robotics.launcher import Launcher  # noqa: E402
from world import net  # noqa: E402
from world.protocol import Keys, dumps  # noqa: E402
from world.security import robot_user  # noqa: E402

REGISTER_TIMEOUT_S = 300.0
RTT_ROBOT = 9
RTT_WARMUP = 50
MEASURE_TIMEOUT_S = 1800.0
"""Wall seconds a throughput case may take to reach each of its two clock marks."""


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

    def __init__(self, world_args: list[str], secure: bool = True) -> None:
        self.launcher = Launcher(
            world_name=f"bench{os.getpid()}x{time.monotonic_ns() % 10**6}", secure=secure
        )
        self.launcher.echo = False
        self.keys = Keys(self.launcher.world_name)
        self.world_args = world_args
        self.session: zenoh.Session | None = None

    async def __aenter__(self) -> Swarm:
        await self.launcher.start_world(["--log-level", "WARNING", *self.world_args])
        opts = self.launcher.net_options("operator")
        deadline = time.monotonic() + 30.0
        while True:
            try:
                self.session = await asyncio.to_thread(net.open_session, opts)
                info = self.session.info
                if list(info.peers_zid()) or list(info.routers_zid()):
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

    async def admin(self, op: str) -> dict[str, Any]:
        assert self.session is not None
        return await admin_patiently(self.session, self.keys, op, {}, 60.0)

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
                *swarm.launcher.net_flags(robot_user(rid)),
                stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.DEVNULL,
                env={**os.environ, "PYTHONPATH": str(REPO)},
            )
            out, _ = await asyncio.wait_for(proc.communicate(), 60.0)
            line = next(ln for ln in out.decode().splitlines() if ln.startswith("{"))
            latencies.append(json.loads(line)["first_psd_wall"] - t0)
    return latencies


@dataclass(frozen=True)
class Case:
    """One throughput scenario: a swarm of `robots` running `strategy`."""

    strategy: str
    robots: int
    cubes: int = 30

    @property
    def arena(self) -> float:
        """2 m for up to 16 robots, then the same robot density (a 2 m arena per 16)."""
        return 2.0 * max(1.0, math.sqrt(self.robots / 16.0))

    @property
    def name(self) -> str:
        return f"{self.strategy}{self.robots}"


CASES = {
    c.name: c
    for c in (Case("implicit", 6), Case("wander", 8), Case("wander", 32), Case("wander", 64))
}


async def query_rtt(world_args: list[str], n: int) -> dict[str, list[float]]:
    """Round trips of a robot's PSD query through the router to the world, with security
    on (TLS, login, access control) and off, interleaved so that machine noise hits both."""
    async with (
        Swarm([*world_args, "--paused"]) as on,
        Swarm([*world_args, "--paused"], secure=False) as off,
    ):
        sessions: dict[str, tuple[zenoh.Session, str]] = {}
        tokens = []
        for name, swarm in (("on", on), ("off", off)):
            opts = swarm.launcher.net_options(robot_user(RTT_ROBOT))
            session = await asyncio.to_thread(net.open_session, opts)
            tokens.append(session.liveliness().declare_token(swarm.keys.alive(RTT_ROBOT)))
            deadline = time.monotonic() + REGISTER_TIMEOUT_S
            while True:
                reply = await net.query(session, swarm.keys.register(RTT_ROBOT), b"{}", 5.0)
                if reply and reply[0].ok is not None:
                    break
                if time.monotonic() > deadline:
                    raise RuntimeError(f"security {name}: robot {RTT_ROBOT} cannot register")
                await asyncio.sleep(0.1)
            sessions[name] = (session, swarm.keys.sensor(RTT_ROBOT, "psd"))
        times: dict[str, list[float]] = {"on": [], "off": []}
        for i in range(n + RTT_WARMUP):
            for name, (session, key) in sessions.items():
                t0 = time.perf_counter()
                replies = await asyncio.to_thread(
                    lambda s=session, k=key: list(s.get(k, payload=b"{}", timeout=5.0))
                )
                if len(replies) != 1 or replies[0].ok is None:
                    raise RuntimeError(f"security {name}: the PSD query failed")
                if i >= RTT_WARMUP:
                    times[name].append(1000.0 * (time.perf_counter() - t0))
        for token in tokens:
            token.undeclare()
        for session, _ in sessions.values():
            session.close()
        return times


async def throughput(
    case: Case, seed: int, warmup: float, span: float, extra_world: list[str], secure: bool = True
) -> dict[str, Any]:
    """Run `case` in lockstep and measure it over `span` simulated seconds after `warmup`.

    The world starts paused, every robot registers, then it runs: CPU seconds (from /proc)
    and wall time are read when the clock passes `warmup` and again at `warmup + span`."""
    world_args = [
        "--arena", f"{case.arena:.1f}x{case.arena:.1f}", "--cubes", str(case.cubes),
        "--seed", str(seed), "--clock", "lockstep", "--straggler-timeout", "15", "--paused",
        *extra_world,
    ]  # fmt: skip
    async with Swarm(world_args, secure=secure) as swarm:
        t_spawn = time.monotonic()
        robot_flags = ["--strategy", case.strategy, "--autostart", "--seed", str(seed)]
        for rid in range(1, case.robots + 1):
            await swarm.launcher.start_robot(rid, [*robot_flags, "--log-level", "WARNING"])
        await swarm.wait_alive(set(range(1, case.robots + 1)))
        t_registered = time.monotonic() - t_spawn
        clocks: list[tuple[float, float, int]] = []
        passed = {"warmup": asyncio.Event(), "end": asyncio.Event()}
        loop = asyncio.get_running_loop()

        def on_clock(sample: zenoh.Sample) -> None:
            msg = json.loads(sample.payload.to_bytes())
            clocks.append((time.monotonic(), float(msg["t"]), int(msg["seq"])))
            for name, at in (("warmup", warmup), ("end", warmup + span)):
                if msg["t"] >= at:
                    passed[name].set()

        assert swarm.session is not None
        sub = swarm.session.declare_subscriber(swarm.keys.clock, net.to_loop(loop, on_clock))
        await swarm.admin("resume")
        pids = {name: c.process.pid for name, c in swarm.launcher.children.items()}
        samples = []
        for name in ("warmup", "end"):
            async with asyncio.timeout(MEASURE_TIMEOUT_S):
                await passed[name].wait()
            wall, t, seq = clocks[-1]
            samples.append((wall, t, seq, {k: cpu_s(pid) for k, pid in pids.items()}))
        sub.undeclare()
        status = await swarm.status()
        (w0, t0, q0, c0), (w1, t1, q1, c1) = samples
        sim = t1 - t0
        robots = [1000.0 * (c1[k] - c0[k]) / sim for k in pids if k.startswith("robot ")]
        return {
            "case": case,
            "secure": secure,
            "registered_s": t_registered,
            "sim_per_wall": sim / (w1 - w0),
            "rounds_per_sim_s": (q1 - q0) / sim,
            "world_ms": 1000.0 * (c1["world"] - c0["world"]) / sim,
            "router_ms": 1000.0 * (c1["router"] - c0["router"]) / sim,
            "robot_ms": statistics.median(robots),
            "robots_ms": sum(robots),
            "alive": sum(r["status"] == "alive" for r in status["robots"]),
            "stragglers": status.get("stragglers", []),
            "load": os.getloadavg()[0],
        }


def print_throughput_header() -> None:
    print(
        f"{'case':>10} {'security':>8} {'arena m':>7} {'register s':>10} {'sim s/wall s':>12} "
        f"{'rounds/sim s':>12} {'world ms/sim s':>14} {'median robot':>12} {'router':>6} "
        f"{'all robots':>10} {'alive':>5} {'load 1min':>9}"
    )


def print_throughput(r: dict[str, Any]) -> None:
    case = r["case"]
    print(
        f"{case.name:>10} {'on' if r['secure'] else 'off':>8} {case.arena:>5.1f}^2 {r['registered_s']:>10.1f} "
        f"{r['sim_per_wall']:>12.2f} {r['rounds_per_sim_s']:>12.1f} {r['world_ms']:>14.1f} "
        f"{r['robot_ms']:>12.1f} {r['router_ms']:>6.0f} {r['robots_ms']:>10.0f} {r['alive']:>5} "
        f"{r['load']:>9.1f}",
        flush=True,
    )


async def bench(args: argparse.Namespace) -> None:
    import importlib.metadata as md

    print(
        f"robot runtime benchmark: {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"eclipse-zenoh {md.version('eclipse-zenoh')}, pymunk {md.version('pymunk')}, "
        f"load average at start {' '.join(f'{x:.1f}' for x in os.getloadavg())}"
    )
    t_all = time.monotonic()
    world_args = ["--cubes", "30", "--seed", str(args.seed)]
    if not args.throughput_only:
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
        f"lockstep throughput, world seed {args.seed}, noise on, {args.warmup:.0f} simulated s "
        f"of warm-up, then {args.span:.0f} simulated s measured; CPU is user + system time "
        "from /proc, per simulated second (it barely depends on the machine's load, wall "
        "speed does):"
    )
    modes = {"on": [True], "off": [False], "both": [True, False]}[args.security]
    if args.security == "both":
        rtt = await query_rtt(world_args, args.rtt_queries)
        on, off = (statistics.median(rtt[k]) for k in ("on", "off"))
        print(
            f"PSD query round trip through the router, median of {args.rtt_queries}: security "
            f"on {on:.3f} ms, off {off:.3f} ms, on/off {on / off:.2f}"
        )
    print_throughput_header()
    for name in args.cases:
        rows = [
            await throughput(CASES[name], args.seed, args.warmup, args.span, [], secure)
            for secure in modes
        ]
        for r in rows:
            print_throughput(r)
        if len(rows) == 2:
            print(
                f"{name}: security on/off: speed {rows[0]['sim_per_wall'] / rows[1]['sim_per_wall']:.2f}, "
                f"world CPU {rows[0]['world_ms'] / rows[1]['world_ms']:.2f}, router CPU "
                f"{rows[0]['router_ms'] / rows[1]['router_ms']:.2f}, median robot CPU "
                f"{rows[0]['robot_ms'] / rows[1]['robot_ms']:.2f}"
            )
    print(f"total benchmark wall time: {time.monotonic() - t_all:.0f} s")


def case_list(text: str) -> list[str]:
    names = [v.strip() for v in text.split(",") if v.strip()]
    unknown = [n for n in names if n not in CASES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"cases are {', '.join(CASES)}, not {text!r}")
    return names


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child-first-psd"]:
        return child_first_psd(argv[1:])
    p = argparse.ArgumentParser(prog="robot_bench.py", description=__doc__.split("\n")[0])
    p.add_argument(
        "--cases",
        type=case_list,
        default=list(CASES),
        help=f"comma-separated throughput cases (default {','.join(CASES)})",
    )
    p.add_argument("--warmup", type=float, default=10.0, help="simulated s before measuring")
    p.add_argument("--span", type=float, default=30.0, help="simulated s measured")
    p.add_argument("--first-psd-runs", type=int, default=5, help="start-up latency samples")
    p.add_argument("--seed", type=int, default=2, help="world and robot seed (default 2)")
    p.add_argument(
        "--security",
        choices=("on", "off", "both"),
        default="on",
        help="TLS, logins and access control (default on); both: each case twice, and "
        "the query round trip with and without, in one run",
    )
    p.add_argument(
        "--rtt-queries", type=int, default=500, help="round trips timed with --security both"
    )
    p.add_argument(
        "--throughput-only", action="store_true", help="skip the memory and start-up figures"
    )
    args = p.parse_args(argv)
    asyncio.run(bench(args))
    return 0


if __name__ == "__main__":
    sys.exit(main())
