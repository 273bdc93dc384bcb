"""The simulation core without Zenoh: VW drive, stall, pushing, containment, odometry noise,
PSD geometry and the camera's row-distance relation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from world.camera import floor_row
from world.model import NoiseModel, Pose, Scenario
from world.sim import Simulation

W = H = 2.0
R = 0.06
"""Robot body radius of the default model."""
MAX_STEPS = 20_000
CENTRE = Pose(1.0, 1.0, 0.0)


def make_sim(
    pose: Pose = CENTRE,
    *,
    cubes: tuple[Pose, ...] = (),
    noise: NoiseModel | None = None,
    seed: int = 0,
    size: tuple[float, float] = (W, H),
) -> Simulation:
    scen = Scenario(
        width=size[0],
        height=size[1],
        cubes=cubes,
        robot_starts={1: pose},
        noise=noise or NoiseModel.off(),
        seed=seed,
    )
    sim = Simulation(scen)
    sim.spawn(1)
    return sim


def run_until_done(sim: Simulation, robot_id: int = 1, settle_steps: int = 50) -> None:
    """Step until the segment ends, then let the body come to rest."""
    c = sim.record(robot_id).controller
    for _ in range(MAX_STEPS):
        if c.done:
            break
        sim.step()
    else:
        pytest.fail("the motion segment never finished")
    for _ in range(settle_steps):
        sim.step()


def angle_diff(a: float, b: float) -> float:
    return math.atan2(math.sin(a - b), math.cos(a - b))


# drive ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("theta", [0.0, 1.0, -2.5])
@pytest.mark.parametrize("distance", [0.5, -0.3])
def test_straight_lands_within_1cm_without_noise(theta: float, distance: float) -> None:
    sim = make_sim(Pose(1.0, 1.0, theta))
    sim.record(1).controller.straight(distance, 0.3)
    run_until_done(sim)
    p = sim.arena.robot_pose(1)
    target = (1.0 + distance * math.cos(theta), 1.0 + distance * math.sin(theta))
    assert math.hypot(p.x - target[0], p.y - target[1]) < 0.01
    assert abs(angle_diff(p.theta, theta)) < math.radians(0.5)


@pytest.mark.parametrize("angle_deg", [90.0, -90.0, 180.0, 30.0])
def test_turn_lands_within_1deg_on_the_spot(angle_deg: float) -> None:
    sim = make_sim(Pose(1.0, 1.0, 0.3))
    sim.record(1).controller.turn(math.radians(angle_deg), 2.0)
    run_until_done(sim)
    p = sim.arena.robot_pose(1)
    assert abs(math.degrees(angle_diff(p.theta, 0.3 + math.radians(angle_deg)))) < 1.0
    assert math.hypot(p.x - 1.0, p.y - 1.0) < 0.005


@pytest.mark.parametrize(
    ("distance", "angle_deg", "speed"),
    [(0.5, 90.0, 0.2), (0.5, 90.0, 0.4), (-0.4, 60.0, 0.4), (0.6, -45.0, 0.3)],
)
def test_curve_ends_at_the_geometric_arc_end(
    distance: float, angle_deg: float, speed: float
) -> None:
    x0, y0, th0 = 1.0, 1.0, 0.4
    sim = make_sim(Pose(x0, y0, th0))
    angle = math.radians(angle_deg)
    sim.record(1).controller.curve(distance, angle, speed)
    run_until_done(sim)
    # Arc of length `distance` turning by `angle`: chord in the start frame.
    radius = distance / angle
    fx, fy = radius * math.sin(angle), radius * (1 - math.cos(angle))
    ex = x0 + fx * math.cos(th0) - fy * math.sin(th0)
    ey = y0 + fx * math.sin(th0) + fy * math.cos(th0)
    p = sim.arena.robot_pose(1)
    assert math.hypot(p.x - ex, p.y - ey) < 0.01, (p, ex, ey)
    assert abs(math.degrees(angle_diff(p.theta, th0 + angle))) < 1.0


def test_done_means_the_segment_ended_and_the_robot_is_at_rest() -> None:
    sim = make_sim()
    c = sim.record(1).controller
    c.straight(0.3, 0.4)
    assert not c.done
    while not c.done:
        sim.step()
    body = sim.arena.robots[1].body
    assert c.v_cmd == 0.0 and c.w_cmd == 0.0
    assert abs(body.velocity.length) < 1e-6 and abs(body.angular_velocity) < 1e-6
    before = sim.arena.robot_pose(1)
    for _ in range(20):
        sim.step()
    assert sim.arena.robot_pose(1).as_list() == pytest.approx(before.as_list(), abs=1e-9)


def test_stall_is_set_against_a_wall_and_cleared_by_a_new_command() -> None:
    sim = make_sim(Pose(W - 0.3, 1.0, 0.0))
    c = sim.record(1).controller
    c.set_speed(0.3, 0.0)
    for _ in range(200):
        sim.step()
    assert c.stalled
    assert sim.truth()["robots"][0]["stalled"]
    assert sim.arena.robot_pose(1).x <= W - R + 1e-6
    c.turn(math.pi, 2.0)
    assert not c.stalled
    run_until_done(sim)
    assert not c.stalled
    c.straight(0.3, 0.3)
    run_until_done(sim)
    assert not c.stalled
    assert sim.arena.robot_pose(1).x == pytest.approx(W - R - 0.3, abs=0.01)


def test_repeating_a_speed_command_keeps_a_stall() -> None:
    """A steering pusher re-sends its speed: the stall must survive it (thesis 6.4.2)."""
    sim = make_sim(Pose(W - 0.3, 1.0, 0.0))
    c = sim.record(1).controller
    for i in range(300):
        if i % 10 == 0:
            c.set_speed(0.3, 0.05 * (-1) ** (i // 10))
        sim.step()
    assert c.stalled
    c.set_speed(-0.1, 0.0)  # backing off is a new motion
    assert not c.stalled


def test_free_driving_never_stalls() -> None:
    sim = make_sim(Pose(0.5, 1.0, 0.0))
    c = sim.record(1).controller
    c.set_speed(0.3, 0.5)
    for _ in range(300):
        sim.step()
        assert not c.stalled


def test_driving_into_a_cube_pushes_it() -> None:
    cube = Pose(0.7, 1.0, 0.0)
    sim = make_sim(Pose(0.5, 1.0, 0.0), cubes=(cube,))
    c = sim.record(1).controller
    c.set_speed(0.2, 0.0)
    for _ in range(300):
        sim.step()
    moved = sim.arena.cube_poses()[0]
    assert math.hypot(moved.x - cube.x, moved.y - cube.y) > 0.1
    assert moved.x > cube.x
    assert not c.stalled, "a cube is light enough to push"


def push_for(sim: Simulation, seconds: float, speed: float = 0.12) -> None:
    sim.record(1).controller.set_speed(speed, 0.0)
    for _ in range(int(seconds / sim.dt)):
        sim.step()


def test_a_row_of_four_cubes_is_pushed_but_a_cluster_stalls_the_robot() -> None:
    """The drive force against the cubes' floor friction (docs/decisions.md, "Drive force
    2 N, cubes of 75 g"): a robot can take a few cubes off a group, as thesis 6.2.2 saw
    robots push cubes between two clusters, but a push into a big cluster stalls, which
    is how a Pusher knows that it has delivered (6.2.3)."""
    row = tuple(Pose(0.62 + 0.051 * i, 1.0, 0.0) for i in range(4))
    sim = make_sim(Pose(0.5, 1.0, 0.0), cubes=row)
    push_for(sim, 3.0)
    assert not sim.record(1).controller.stalled
    assert all(p.x > c.x + 0.1 for p, c in zip(sim.arena.cube_poses(), row, strict=True))
    block = tuple(
        Pose(0.62 + 0.051 * i, 0.898 + 0.051 * j, 0.0) for i in range(5) for j in range(5)
    )
    sim = make_sim(Pose(0.5, 1.0, 0.0), cubes=block)
    push_for(sim, 3.0)
    assert sim.record(1).controller.stalled


@pytest.mark.parametrize(("victim_heading", "slides"), [(math.pi / 2, False), (0.0, True)])
def test_a_robot_is_shoved_along_its_wheels_but_not_across_them(
    victim_heading: float, slides: bool
) -> None:
    """Robot 1 drives into robot 2 standing idle.  Across robot 2's wheels (2 N against
    the tyres' 6.3 N of friction) it barely moves; along them its 2 N drive gives way, as
    a pushed cube does.  Before the tyres gripped sideways, a Pusher pressed against
    another robot's side shoved it half a metre that its odometry never saw (seed 1)."""
    sim = make_sim(Pose(0.5, 1.0, 0.0))
    sim.spawn(2, Pose(0.65, 1.0, victim_heading))
    push_for(sim, 4.0)
    moved = sim.arena.robot_pose(2).x - 0.65
    if slides:
        assert moved > 0.2
    else:
        assert moved < 0.01
        assert sim.record(1).controller.stalled


def test_max_speed_for_60s_never_leaves_the_arena() -> None:
    """Seeded random max-speed commands, pushing cubes into walls and corners."""
    cubes = (
        Pose(0.8, 1.0, 0.0),
        Pose(0.03, 0.03, 0.5),
        Pose(W - 0.03, 1.0, 0.0),
        Pose(1.0, 1.97, 0),
    )
    sim = make_sim(Pose(0.6, 1.0, 0.0), cubes=cubes)
    sim.spawn(2, Pose(1.5, 0.3, -1.0))
    rng = np.random.default_rng(7)
    cube_half = sim.scenario.cube_size / 2
    for step in range(int(60 / sim.dt)):
        if step % 150 == 0:
            for rid in (1, 2):
                v = float(rng.choice([1.0, -1.0])) * 1e3  # clipped to the model's max speed
                sim.record(rid).controller.set_speed(v, float(rng.uniform(-1.0, 1.0)))
        sim.step()
        for rid in (1, 2):
            p = sim.arena.robot_pose(rid)
            assert R - 1e-9 <= p.x <= W - R + 1e-9 and R - 1e-9 <= p.y <= H - R + 1e-9, (step, p)
        for p in sim.arena.cube_poses():
            assert cube_half - 1e-9 <= p.x <= W - cube_half + 1e-9, (step, p)
            assert cube_half - 1e-9 <= p.y <= H - cube_half + 1e-9, (step, p)
    assert abs(sim.record(1).controller.v_cmd) == pytest.approx(sim.model.max_speed_mps)


# odometry ------------------------------------------------------------------------------------
ENCODER_ONLY = NoiseModel(
    encoder_slip=0.01, compass_sigma_deg=0, psd_sigma_m=0, psd_sigma_rel=0, camera_sigma=0
)


def square_drift(noise: NoiseModel, seed: int) -> tuple[float, float, float]:
    """Drive a 1 m square; return the odometry error (x, y, theta) against the truth."""
    x0, y0 = 0.5, 0.5
    sim = make_sim(Pose(x0, y0, 0.0), noise=noise, seed=seed)
    c = sim.record(1).controller
    for _ in range(4):
        c.straight(1.0, 0.3)
        run_until_done(sim, settle_steps=0)
        c.turn(math.pi / 2, 2.0)
        run_until_done(sim, settle_steps=0)
    p, (ox, oy, oth) = sim.arena.robot_pose(1), sim.odometry(1)
    return p.x - x0 - ox, p.y - y0 - oy, angle_diff(p.theta, oth)


def test_odometry_is_exact_without_noise() -> None:
    dx, dy, dth = square_drift(NoiseModel.off(), seed=3)
    assert math.hypot(dx, dy) < 1e-6 and abs(dth) < 1e-6


def test_encoder_noise_makes_odometry_drift_reproducibly() -> None:
    drift = square_drift(ENCODER_ONLY, seed=3)
    assert math.hypot(drift[0], drift[1]) > 0.002
    assert square_drift(ENCODER_ONLY, seed=3) == drift, "same seed, same drift"
    assert square_drift(ENCODER_ONLY, seed=4) != drift


# PSDs ----------------------------------------------------------------------------------------
def facing_wall(d: float, theta: float = 0.0) -> Simulation:
    """A robot whose rim is `d` from the east wall, facing it."""
    return make_sim(Pose(W - R - d, 1.0, theta))


@pytest.mark.parametrize("d", [0.08, 0.15, 0.3, 0.5])
def test_psd_reads_the_wall_distance_within_1cm(d: float) -> None:
    sim = facing_wall(d)
    front, left, right = sim.psd(1)
    assert front == pytest.approx(d, abs=0.01)
    # The side sensors sit on the rim at +-40 degrees and look along that axis.
    a = math.radians(40.0)
    side = (d + R - R * math.cos(a)) / math.cos(a)
    assert left == pytest.approx(side, abs=0.01)
    assert right == pytest.approx(side, abs=0.01)


@pytest.mark.parametrize("d", [0.0, 0.02, 0.04])
def test_psd_overestimates_closer_than_min_range(d: float) -> None:
    sim = facing_wall(d)
    psd = sim.model.psd
    front = sim.psd(1)[0]
    assert front > psd.min_range_m > d
    expected = psd.min_range_m + psd.close_overestimate * (psd.min_range_m - d)
    assert front == pytest.approx(expected, abs=0.01)


def test_psd_reads_max_range_when_nothing_is_in_range() -> None:
    sim = make_sim(Pose(1.5, 1.5, 0.3), size=(3.0, 3.0))
    assert sim.psd(1) == [sim.model.psd.max_range_m] * 3


# camera --------------------------------------------------------------------------------------
def red_mask(image: np.ndarray) -> np.ndarray:
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return (r > 100) & (r > 2 * g) & (r > 2 * b)


@pytest.mark.parametrize("forward", [0.12, 0.2, 0.3, 0.45])
def test_cube_appears_on_the_row_floor_row_predicts(forward: float) -> None:
    """`forward` is from the camera to the cube's near face, straight ahead."""
    x0, theta = 0.4, 0.0
    base = Simulation(Scenario(noise=NoiseModel.off()))
    cam = base.model.camera
    size = base.scenario.cube_size
    cube = Pose(x0 + cam.forward_offset_m + forward + size / 2, 1.0, 0.0)
    sim = make_sim(Pose(x0, 1.0, theta), cubes=(cube,))
    image = sim.camera_frame(1)
    assert image.shape == (cam.height, cam.width, 3)
    mask = red_mask(image)
    rows, cols = np.nonzero(mask)
    assert rows.size > 0, "the cube must be visible"
    # Pixel r is drawn if its centre r + 0.5 lies above the cube's floor edge.
    assert abs(rows.max() + 0.5 - floor_row(cam, forward)) <= 1.0
    assert abs((cols.min() + cols.max() + 1) / 2 - cam.width / 2) <= 1.0, "centred ahead"
    empty = make_sim(Pose(x0, 1.0, theta)).camera_frame(1)
    assert not red_mask(empty).any(), "nothing else in the arena is red"
