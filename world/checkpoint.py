"""Checkpoints: the whole world in one JSON file, written atomically.

A checkpoint holds the scenario, the clock, every cube and every robot body with its
dead-reckoning state, so `swarm-world --resume FILE` continues where the
world stopped and robots reclaim their bodies.  The file is written to a temporary
name, flushed to disk and renamed, so a crash mid-write leaves the previous file.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from world.errors import CheckpointError, read_json_object
from world.model import Pose, Scenario
from world.sim import Simulation

FORMAT = "swarm-world-checkpoint/1"


def to_dict(sim: Simulation) -> dict[str, Any]:
    robots = []
    for rid, rec in sorted(sim.robots.items()):
        body = sim.arena.robots[rid].body
        o = rec.controller.odometry
        robots.append(
            {
                "id": rid,
                "status": rec.status,
                "deaths": rec.deaths,
                "pose": [body.position.x, body.position.y, body.angle],
                "odometry": [o.x, o.y, o.theta],
            }
        )
    cubes = [[b.position.x, b.position.y, b.angle] for b in sim.arena.cubes]
    return {
        "format": FORMAT,
        "t": sim.t,
        "dt": sim.dt,
        "link_factor": sim.link_factor,
        "scenario": sim.scenario.to_json(),
        "cubes": cubes,
        "robots": robots,
    }


def from_dict(data: dict[str, Any]) -> Simulation:
    if data.get("format") != FORMAT:
        raise CheckpointError(f"not a world checkpoint (format {data.get('format')!r})")
    try:
        scenario = Scenario.from_json(data["scenario"])
        cubes = tuple(Pose(*map(float, c)) for c in data["cubes"])
        sim = Simulation(
            scenario=scenario,
            dt=float(data["dt"]),
            t=float(data["t"]),
            link_factor=float(data.get("link_factor", 1.5)),
        )
        sim.reset_cubes(cubes)
        for r in data["robots"]:
            rid = int(r["id"])
            rec = sim.spawn(rid, Pose(*map(float, r["pose"])))
            sim.set_odometry(rid, *map(float, r["odometry"]))
            # Nobody drives a resumed body until its process registers again.
            sim.make_inert(rid)
            rec.deaths = int(r.get("deaths", 0))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"corrupt checkpoint: {exc}") from exc
    return sim


def encode(sim: Simulation) -> bytes:
    """The checkpoint file's bytes, as `save` and `world.outdir.OutDir.write` write them."""
    return json.dumps(to_dict(sim)).encode("utf-8")


def save(sim: Simulation, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(encode(sim))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load(path: str | Path) -> Simulation:
    return from_dict(read_json_object(path, "checkpoint", CheckpointError))
