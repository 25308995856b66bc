"""Precedence of oriented boxes: MB from top-view overlap, access blocks from gripper-access volumes."""
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_perception.oriented_precedence import extract_oriented_precedence
from tapnet_perception.precedence import Edge, accessible_axes, edges

TABLE_Z = 0.75


def pose(xyz, yaw_deg=0.0):
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    world_T_box[:3, 3] = xyz
    return world_T_box


def test_oriented_precedence__rotated_box_on_top_gives_mb():
    sizes = np.array([[0.2, 0.2, 0.1], [0.1, 0.1, 0.1]])
    poses = np.array([pose((0, 0, TABLE_Z + 0.05), 10), pose((0.08, 0.0, TABLE_Z + 0.15), 45)])
    prec = extract_oriented_precedence(sizes, poses, TABLE_Z)
    assert prec.mb.tolist() == [[False, True], [False, False]]
    assert prec.ab[0, 2, 1, 1] and prec.ab[1, 2, 0, 0]  # 1 covers 0's top; 0 is under 1's bottom
    assert prec.ab[0, 2, 0, 0] and not prec.ab[1, 2, 0, 1]  # only 0 stands on the table
    assert accessible_axes(prec, np.ones(2, bool)).tolist() == [[False] * 3, [True] * 3]  # 1's top is free


def test_oriented_precedence__side_by_side_closer_than_clearance_blocks_facing_sides():
    # Two 0.1 m cubes yawed 30 degrees, 0.02 m apart along their common local X axis (< 0.04 m clearance).
    direction = Rotation.from_euler("z", 30, degrees=True).as_matrix()[:, 0]
    centres = [np.array([0, 0, TABLE_Z + 0.05]), np.array([0, 0, TABLE_Z + 0.05]) + 0.12 * direction]
    prec = extract_oriented_precedence(np.full((2, 3), 0.1), np.array([pose(c, 30) for c in centres]), TABLE_Z)
    assert not prec.mb.any()
    assert [e for e in edges(prec, np.ones(2, bool)) if e.kind != "ZAB"] == [Edge("XAB", 1, 0, 1), Edge("XAB", 0, 1, 0)]


def test_oriented_precedence__side_by_side_farther_than_clearance_blocks_nothing():
    centres = [(0, 0, TABLE_Z + 0.05), (0, 0.15, TABLE_Z + 0.05)]
    prec = extract_oriented_precedence(np.full((2, 3), 0.1), np.array([pose(c) for c in centres]), TABLE_Z)
    assert edges(prec, np.ones(2, bool)) == [Edge("ZAB", 0, 0, 0), Edge("ZAB", 1, 1, 0)]


def test_oriented_precedence__touching_neighbour_along_y_blocks_yab_only():
    centres = [(0, 0, TABLE_Z + 0.05), (0, 0.1, TABLE_Z + 0.05)]
    prec = extract_oriented_precedence(np.full((2, 3), 0.1), np.array([pose(c) for c in centres]), TABLE_Z)
    assert [e for e in edges(prec, np.ones(2, bool)) if e.kind != "ZAB"] == [Edge("YAB", 1, 0, 1), Edge("YAB", 0, 1, 0)]


def test_oriented_precedence__two_boxes_cutting_into_each_other_do_not_both_lie_on_the_other():
    # Perceived plates crossing like an X in side view (estimated extents can cut into each other): where
    # their top views overlap each is above the other somewhere; the one lying higher over the other wins.
    sizes = np.array([[0.3, 0.2, 0.02], [0.2, 0.2, 0.02]])
    poses = np.array([pose((0.0, 0.0, 0.9)), pose((0.04, 0.0, 0.9))])
    poses[0, :3, :3] = Rotation.from_euler("y", -15, degrees=True).as_matrix()  # rises towards +x
    poses[1, :3, :3] = Rotation.from_euler("y", 15, degrees=True).as_matrix()  # rises towards -x
    prec = extract_oriented_precedence(sizes, poses, TABLE_Z)
    # they cross at x = 0.02; over 1's length, 0 rises 0.12 m past it towards +x, 1 only 0.08 m towards -x
    assert prec.mb.tolist() == [[False, False], [True, False]]


def test_oriented_precedence__boxes_standing_nearly_upright_still_lie_on_each_other():
    # The true poses of the simulator's settled boxes (episode 16 of the cell benchmark): box 1, on its side,
    # rests squarely on box 0; both are upright to within a few microradians, so each top corner projects a
    # few hundredths of a millimetre from the bottom corner under it. Those slivers once hid the overlap.
    sizes = np.array([[0.208, 0.196, 0.172], [0.236, 0.156, 0.196]])
    poses = np.array([pose((0.245, -0.51, 0.836), 1.0), pose((0.213, -0.495, 0.999), 0.8)])
    poses[0, :3, :3] = poses[0, :3, :3] @ Rotation.from_euler("xy", [1e-4, -1e-4]).as_matrix()
    poses[1, :3, :3] = poses[1, :3, :3] @ Rotation.from_euler("x", 90, degrees=True).as_matrix() @ \
        Rotation.from_euler("y", 1e-4).as_matrix()
    prec = extract_oriented_precedence(sizes, poses, TABLE_Z)
    assert prec.mb.tolist() == [[False, True], [False, False]]


def test_oriented_precedence__a_guessed_extent_poking_into_a_higher_box_side_does_not_lie_on_it():
    # Perceived in a cell scene: box 0, tilted, guessed 0.40 m tall, pokes a few millimetres into the side of
    # box 1 (measured, lying higher) near box 0's top; the old rule made 0 lie on 1, and 1 was never free.
    sizes = np.array([[0.261, 0.246, 0.403], [0.242, 0.199, 0.155]])
    poses = np.array([pose((-0.218, -0.526, 0.977)), pose((-0.22, -0.253, 1.187))])
    poses[0, :3, :3] = Rotation.from_euler("xyz", [-0.6, -13.4, -89.1], degrees=True).as_matrix()
    poses[1, :3, :3] = Rotation.from_euler("xyz", [-177.4, 0.2, -180.0], degrees=True).as_matrix()
    prec = extract_oriented_precedence(sizes, poses, TABLE_Z)
    assert not prec.mb.any()
    assert prec.ab[0, :, :, 1].any()  # box 1 still stands in one of box 0's access volumes
