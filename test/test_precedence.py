"""Precedence graph extraction and the accessibility it implies (paper sec. 3.1)."""
import numpy as np
import pytest

from tapnet_perception.precedence import Edge, accessible_axes, edges, extract_precedence, state_precedence

CUBE = [10, 10, 10]


def _scene(*positions, sizes=None):
    """Precedence of 10-unit cubes (or ``sizes``) at the given min corners, gripper width 10."""
    sizes = [CUBE] * len(positions) if sizes is None else sizes
    return extract_precedence(np.array(sizes), np.array(positions))


ALL = np.ones(2, dtype=bool)


def test_extract_precedence__box_on_top_gives_mb_and_zab_both_ways():
    # 1 sits on 0, shifted by 5 in x and y so the top views overlap in a 5 x 5 square.
    prec = _scene([0, 0, 0], [5, 5, 10])
    assert prec.mb.tolist() == [[False, True], [False, False]]
    assert edges(prec, ALL) == [
        Edge("MB", 1, 0, None),
        Edge("ZAB", 0, 0, 0),  # floor self-edge
        Edge("ZAB", 1, 0, 1),  # 1 covers 0's top
        Edge("ZAB", 0, 1, 0),  # 0 is under 1's bottom
    ]


def test_extract_precedence__box_high_above_still_moves_blocks():
    # Nothing between them, but 1 is over 0: 0 cannot be lifted out first.
    prec = _scene([0, 0, 0], [0, 0, 50])
    assert prec.mb[0, 1] and not prec.mb[1, 0]
    assert not prec.ab[0, 2, 1, 1]  # 40 units above the top face: out of the gripper's way


def test_extract_precedence__diagonal_neighbour_touching_along_an_edge_blocks_nothing():
    prec = _scene([0, 0, 0], [10, 0, 10])
    assert edges(prec, ALL) == [Edge("ZAB", 0, 0, 0)]


@pytest.mark.parametrize("gap, gripper_width, blocked", [
    (0, 10, True), (5, 10, True), (9, 10, True), (10, 10, False), (15, 10, False), (15, 20, True),
])
def test_extract_precedence__side_by_side_boxes_block_facing_sides_within_gripper_width(
        gap, gripper_width, blocked):
    prec = extract_precedence(np.array([CUBE, CUBE]), np.array([[0, 0, 0], [10 + gap, 0, 0]]),
                              gripper_width=gripper_width)
    expected = [Edge("ZAB", 0, 0, 0), Edge("ZAB", 1, 1, 0)]
    if blocked:
        expected = [Edge("XAB", 1, 0, 1), Edge("ZAB", 0, 0, 0), Edge("XAB", 0, 1, 0), Edge("ZAB", 1, 1, 0)]
    assert edges(prec, ALL) == expected
    assert not prec.mb.any()


def test_extract_precedence__y_neighbour_blocks_only_the_y_faces():
    prec = _scene([0, 0, 0], [0, 15, 0])
    assert np.argwhere(prec.ab[0]).tolist() == [[1, 1, 1], [2, 0, 0]]  # (axis, side, blocker)


def test_extract_precedence__floor_self_edge_only_for_boxes_at_z0():
    prec = _scene([0, 0, 0], [40, 0, 20])
    assert prec.ab[0, 2, 0, 0] and not prec.ab[1, 2, 0, 1]


def test_extract_precedence__matches_brute_force_on_random_scenes():
    rng = np.random.default_rng(7)
    sizes = rng.integers(5, 30, size=(12, 3))
    positions = rng.integers(0, 60, size=(12, 3))
    prec = extract_precedence(sizes, positions, gripper_width=8)
    lo, hi = positions, positions + sizes
    for i in range(12):
        for j in range(12):
            xy = all(min(hi[i, d], hi[j, d]) > max(lo[i, d], lo[j, d]) for d in (0, 1))
            assert prec.mb[i, j] == (xy and lo[j, 2] >= hi[i, 2])
            for a in range(3):
                for side, (s0, s1) in enumerate([(lo[i, a] - 8, lo[i, a]), (hi[i, a], hi[i, a] + 8)]):
                    slab_lo, slab_hi = lo[i].copy(), hi[i].copy()
                    slab_lo[a], slab_hi[a] = s0, s1
                    hit = all(min(slab_hi[d], hi[j, d]) > max(slab_lo[d], lo[j, d]) for d in range(3))
                    self_edge = i == j and a == 2 and side == 0 and lo[i, 2] == 0
                    assert prec.ab[i, a, side, j] == (hit or self_edge), (i, a, side, j)


def test_extract_precedence__mismatched_shapes_raise():
    with pytest.raises(ValueError, match="must both be"):
        extract_precedence(np.array([CUBE]), np.array([[0, 0, 0], [1, 1, 1]]))


def _sandwich():
    """Box 1 between 0 and 2 along x, 5 units from each; all on the floor."""
    return _scene([0, 0, 0], [15, 0, 0], [30, 0, 0])


def test_accessible_axes__sandwiched_box_cannot_be_grasped_along_x():
    acc = accessible_axes(_sandwich(), np.ones(3, dtype=bool))
    assert acc.tolist() == [[True, True, True], [False, True, True], [True, True, True]]


def test_accessible_axes__removing_a_neighbour_frees_the_blocked_axis():
    acc = accessible_axes(_sandwich(), np.array([False, True, True]))
    assert acc.tolist() == [[False, False, False], [True, True, True], [True, True, True]]


def test_accessible_axes__box_under_another_is_blocked_until_it_is_picked():
    prec = _scene([0, 0, 0], [5, 5, 10])
    assert accessible_axes(prec, ALL).tolist() == [[False, False, False], [True, True, True]]
    assert accessible_axes(prec, np.array([True, False])).tolist() == [[True, True, True],
                                                                       [False, False, False]]


def test_state_precedence__stacked_pair_values():
    p = state_precedence(_scene([0, 0, 0], [5, 5, 10]), ALL)
    assert p.shape == (12, 2, 2) and p.dtype == np.float32
    # Box 0: MB from 1 in every state; X and Y faces free; Z: bottom is permanent, so the top (blocked by 1).
    assert p[0:6, 0].tolist() == [[0, 1]] * 6
    assert p[0:6, 1].tolist() == [[0, 0]] * 4 + [[0, 1]] * 2
    # Box 1: free on top, nothing on it.
    assert not p[6:12].any()


def test_state_precedence__tie_between_sides_goes_to_side_0():
    p = state_precedence(_sandwich(), np.ones(3, dtype=bool))
    assert p[6:12, 1].tolist() == [[1, 0, 0]] * 2 + [[0, 0, 0]] * 4


def test_state_precedence__side_with_fewer_blockers_wins():
    # Box 1's positive x face is blocked by the stack of 2 and 3, its negative one only by 0.
    sizes = [CUBE, CUBE, [10, 10, 5], [10, 10, 5]]
    prec = _scene([0, 0, 0], [15, 0, 0], [30, 0, 0], [30, 0, 5], sizes=sizes)
    p = state_precedence(prec, np.ones(4, dtype=bool))
    assert p[6, 1].tolist() == [1, 0, 0, 0]
    # With 0 gone the x axis is free; the stack no longer matters.
    p = state_precedence(prec, np.array([False, True, True, True]))
    assert p[6, 1].tolist() == [0, 0, 0, 0]


def test_state_precedence__dead_blockers_have_zero_columns():
    p = state_precedence(_scene([0, 0, 0], [5, 5, 10]), np.array([True, False]))
    assert not p[0:6].any()


def test_edges__dead_boxes_drop_out_on_both_ends():
    assert edges(_sandwich(), np.array([True, False, True])) == [Edge("ZAB", 0, 0, 0), Edge("ZAB", 2, 2, 0)]
