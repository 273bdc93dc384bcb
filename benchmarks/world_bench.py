"""World server benchmark: query round trips over Zenoh, and world CPU per simulated second.

Run it from the repository with the project's venv::

    python benchmarks/world_bench.py            # full run, under a minute
    python benchmarks/world_bench.py --quick    # smoke run, a few seconds

Everything is seeded (cube layout, spawn poses, drive commands, sensor noise), so two runs
differ only by the timing noise of the machine.

1. Query round trips.  A real `swarm-world` process (``python -m world.cli --clock realtime
   --no-noise`` with a few cubes, 2x2 m arena) serves one robot that this script registers
   (liveliness token, then the register query), and this script times N sequential camera
   queries and N PSD queries against it.  Beside them, ``raw`` is the bare Zenoh floor: a
   trivial queryable in another process that answers b"x" from its Zenoh callback.  All three
   use the same client set-up (`world.net.open_session` with an explicit tcp endpoint on
   127.0.0.1) and the same call, a synchronous ``session.get(...)`` iterated until the final
   reply (target ALL, as `world.net.query`); the three kinds are interleaved, one of each per
   round, so machine noise hits them alike.  A round trip runs from the get to the final
   reply; decoding the reply is not timed.

   How to read it: ``raw`` is what any Zenoh request costs on this machine (two processes,
   loopback TCP).  The ratios camera/raw and psd/raw (the headline) say how much the world
   adds on top: its event-loop hop, payload parsing, authorisation, rate limiting, the sensor
   itself, and for the camera a 14 kB frame.  psd/raw is mostly the world's dispatch cost,
   as a PSD reading is a few pymunk ray casts; camera minus raw is roughly the frame render
   time of section 2.  A query also waits whenever it arrives during a physics step; that
   wait is part of the figures, as it is for a robot.  Robots go through `world.net.query`,
   which adds an asyncio hop on the robot's side too; that is not in these figures.

2. World CPU per simulated second.  An in-process `world.sim.Simulation` (no Zenoh, sensor
   noise on as in a default world) with 10, 50 and 100 robots times 30, 100 and 300 cubes.
   The arena grows with the cubes so that the cube density stays that of the thesis arena
   (2x2 m for 30, 3.5x3.5 m for 100, 6x6 m for 300); the robots crowd accordingly.  Every
   robot drives with `set_speed`: a third straight ahead, a third on curves, a third turning
   on the spot, with new seeded commands every simulated second, so robots hit cubes, walls
   and each other (the ``contact`` and ``cubes moved`` columns show it).  After a warm-up,
   `time.process_time()` is summed over the physics steps only.  Then one robot's camera
   frame and PSD reading are timed in that scene (median CPU ms per call).

   How to read it: ``CPU s/sim s`` below 1 means one core steps that world faster than
   real time; ``x realtime`` (its inverse) is the highest realtime ``--speed`` the physics
   alone could sustain, or the lockstep pace with robots that answer instantly.  The world
   also serves every sensor query on the same thread, so add (queries per simulated second)
   x (camera or PSD ms) to get its real load: 10 robots asking for 10 frames per second each
   cost 100 frames per simulated second.  Zenoh and the truth/links publishing are not
   included.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import math
import os
import platform
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import IO

import numpy as np
import pymunk
import zenoh

from world import net, scenario
from world.protocol import Keys, dumps
from world.sim import Simulation

SEED = 1
WORLD_NAME = "bench"
ROUND_S = 0.0125
ROBOT_ID = 1
WORLD_CUBES = 8
RAW_KEY = "bench/raw"
QUERY_TIMEOUT_S = 5.0
START_TIMEOUT_S = 30.0
WARMUP_QUERIES = 20
CLIENT_EXTRA = {"open/return_conditions/connect_scouted": False}
"""Zenoh's open otherwise may wait out its scouting delay (as in tests/helpers.py)."""

ROBOT_COUNTS = (10, 50, 100)
CUBE_COUNTS = (30, 100, 300)
ARENA_SIDE_M = {30: 2.0, 100: 3.5, 300: 6.0}
CHUNK_S = 0.1
"""Physics is timed in chunks of this much simulated time; contacts are sampled in between."""
COMMAND_PERIOD_S = 1.0
CAMERA_CALLS = 40
PSD_CALLS = 200
MOVED_M = 0.01

RAW_QUERYABLE = """
import os, sys, time
from world import net

parent = os.getppid()
session = net.open_session(net.NetOptions(listen=(sys.argv[1],), connect=()))

def reply(query):
    query.reply(query.key_expr, b"x")
    query.drop()

queryable = session.declare_queryable(sys.argv[2], reply)
while os.getppid() == parent:  # exit with the benchmark, even after a kill -9
    time.sleep(0.5)
session.close()  # zenoh-python 1.10 hangs at interpreter exit with a session left open
"""


# processes ---------------------------------------------------------------------------------
@dataclass
class Child:
    """A child process with its combined output captured in a temporary file."""

    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes]

    def output_tail(self, limit: int = 2000) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read().decode("utf-8", "replace")[-limit:]

    def check_running(self) -> None:
        if self.proc.poll() is not None:
            raise RuntimeError(
                f"{self.name} exited with code {self.proc.returncode}:\n{self.output_tail()}"
            )


def stop_process(proc: subprocess.Popen[bytes], grace_s: float = 5.0) -> None:
    """Terminate, then kill if it does not go within `grace_s`."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@contextlib.contextmanager
def child_process(name: str, argv: list[str], env: dict[str, str] | None = None) -> Iterator[Child]:
    """Run `argv` for the duration of the block; it is stopped on every way out."""
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen(
            argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env
        )
        try:
            yield Child(name, proc, log)
        finally:
            stop_process(proc)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_port(child: Child, port: int, timeout: float = START_TIMEOUT_S) -> None:
    """Block until the child accepts TCP connections on `port`."""
    deadline = time.monotonic() + timeout
    while True:
        child.check_running()
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        if time.monotonic() > deadline:
            raise TimeoutError(f"{child.name} does not listen on port {port}")
        time.sleep(0.02)


def world_argv(port: int) -> list[str]:
    return [
        sys.executable,
        "-m",
        "world.cli",
        "--no-noise",
        "--listen",
        f"tcp/127.0.0.1:{port}",
        "--clock",
        "realtime",
        "--world",
        WORLD_NAME,
        "--cubes",
        str(WORLD_CUBES),
        "--seed",
        str(SEED),
        "--log-level",
        "WARNING",
    ]


def raw_argv(port: int) -> list[str]:
    return [sys.executable, "-c", RAW_QUERYABLE, f"tcp/127.0.0.1:{port}", RAW_KEY]


# zenoh client ------------------------------------------------------------------------------
def client_session(child: Child, port: int) -> zenoh.Session:
    """A peer session connected to the child on `port`, returned once the link is up."""
    wait_for_port(child, port)
    session = net.open_session(
        net.NetOptions(connect=(f"tcp/127.0.0.1:{port}",), extra=CLIENT_EXTRA)
    )
    deadline = time.monotonic() + START_TIMEOUT_S
    while not list(session.info.peers_zid()):
        if time.monotonic() > deadline:
            session.close()
            raise TimeoutError(f"no Zenoh link to {child.name} on port {port}")
        child.check_running()
        time.sleep(0.001)
    return session


def get(session: zenoh.Session, key: str, payload: bytes) -> list[zenoh.Reply]:
    """One synchronous query: every reply until the final one (or the timeout)."""
    return list(
        session.get(key, payload=payload, timeout=QUERY_TIMEOUT_S, target=zenoh.QueryTarget.ALL)
    )


def error_message(reply: zenoh.Reply) -> str:
    if reply.err is None:
        return ""
    try:
        body = json.loads(reply.err.payload.to_bytes())
    except ValueError:
        return "unreadable error reply"
    return str(body.get("message", body)) if isinstance(body, dict) else str(body)


def ask_until_ok(
    session: zenoh.Session, key: str, payload: bytes, retry_on: str = ""
) -> zenoh.Sample:
    """Query until one good reply; no reply (not declared yet) or an error containing
    `retry_on` is retried until START_TIMEOUT_S."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while True:
        replies = get(session, key, payload)
        if replies and replies[0].ok is not None:
            return replies[0].ok
        if replies and not (retry_on and retry_on in error_message(replies[0])):
            raise RuntimeError(f"{key}: {error_message(replies[0])}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{key}: no good reply within {START_TIMEOUT_S} s")
        time.sleep(0.02)


def register_robot(session: zenoh.Session, keys: Keys) -> None:
    """Register robot ROBOT_ID, whose liveliness token the caller has declared.  The world
    refuses a robot whose token it has not seen yet: retried."""
    ask_until_ok(session, keys.register(ROBOT_ID), dumps({}), retry_on="no liveliness token")


# query round trips -------------------------------------------------------------------------
@dataclass
class TimedQuery:
    """One kind of query being timed, with a check that its reply is the expected one."""

    name: str
    session: zenoh.Session
    key: str
    payload: bytes
    check: Callable[[zenoh.Sample], bool]
    samples_ms: list[float]


def timed_query(target: TimedQuery) -> None:
    start = time.perf_counter_ns()
    replies = get(target.session, target.key, target.payload)
    elapsed_ms = (time.perf_counter_ns() - start) / 1e6
    if len(replies) != 1 or replies[0].ok is None or not target.check(replies[0].ok):
        detail = error_message(replies[0]) if replies else "no reply"
        raise RuntimeError(f"{target.name} query {target.key} failed: {detail}")
    target.samples_ms.append(elapsed_ms)


def camera_ok(sample: zenoh.Sample) -> bool:
    if sample.attachment is None:
        return False
    shape = json.loads(sample.attachment.to_bytes())["shape"]
    return len(sample.payload.to_bytes()) == math.prod(shape)


def psd_ok(sample: zenoh.Sample) -> bool:
    return bool("front" in json.loads(sample.payload.to_bytes()))


def raw_ok(sample: zenoh.Sample) -> bool:
    return sample.payload.to_bytes() == b"x"


def run_rounds(targets: list[TimedQuery], rounds: int) -> None:
    """`rounds` rounds of one query per target, in order; each query waits for the last.
    A round starts ROUND_S after the last one at the earliest: the world grants a robot
    100 camera queries per second (docs/protocol.md, "Rate limits"); the pause is not timed."""
    for _ in range(rounds):
        started = time.perf_counter()
        for target in targets:
            timed_query(target)
        time.sleep(max(0.0, ROUND_S - (time.perf_counter() - started)))


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def print_query_table(targets: list[TimedQuery], n: int) -> None:
    raw = next(t for t in targets if t.name == "raw")
    raw50, raw99 = percentile(raw.samples_ms, 50), percentile(raw.samples_ms, 99)
    print(f"\n1. Query round trips: {n} sequential queries of each kind, interleaved")
    print(f"   {'query':<8}{'p50 ms':>10}{'p99 ms':>10}{'p50/raw':>10}{'p99/raw':>10}")
    for t in targets:
        p50, p99 = percentile(t.samples_ms, 50), percentile(t.samples_ms, 99)
        print(f"   {t.name:<8}{p50:>10.3f}{p99:>10.3f}{p50 / raw50:>9.1f}x{p99 / raw99:>9.1f}x")
    ratios = ", ".join(
        f"{t.name}/raw = {percentile(t.samples_ms, 50) / raw50:.1f}x"
        for t in targets
        if t is not raw
    )
    print(f"   headline (p50): {ratios}")


def query_benchmark(n: int) -> None:
    """Section 1: world process, raw queryable process, N timed rounds."""
    keys = Keys(WORLD_NAME)
    world_port, raw_port = free_port(), free_port()
    world_env = {**os.environ, "SWARM_PARENT_PID": str(os.getpid())}
    print(f"   world: {' '.join(world_argv(world_port)[1:])}")
    print(f"   raw:   python -c <queryable replying b'x' on {RAW_KEY!r}>")
    with contextlib.ExitStack() as stack:
        world = stack.enter_context(child_process("world", world_argv(world_port), world_env))
        raw = stack.enter_context(child_process("raw queryable", raw_argv(raw_port)))
        world_session = stack.enter_context(client_session(world, world_port))
        raw_session = stack.enter_context(client_session(raw, raw_port))
        stack.enter_context(world_session.liveliness().declare_token(keys.alive(ROBOT_ID)))
        register_robot(world_session, keys)
        empty = dumps({})
        ask_until_ok(raw_session, RAW_KEY, empty)
        targets = [
            TimedQuery(
                "camera", world_session, keys.sensor(ROBOT_ID, "camera"), empty, camera_ok, []
            ),
            TimedQuery("psd", world_session, keys.sensor(ROBOT_ID, "psd"), empty, psd_ok, []),
            TimedQuery("raw", raw_session, RAW_KEY, empty, raw_ok, []),
        ]
        run_rounds(targets, WARMUP_QUERIES)
        for t in targets:
            t.samples_ms.clear()
        run_rounds(targets, n)
        world.check_running()
        world_log = world.output_tail().strip().splitlines()
    print_query_table(targets, n)
    for line in world_log[-3:]:
        print(f"   world log: {line}")


# world CPU per simulated second --------------------------------------------------------------
@dataclass(frozen=True)
class SimCase:
    robots: int
    cubes: int

    @property
    def side(self) -> float:
        return ARENA_SIDE_M[self.cubes]


@dataclass(frozen=True)
class SimResult:
    case: SimCase
    cpu_per_sim_s: float
    contact_share: float
    cubes_moved: int
    camera_ms: float
    psd_ms: float


def build_simulation(case: SimCase) -> Simulation:
    """Seeded cubes, then `case.robots` robots at seeded free poses (sensor noise on)."""
    scen = scenario.generate(case.side, case.side, case.cubes, SEED)
    sim = Simulation(scen)
    for rid in range(1, case.robots + 1):
        sim.spawn(rid)
    return sim


def drive_command(rid: int, rng: np.random.Generator) -> tuple[float, float]:
    """A (v, w): straight ahead, a curve or a turn on the spot, by robot id."""
    sign = 1.0 if rng.random() < 0.5 else -1.0
    kind = rid % 3
    if kind == 0:
        return float(rng.uniform(0.15, 0.4)), 0.0
    if kind == 1:
        return float(rng.uniform(0.1, 0.3)), sign * float(rng.uniform(0.3, 1.2))
    return float(rng.uniform(0.0, 0.05)), sign * float(rng.uniform(1.5, 3.0))


def command_all(sim: Simulation, rng: np.random.Generator) -> None:
    for rid, rec in sim.robots.items():
        rec.controller.set_speed(*drive_command(rid, rng))


def robots_in_contact(sim: Simulation) -> int:
    """Robots whose body touches a cube, a wall or another robot after the last step."""
    touching = 0
    for robot in sim.arena.robots.values():
        arbiters: list[pymunk.Arbiter] = []
        robot.body.each_arbiter(arbiters.append)
        touching += bool(arbiters)
    return touching


def median_cpu_ms(fn: Callable[[], object], calls: int) -> float:
    """Median CPU milliseconds of one call of `fn`."""
    times = []
    for _ in range(calls):
        start = time.process_time()
        fn()
        times.append((time.process_time() - start) * 1e3)
    return statistics.median(times)


def run_case(case: SimCase, sim_seconds: float, warmup_s: float) -> SimResult:
    """Drive every robot for `warmup_s`, then time `sim_seconds` of physics steps."""
    sim = build_simulation(case)
    rng = np.random.default_rng([SEED, case.robots, case.cubes])
    start_xy = np.array([[p.x, p.y] for p in sim.arena.cube_poses()]).reshape(-1, 2)
    chunk = max(1, round(CHUNK_S / sim.dt))
    next_command = 0.0
    cpu, contacts, samples = 0.0, 0, 0
    end = warmup_s + sim_seconds
    while sim.t < end - 1e-9:
        if sim.t >= next_command - 1e-9:
            command_all(sim, rng)
            next_command += COMMAND_PERIOD_S
        timed = sim.t >= warmup_s - 1e-9
        start = time.process_time()
        for _ in range(chunk):
            sim.step()
        if timed:
            cpu += time.process_time() - start
            contacts += robots_in_contact(sim)
            samples += 1
    end_xy = np.array([[p.x, p.y] for p in sim.arena.cube_poses()]).reshape(-1, 2)
    moved = int(np.sum(np.hypot(*(end_xy - start_xy).T) > MOVED_M))
    return SimResult(
        case,
        cpu / (sim.t - warmup_s),
        contacts / max(1, samples * case.robots),
        moved,
        median_cpu_ms(lambda: sim.camera_frame(1), CAMERA_CALLS),
        median_cpu_ms(lambda: sim.psd(1), PSD_CALLS),
    )


def print_sim_row(r: SimResult) -> None:
    c = r.case
    arena = f"{c.side:g}x{c.side:g}"
    print(
        f"   {c.robots:>6}{c.cubes:>6}{arena:>9}{r.cpu_per_sim_s:>12.3f}"
        f"{1 / r.cpu_per_sim_s:>11.1f}x{r.contact_share * 100:>9.0f}%"
        f"{r.cubes_moved:>7}/{c.cubes:<4}{r.camera_ms:>11.2f}{r.psd_ms:>9.3f}"
    )


def sim_benchmark(sim_seconds: float, warmup_s: float) -> None:
    """Section 2: every robots x cubes case, one table row each."""
    print(
        f"\n2. World CPU per simulated second: in-process Simulation, {sim_seconds:g} sim s "
        f"timed after {warmup_s:g} s warm-up, sensor noise on"
    )
    print("   arena side by cube count (2 m for 30, 3.5 m for 100, 6 m for 300)")
    print(
        f"   {'robots':>6}{'cubes':>6}{'arena m':>9}{'CPU s/sim s':>12}{'x realtime':>12}"
        f"{'contact':>10}{'cubes moved':>12}{'camera ms':>11}{'psd ms':>9}"
    )
    for robots in ROBOT_COUNTS:
        for cubes in CUBE_COUNTS:
            print_sim_row(run_case(SimCase(robots, cubes), sim_seconds, warmup_s))
    print(
        "   contact: mean share of robots touching a cube, wall or robot; "
        "camera, psd: median CPU ms per call for robot 1"
    )


# main ------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--queries", type=int, default=500, help="timed queries of each kind")
    p.add_argument("--sim-seconds", type=float, default=5.0, help="timed simulated seconds")
    p.add_argument("--quick", action="store_true", help="smoke run: 50 queries, 1 sim s")
    args = p.parse_args(argv)
    args.warmup = 1.0
    if args.quick:
        args.queries, args.sim_seconds, args.warmup = 50, 1.0, 0.2
    if args.queries < 1 or not args.sim_seconds > 0:
        p.error("--queries and --sim-seconds must be positive")
    return args


def print_header(args: argparse.Namespace) -> None:
    versions = ", ".join(
        f"{name} {importlib.metadata.version(name)}"
        for name in ("eclipse-zenoh", "pymunk", "numpy")
    )
    print(f"world_bench: seed {SEED}, {'quick' if args.quick else 'default'} run")
    print(
        f"   python {platform.python_version()}, {versions}; "
        f"{os.cpu_count()} CPUs, {platform.machine()} {platform.system()}"
    )
    load = os.getloadavg()[0]
    busy = (
        " (busy: other processes will skew the figures)"
        if load > 0.5 * (os.cpu_count() or 1)
        else ""
    )
    print(f"   load average at start {load:.2f}{busy}")


def exit_on_signal(signum: int, _frame: object) -> None:
    """SIGTERM and SIGHUP unwind like Ctrl-C, so every child is stopped on the way out."""
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, exit_on_signal)
    args = parse_args(argv)
    started = time.monotonic()
    print_header(args)
    query_benchmark(args.queries)
    sim_benchmark(args.sim_seconds, args.warmup)
    print(f"\ntotal wall time {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
