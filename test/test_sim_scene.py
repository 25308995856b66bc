"""Scene spawning, settling, ground truth, containers and the physics stability check."""
import dataclasses

import numpy as np
import pytest

from tapnet_sim.cell import Cell
from tapnet_sim.cli import generate_sizes
from tapnet_sim.config import ContainerConfig, SimConfig
from tapnet_sim.frames import translation
from tapnet_sim.scene import SpawnError
from tapnet_sim.stability import check_placement
from tapnet_sim.units import GridScale
from tapnet_sim.workspace import UnreachableError

SIZES = np.array([[30, 20, 10], [25, 25, 25], [40, 15, 20], [12, 30, 18], [20, 20, 35], [35, 30, 12]])


def settled_poses(seed: int) -> np.ndarray:
    with Cell(prefer_egl=False) as cell:
        report = cell.scene.add_boxes_stacked(SIZES, np.random.default_rng(seed))
        assert report.settled
        return np.array([box.world_T_box for box in cell.scene.boxes()])


def test_units__container_of_100_units_is_0_4_m():
    assert GridScale().to_m([100, 100, 100]).tolist() == pytest.approx([0.4, 0.4, 0.4])
    assert GridScale(0.01).to_units(0.25) == pytest.approx(25.0)


def test_scene__same_seed_gives_the_same_settled_scene():
    first, again, other = settled_poses(3), settled_poses(3), settled_poses(4)
    np.testing.assert_array_equal(first, again)
    assert np.abs(first[:, :3, 3] - other[:, :3, 3]).max() > 0.01


def test_scene__stacked_boxes_rest_on_the_table_within_reach():
    poses = settled_poses(5)
    config = SimConfig()
    assert np.all(poses[:, 2, 3] > config.table.top_z_m)
    assert np.all(poses[:, 2, 3] < config.table.top_z_m + 0.5)
    assert np.linalg.norm(poses[:, :2, 3], axis=1).max() < config.robot.max_reach_m


def test_scene__twenty_rand_boxes_dropped_casually_all_stay_in_the_source_area():
    config, rng = SimConfig(), np.random.default_rng(0)
    with Cell(config, prefer_egl=False) as cell:
        report = cell.scene.add_boxes_stacked(generate_sizes("rand", 20, rng), rng)
        centres = np.array([box.world_T_box[:3, 3] for box in cell.scene.boxes()])
    assert report.settled and len(centres) == 20
    offsets = np.abs(centres[:, :2] - config.source.centre_xy_m)
    assert np.all(offsets <= np.asarray(config.source.size_xy_m) / 2)
    assert np.all(centres[:, 2] > config.table.top_z_m)


@pytest.mark.parametrize("seed", [[1, 27], [1, 33]])
def test_scene__no_dropped_box_rests_against_the_robot_or_its_pedestal(seed):
    # The motion benchmark's scenes at these seeds once settled with a box leaning on the arm at home (the
    # first) or on the robot's pedestal: such a box is put back onto the pile like one that fell out.
    import pybullet as p

    rng = np.random.default_rng(seed)
    with Cell(SimConfig(), prefer_egl=False) as cell:
        cell.scene.add_boxes_stacked(generate_sizes("rand", 20, rng), rng)
        scene = cell.scene
        pile = set(scene.box_bodies) | {scene.table, scene.source_walls}
        touched = {cell.name_of_body(c[2]) for body in scene.box_bodies
                   for c in p.getContactPoints(bodyA=body, physicsClientId=cell.client) if c[2] not in pile}
    assert touched == set()


def test_scene__layout_puts_box_centres_at_grid_positions():
    with Cell(prefer_egl=False) as cell:
        cell.scene.add_boxes_layout(np.array([[20, 30, 10], [10, 10, 40]]), np.array([[0, 0, 0], [50, 60, 0]]))
        centres = np.array([box.world_T_box[:3, 3] for box in cell.scene.boxes()])
    # Source area min corner is (-0.35, -0.74) on the table top z = 0.75; 4 mm a unit; seam 0.5 mm.
    np.testing.assert_allclose(centres[:, :2], [[-0.31, -0.68], [-0.13, -0.48]], atol=2e-4)
    np.testing.assert_allclose(centres[:, 2], [0.77, 0.83], atol=6e-4)


def test_scene__container_contents_lists_boxes_inside_it():
    with Cell(prefer_egl=False) as cell:
        cell.scene.add_boxes_layout(np.array([[20, 20, 20]]), np.array([[0, 0, 0]]))
        inside = cell.scene.containers[0].world_T_grid @ translation([0.2, 0.2, 0.041])
        cell.scene.spawn_box(np.array([20, 20, 20]), inside)
        cell.scene.settle()
        assert cell.scene.container_contents() == [[1]]


@pytest.mark.parametrize("sizes, corners, message", [
    ([[150, 10, 10]], None, "larger than the source area"),
    ([[10, 0, 10]], None, "non-positive size"),
    ([[10.5, 10, 10]], None, "integer array"),
    ([[30, 30, 10]], [[150, 0, 0]], "outside the source area"),
    ([[30, 30, 10], [30, 30, 10]], [[0, 0, 0], [20, 20, 5]], "box 1 at [20, 20, 5] overlaps box 0"),
])
def test_scene__unspawnable_box_raises_naming_it(sizes, corners, message):
    with Cell(prefer_egl=False) as cell:
        with pytest.raises(SpawnError, match=message.replace("[", r"\[").replace("]", r"\]")):
            if corners is None:
                cell.scene.add_boxes_stacked(np.array(sizes), np.random.default_rng(0))
            else:
                cell.scene.add_boxes_layout(np.array(sizes), np.array(corners))


@pytest.mark.parametrize("centre, message", [((0.0, 0.9), "container 0 .* beyond max_reach_m"),
                                             ((0.0, 0.1), "container 0 .* inside min_reach_m")])
def test_workspace__unreachable_container_raises(centre, message):
    config = dataclasses.replace(SimConfig(), containers=(ContainerConfig(centre_xy_m=centre),))
    with pytest.raises(UnreachableError, match=message):
        Cell(config, prefer_egl=False)


def test_stability__supported_box_is_stable_and_overhanging_box_is_not():
    with Cell(prefer_egl=False) as cell:
        scene = cell.scene
        scene.add_boxes_layout(np.array([[50, 50, 25]]), np.array([[0, 0, 0]]))
        top = scene.world_T_box(0)[:3, 3] + [0, 0, 0.05]
        centred = check_placement(scene, [20, 20, 20], translation(top + [0, 0, 0.0405]))
        overhanging = check_placement(scene, [50, 20, 20], translation(top + [0.17, 0, 0.0405]))
        assert len(scene.box_bodies) == 1
        np.testing.assert_allclose(scene.world_T_box(0)[:3, 3], top - [0, 0, 0.05], atol=1e-3)
    assert centred.stable() and centred.placed_displacement_m < 0.002
    assert not overhanging.stable() and overhanging.placed_rotation_rad > 0.3
