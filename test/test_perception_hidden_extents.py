"""Hidden extents from the other boxes of a frame: occluded sides under the occluder, bottoms on the box below."""
import numpy as np
import pytest

from tapnet_perception.cuboid_fit import Cuboid
from tapnet_perception.hidden_extents import HiddenExtentConfig, complete_hidden_extents

TABLE_Z = 0.75
OVERHEAD = (0.0, 0.0, TABLE_Z + 100.0)  # a camera so far above that its lines of sight are vertical


def cuboid(centre_xy, size, top_z, uncertain=(False, False, True), open_sides=((False, False), (False, False)),
           truncated=False) -> Cuboid:
    """An axis-aligned detection whose top is at ``top_z``, as ``fit_cuboid`` would return it."""
    world_T_box = np.eye(4)
    world_T_box[:3, 3] = [centre_xy[0], centre_xy[1], top_z - size[2] / 2]
    return Cuboid(world_T_box=world_T_box, size=np.array(size, float), uncertain=np.array(uncertain),
                  truncated=truncated, occluded=bool(np.any(open_sides)), open_sides=np.array(open_sides),
                  seen_top_centre=np.array([centre_xy[0], centre_xy[1], top_z]), faces=(0,))


def test_hidden_extents__unseen_bottom_rests_on_the_highest_lower_top_under_it():
    lower = cuboid((0.0, 0.0), (0.30, 0.25, 0.10), TABLE_Z + 0.10)
    middle = cuboid((0.02, 0.0), (0.20, 0.20, 0.05), TABLE_Z + 0.15)
    upper = cuboid((0.03, 0.01), (0.10, 0.08, 0.25), TABLE_Z + 0.22)  # estimated down to the table
    boxes = complete_hidden_extents([lower, middle, upper], OVERHEAD)
    assert boxes[2].size[2] == pytest.approx(0.07)  # on the middle box, not on the lower one
    assert boxes[2].world_T_box[2, 3] == pytest.approx(TABLE_Z + 0.22 - 0.035)
    assert boxes[2].uncertain[2]
    assert boxes[0].size[2] == pytest.approx(0.10)  # nothing under the lowest box: its estimate stays


def test_hidden_extents__seen_height_and_neighbours_beside_are_kept():
    seen = cuboid((0.0, 0.0), (0.10, 0.10, 0.12), TABLE_Z + 0.12, uncertain=(False, False, False))
    wide_below = cuboid((0.0, 0.0), (0.40, 0.40, 0.05), TABLE_Z + 0.05)
    beside = cuboid((0.30, 0.0), (0.10, 0.10, 0.20), TABLE_Z + 0.20)  # no footprint overlap with `seen`
    boxes = complete_hidden_extents([seen, wide_below, beside], OVERHEAD)
    assert boxes[0].size[2] == pytest.approx(0.12)  # its side face showed the height
    assert boxes[2].size[2] == pytest.approx(0.20)


def test_hidden_extents__occluded_side_moves_under_the_higher_box_by_the_fraction():
    # The hidden box's +X side ends where a higher box 0.2 m long starts; its -X side is a seen edge.
    hidden = cuboid((0.0, 0.0), (0.10, 0.12, 0.08), TABLE_Z + 0.08, open_sides=((False, True), (False, False)))
    on_it = cuboid((0.05 + 0.10, 0.0), (0.20, 0.12, 0.10), TABLE_Z + 0.18)
    boxes = complete_hidden_extents([hidden, on_it], OVERHEAD, HiddenExtentConfig(under_occluder_fraction=0.25))
    assert boxes[0].size[0] == pytest.approx(0.10 + 0.25 * 0.20)
    assert boxes[0].world_T_box[0, 3] == pytest.approx(0.25 * 0.20 / 2)  # the seen -X edge stays at -0.05
    assert boxes[0].size[1] == pytest.approx(0.12)


def test_hidden_extents__side_in_the_shadow_of_a_taller_box_beside_it_reaches_that_box_only():
    # A box standing on the table 3 cm past the hidden box's +X side, 0.25 m taller; the camera, 1.5 m up
    # over the taller box, sees its top past that side and nothing of the 3 cm between (its shadow).
    hidden = cuboid((0.0, 0.0), (0.10, 0.12, 0.08), TABLE_Z + 0.08, open_sides=((False, True), (False, False)))
    beside = cuboid((0.05 + 0.03 + 0.10, 0.0), (0.20, 0.12, 0.33), TABLE_Z + 0.33)  # estimated down to the table
    camera = (0.22, 0.0, TABLE_Z + 1.5)
    boxes = complete_hidden_extents([hidden, beside], camera, HiddenExtentConfig(under_occluder_fraction=0.5))
    assert boxes[0].size[0] == pytest.approx(0.13)  # to the taller box's near side, not under it
    assert boxes[0].world_T_box[0, 3] == pytest.approx(0.015)
    # Seen from straight above, the 3 cm gap shows: the side ends at an edge, and nothing hides it.
    assert complete_hidden_extents([hidden, beside], OVERHEAD)[0].size[0] == pytest.approx(0.10)


def test_hidden_extents__side_cut_by_the_border_or_beside_a_lower_box_stays():
    cut = cuboid((0.0, 0.0), (0.10, 0.12, 0.08), TABLE_Z + 0.08, open_sides=((False, True), (False, False)),
                 truncated=True)
    higher = cuboid((0.15, 0.0), (0.20, 0.12, 0.10), TABLE_Z + 0.18)
    open_towards_lower = cuboid((0.0, 0.3), (0.10, 0.12, 0.08), TABLE_Z + 0.08,
                                open_sides=((True, False), (False, False)))
    lower = cuboid((-0.15, 0.3), (0.20, 0.12, 0.04), TABLE_Z + 0.04)  # touches its open -X side
    boxes = complete_hidden_extents([cut, higher, open_towards_lower, lower], OVERHEAD)
    assert boxes[0].size[0] == pytest.approx(0.10)
    assert boxes[2].size[0] == pytest.approx(0.10)
    assert boxes[2].size[2] == pytest.approx(0.08)  # and it does not rest on the lower box beside it


def test_hidden_extents__a_lower_neighbour_reaching_a_sliver_under_a_box_is_not_its_support():
    box = cuboid((0.0, 0.0), (0.10, 0.10, 0.16), TABLE_Z + 0.16)  # estimated down to the table
    beside = cuboid((0.095, 0.0), (0.10, 0.10, 0.06), TABLE_Z + 0.06)  # overlaps it 5 mm x 10 cm
    under = cuboid((0.03, 0.0), (0.10, 0.10, 0.06), TABLE_Z + 0.06)  # under 70 % of it
    assert complete_hidden_extents([box, beside], OVERHEAD)[0].size[2] == pytest.approx(0.16)
    assert complete_hidden_extents([box, under], OVERHEAD)[0].size[2] == pytest.approx(0.10)


def test_hidden_extents__a_top_closer_than_the_thinnest_box_is_not_a_support():
    box = cuboid((0.0, 0.0), (0.10, 0.10, 0.16), TABLE_Z + 0.16)
    just_below = cuboid((0.0, 0.0), (0.30, 0.30, 0.15), TABLE_Z + 0.15)  # 1 cm below its top
    assert complete_hidden_extents([box, just_below], OVERHEAD)[0].size[2] == pytest.approx(0.16)
