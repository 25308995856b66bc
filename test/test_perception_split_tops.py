"""Pieces of one top split by a box lying across it become one box; boxes of one height stay apart."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tapnet_perception.cuboid_fit import Cuboid
from tapnet_perception.source_perception import perceive_source
from tapnet_perception.split_tops import SplitTopConfig, _alike
from tapnet_perception.synthetic_rgbd import SyntheticBox, render, top_down_camera

TABLE_Z = 0.75
K, WORLD_T_CAMERA = top_down_camera((0.0, -0.45), TABLE_Z + 1.0)
CARDBOARD = dict(rgb=(190, 150, 100), border_fraction=0.05)


def box(size, x, y, bottom_z, yaw_deg=0.0, **look) -> SyntheticBox:
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    world_T_box[:3, 3] = [x, y, bottom_z + size[2] / 2]
    return SyntheticBox(size, world_T_box, **look)


def perceive(*boxes):
    return perceive_source(render(list(boxes), K, WORLD_T_CAMERA, TABLE_Z)).boxes


@pytest.mark.parametrize("lower_look, upper_look", [(dict(rgb=(60, 120, 200)), dict(rgb=(220, 60, 60))),
                                                    (CARDBOARD, CARDBOARD)])
def test_split_tops__top_split_by_a_box_across_it_is_one_box(lower_look, upper_look):
    lower = box((0.24, 0.14, 0.08), 0.0, -0.45, TABLE_Z, yaw_deg=10, **lower_look)
    across = box((0.06, 0.30, 0.05), 0.0, -0.45, TABLE_Z + 0.08, yaw_deg=10, **upper_look)
    found = perceive(lower, across)
    assert len(found) == 2
    low = min(found, key=lambda b: b.world_T_box[2, 3])
    np.testing.assert_allclose(low.size[:2], [0.24, 0.14], atol=0.004)
    np.testing.assert_allclose(low.world_T_box[:2, 3], [0.0, -0.45], atol=0.003)
    assert low.occluded


def test_split_tops__two_boxes_of_one_height_under_a_bridge_stay_two():
    # A gap of table between them shows beside the bridge: that is not one top under a box.
    left = box((0.10, 0.14, 0.08), -0.08, -0.45, TABLE_Z, **CARDBOARD)
    right = box((0.10, 0.14, 0.08), 0.08, -0.45, TABLE_Z, **CARDBOARD)
    bridge = box((0.22, 0.05, 0.04), 0.0, -0.45, TABLE_Z + 0.08, **CARDBOARD)
    found = perceive(left, right, bridge)
    assert len(found) == 3
    lows = sorted((b for b in found if b.world_T_box[2, 3] < TABLE_Z + 0.07), key=lambda b: b.world_T_box[0, 3])
    np.testing.assert_allclose([b.size[0] for b in lows], [0.14, 0.14], atol=0.004)  # X: the longer side


def test_split_tops__touching_cardboard_boxes_of_one_height_stay_two():
    found = perceive(box((0.12, 0.14, 0.08), -0.0605, -0.45, TABLE_Z, **CARDBOARD),
                     box((0.12, 0.14, 0.08), 0.0605, -0.45, TABLE_Z, **CARDBOARD))
    assert len(found) == 2


def test_cuboid_fit__a_level_closer_than_a_box_is_thin_is_not_its_support():
    # A box whose top is 1 cm above a wide lower box beside it: the ring around its top sees that top
    # 1 cm down; no box the cell handles is 1 cm thick, so its height comes from the table instead.
    tall = box((0.12, 0.10, 0.16), 0.0, -0.45, TABLE_Z, rgb=(220, 60, 60))
    ledge = box((0.40, 0.30, 0.15), 0.0, -0.45 + 0.20 + 0.0005, TABLE_Z, rgb=(60, 120, 200))
    found = perceive(tall, ledge)
    top = max(found, key=lambda b: b.world_T_box[2, 3] + b.size[2] / 2)
    assert top.size[2] > 0.1


def test_cuboid_fit__a_lower_box_beside_on_one_side_is_not_the_support():
    # The ring around the tall box sees the narrower lower box's top beyond one side only: it stands on
    # the table.
    tall = box((0.12, 0.10, 0.16), 0.0, -0.45, TABLE_Z, rgb=(220, 60, 60))
    lower = box((0.08, 0.30, 0.08), 0.0, -0.45 + 0.20 + 0.0005, TABLE_Z, rgb=(60, 120, 200))
    found = perceive(tall, lower)
    top = max(found, key=lambda b: b.world_T_box[2, 3] + b.size[2] / 2)
    assert top.size[2] == pytest.approx(0.16, abs=0.004)


def _piece(centre, normal, face) -> Cuboid:
    """A detected top piece at ``centre`` whose fitted top normal is ``normal`` (X, Y level-ish)."""
    z = np.asarray(normal, float) / np.linalg.norm(normal)
    x = np.cross([0.0, 1.0, 0.0], z)
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = np.column_stack([x / np.linalg.norm(x), np.cross(z, x / np.linalg.norm(x)), z])
    world_T_box[:3, 3] = np.asarray(centre) - 0.05 * z
    return Cuboid(world_T_box=world_T_box, size=np.array([0.2, 0.1, 0.1]), uncertain=np.array([False, False, True]),
                  truncated=False, occluded=True, open_sides=np.zeros((2, 2), bool),
                  seen_top_centre=np.asarray(centre, float), faces=(face,))


@pytest.mark.parametrize("other_z, alike", [(TABLE_Z + 0.1, True), (TABLE_Z + 0.12, False)])
def test_split_tops__pieces_are_coplanar_when_either_fitted_plane_holds_the_other(other_z, alike):
    # The larger piece's fitted normal is 6 degrees off: 12 cm away its plane passes 12 mm from the
    # level smaller piece, whose own plane holds the larger's centre. A piece 2 cm higher is another top.
    tilted = _piece((0.0, 0.0, TABLE_Z + 0.1), (np.sin(np.radians(6)), 0.0, np.cos(np.radians(6))), face=0)
    level = _piece((0.12, 0.0, other_z), (0.0, 0.0, 1.0), face=1)
    counts = np.array([500, 100])
    colour = {0: np.zeros(3), 1: np.zeros(3)}
    assert _alike(tilted, level, counts, colour, SplitTopConfig()) is alike
