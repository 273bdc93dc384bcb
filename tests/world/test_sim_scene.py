"""Simulation.scene: built once per physics step, rebuilt whenever what it shows changes."""

from __future__ import annotations

import numpy as np

from world.camera import Scene, render
from world.model import NoiseModel, Pose, Scenario, Wall
from world.sim import INERT, Simulation


def make_sim() -> Simulation:
    cubes = (Pose(0.5, 0.5, 0.0), Pose(1.0, 1.2, 0.3))
    sim = Simulation(
        Scenario(cubes=cubes, walls=(Wall(1.5, 0.2, 1.5, 0.8),), noise=NoiseModel.off())
    )
    sim.spawn(1, Pose(0.3, 0.3, 0.7))
    sim.spawn(2, Pose(0.8, 0.6, 0.0))
    return sim


def cube_xy(sim: Simulation) -> np.ndarray:
    return np.asarray(sim.scene().boxes[: len(sim.arena.cubes), :2])


def test_one_scene_per_step_for_every_camera() -> None:
    sim = make_sim()
    assert sim.scene() is sim.scene()
    before = sim.scene()
    sim.record(2).controller.set_speed(0.3, 0.0)
    sim.step()
    after = sim.scene()
    assert after is not before
    assert after.cylinders[1, 0] > before.cylinders[1, 0]


def test_the_work_on_unmoved_cubes_is_kept_from_step_to_step() -> None:
    sim = make_sim()
    before = sim.scene()
    sim.step()
    after = sim.scene()
    assert after is not before and after._boxes is before._boxes
    sim.arena.cubes[0].position = (0.6, 0.5)
    sim.step()
    assert sim.scene()._boxes is not after._boxes


def test_the_scene_shows_the_border_as_the_arena_and_inner_walls_as_boxes() -> None:
    scene = make_sim().scene()
    assert scene.arena == (2.0, 2.0, 0.15)
    assert len(scene.boxes) == 3  # two cubes and the inner wall
    assert not scene.boxes.flags.writeable


def test_the_camera_frame_is_the_render_of_the_scene_and_never_shows_the_own_body() -> None:
    sim = make_sim()
    p = sim.arena.robot_pose(1)
    frame = sim.camera_frame(1)
    scene = sim.scene()
    assert np.array_equal(frame, render(sim.model.camera, p.x, p.y, p.theta, scene))
    others = Scene(
        scene.boxes, scene.box_rgb, scene.cylinders[1:], scene.cylinder_rgb[1:], arena=scene.arena
    )
    assert np.array_equal(frame, render(sim.model.camera, p.x, p.y, p.theta, others))


def test_reset_cubes_rebuilds_it_even_with_as_many_cubes() -> None:
    sim = make_sim()
    cube_xy(sim)
    sim.reset_cubes((Pose(1.7, 1.7, 0.0), Pose(0.2, 1.8, 0.0)))
    assert np.allclose(cube_xy(sim), [[1.7, 1.7], [0.2, 1.8]])


def test_admin_cube_changes_rebuild_it() -> None:
    sim = make_sim()
    cube_xy(sim)
    sim.arena.add_cube(Pose(1.8, 0.3, 0.0))
    assert np.allclose(cube_xy(sim)[-1], [1.8, 0.3])
    sim.arena.remove_cube(0)
    sim.arena.remove_cube(0)
    sim.arena.add_cube(Pose(0.4, 1.6, 0.0))
    assert np.allclose(cube_xy(sim), [[1.8, 0.3], [0.4, 1.6]])


def test_robot_changes_rebuild_it() -> None:
    sim = make_sim()
    alive = sim.scene().cylinder_rgb[1].copy()
    sim.make_inert(2)
    assert sim.record(2).status == INERT
    assert not np.array_equal(sim.scene().cylinder_rgb[1], alive)
    sim.spawn(2)
    assert np.array_equal(sim.scene().cylinder_rgb[1], alive)
    sim.spawn(3, Pose(1.2, 0.4, 0.0))
    assert len(sim.scene().cylinders) == 3
    sim.remove(1)
    assert len(sim.scene().cylinders) == 2
