"""Suction grasps for the six packing states and the poses they give at place."""
import numpy as np
import pytest

from tapnet_motion.grasp import (GraspConfig, GraspFailure, container_axes, place_tool_pose, placed_box_poses,
                                 plan_grasp)

SIZE = np.array([0.20, 0.12, 0.08])
CONFIG = GraspConfig(size_margin_m=0.004)
ENLARGED = SIZE + 0.004


def world_T_box_tilted():
    """A box turned 30 degrees about world z, centre at (0.5, -0.1, 0.04)."""
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = (0.5, -0.1, 0.04)
    return T


@pytest.mark.parametrize("state, expected", [(0, (1, 2, 0)), (1, (2, 1, 0)), (2, (0, 2, 1)), (3, (2, 0, 1)),
                                             (4, (0, 1, 2)), (5, (1, 0, 2))])
def test_container_axes__matches_packing_state_convention(state, expected):
    assert container_axes(state) == expected


@pytest.mark.parametrize("state", range(6))
def test_plan_grasp__tool_on_centre_of_grasped_face_pointing_in(state):
    world_T_box = world_T_box_tilted()
    a = state // 2
    side = 1 if a == 2 else -1  # the top face for a vertical Z; a side face otherwise
    grasp = plan_grasp(world_T_box, SIZE, state, side, CONFIG)
    normal = side * world_T_box[:3, a]
    np.testing.assert_allclose(grasp.world_T_tool[:3, 2], -normal, atol=1e-12)
    np.testing.assert_allclose(grasp.world_T_tool[:3, 3], world_T_box[:3, 3] + normal * ENLARGED[a] / 2, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(grasp.world_T_tool[:3, :3]), 1.0, atol=1e-12)
    np.testing.assert_allclose(grasp.world_T_tool @ grasp.tool_T_box, world_T_box, atol=1e-12)


@pytest.mark.parametrize("state", range(6))
def test_placed_box_poses__grasped_face_up_footprint_on_container_axes(state):
    world_T_container = np.eye(4)
    world_T_container[:3, 3] = (0.1, 0.4, 0.0)
    u, v, a = container_axes(state)
    grasp = plan_grasp(world_T_box_tilted(), SIZE, state, 1 if a == 2 else -1, CONFIG)
    extent = ENLARGED[[u, v, a]]
    corner = np.array([0.05, 0.02, 0.10])
    for world_T_placed in placed_box_poses(grasp, world_T_container, corner, extent, CONFIG):
        R = world_T_placed[:3, :3]
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
        np.testing.assert_allclose(R[:, a] * grasp.side, [0, 0, 1], atol=1e-12)  # grasped face up
        np.testing.assert_allclose(np.abs(R[:, u]), [1, 0, 0], atol=1e-12)
        np.testing.assert_allclose(np.abs(R[:, v]), [0, 1, 0], atol=1e-12)
        expected_centre = [0.1 + 0.05 + extent[0] / 2, 0.4 + 0.02 + extent[1] / 2,
                           0.10 + ENLARGED[a] / 2 + CONFIG.release_clearance_m]
        np.testing.assert_allclose(world_T_placed[:3, 3], expected_centre, atol=1e-12)
        world_T_tool = place_tool_pose(grasp, world_T_placed)
        np.testing.assert_allclose(world_T_tool[:3, 2], [0, 0, -1], atol=1e-12)  # cup pointing down
        np.testing.assert_allclose(world_T_tool[:3, 3], world_T_placed[:3, 3] + [0, 0, ENLARGED[a] / 2], atol=1e-12)


def test_placed_box_poses__two_poses_differ_by_half_turn_about_vertical():
    grasp = plan_grasp(world_T_box_tilted(), SIZE, 4, 1, CONFIG)
    first, second = placed_box_poses(grasp, np.eye(4), np.zeros(3), ENLARGED, CONFIG)
    np.testing.assert_allclose(first[:3, :3].T @ second[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-12)


def test_plan_grasp__face_pointing_down_is_refused():
    result = plan_grasp(world_T_box_tilted(), SIZE, 4, -1, CONFIG)
    assert isinstance(result, GraspFailure)
    assert "from below" in result.reason


def test_plan_grasp__face_narrower_than_cup_is_refused():
    result = plan_grasp(world_T_box_tilted(), np.array([0.2, 0.01, 0.1]), 4, 1, CONFIG)
    assert isinstance(result, GraspFailure)
    assert "narrower than the suction cup" in result.reason
