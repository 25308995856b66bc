"""Casual drops: the height map of the pile from box poses, and where and how the next box is let go."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tapnet_sim.config import AreaConfig
from tapnet_sim.drop import DROP_CLEARANCE_M, HeightMap, TILT_MAX_RAD, choose_drop, height_map

AREA = AreaConfig(centre_xy_m=(0.0, -0.47), size_xy_m=(0.56, 0.56))
"""A source area 0.56 m square centred on (0, -0.47), 56 x 56 cells of 1 cm."""
TABLE_Z = 0.75


def pose(rotvec, centre) -> np.ndarray:
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    world_T_box[:3, 3] = centre
    return world_T_box


def flat_map(top_z=TABLE_Z) -> HeightMap:
    return HeightMap(np.array([-0.28, -0.75]), 0.01, np.full((56, 56), top_z))


@pytest.mark.parametrize("rotvec, half, cell, expected_z", [
    ([0, 0, 0], [0.05, 0.05, 0.1], (28, 28), 0.95),                          # upright: its top face
    ([0, 0, 0], [0.05, 0.05, 0.1], (0, 0), TABLE_Z),                         # table beside it
    ([0, np.pi / 2, 0], [0.1, 0.05, 0.05], (28, 28), 0.95),                  # long side turned upright
    ([np.pi / 4, 0, 0], [0.05, 0.05, 0.05], (28, 30), 0.85 + 0.0707 - 0.02),  # 45 deg ridge, 2 cm off it
])
def test_height_map__reads_the_top_surface_of_a_box_from_its_pose(rotvec, half, cell, expected_z):
    top = height_map(pose(rotvec, [0.005, -0.465, 0.85])[None], np.array([half]), AREA, TABLE_Z).top_z
    assert top.shape == (56, 56)
    assert top[cell] == pytest.approx(expected_z, abs=2e-4)


def test_height_map__of_no_boxes_is_the_table():
    top = height_map(np.zeros((0, 4, 4)), np.zeros((0, 3)), AREA, TABLE_Z).top_z
    assert np.all(top == TABLE_Z)


def box_corners(world_T_box, size_m) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return (signs * np.asarray(size_m) / 2) @ world_T_box[:3, :3].T + world_T_box[:3, 3]


def test_choose_drop__lets_go_over_the_low_half_just_clear_of_it():
    pile = flat_map()
    pile.top_z[:28] = 0.95                                                   # x < 0 covered 20 cm high
    size = np.array([0.2, 0.12, 0.1])
    world_T_box = choose_drop(pile, size, np.random.default_rng(0))
    corners = box_corners(world_T_box, size)
    assert corners[:, 0].min() >= 0.0 and corners[:, 0].max() <= 0.28
    assert corners[:, 2].min() == pytest.approx(TABLE_Z + DROP_CLEARANCE_M)


@pytest.mark.parametrize("seed", range(5))
def test_choose_drop__pose_is_casual_lies_flat_and_fits_the_area(seed):
    size = np.array([0.3, 0.16, 0.24])
    world_T_box = choose_drop(flat_map(), size, np.random.default_rng(seed))
    corners = box_corners(world_T_box, size)
    assert np.all(corners[:, 0] >= -0.28) and np.all(corners[:, 0] <= 0.28)
    assert np.all(corners[:, 1] >= -0.75) and np.all(corners[:, 1] <= -0.19)
    assert abs(world_T_box[2, 1]) >= np.cos(TILT_MAX_RAD) - 1e-9              # shortest side upright
    assert not np.allclose(np.abs(world_T_box[:3, :3]), np.round(np.abs(world_T_box[:3, :3])), atol=1e-3)


def test_choose_drop__a_batch_takes_spots_and_refuses_once_none_is_left():
    pile, taken, rng = flat_map(), np.zeros((56, 56), bool), np.random.default_rng(1)
    size = np.array([0.25, 0.25, 0.1])
    first, second = (box_corners(choose_drop(pile, size, rng, taken), size) for _ in range(2))
    assert any(a[:, k].max() <= b[:, k].min() for k in (0, 1) for a, b in ((first, second), (second, first)))
    taken[:] = True
    assert choose_drop(pile, size, rng, taken) is None


def test_choose_drop__put_back_goes_to_the_area_centre():
    world_T_box = choose_drop(flat_map(), np.array([0.1, 0.1, 0.1]), np.random.default_rng(2), to_centre=True)
    np.testing.assert_allclose(world_T_box[:2, 3], [0.0, -0.47], atol=0.011)
