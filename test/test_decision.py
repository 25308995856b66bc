"""The policy node's decision helpers: perceived sizes in grid units with the arm's clearance; for a re-measured
box, which states it may take, and its blocked faces carried into its measured frame."""
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_perception.precedence import Precedence
from tapnet_policy import decision


def test_sizes_in_units__round_up_past_perception_noise_and_add_the_clearance():
    sizes = np.array([[0.204, 0.2042, 0.2046]])  # 51 units, within the tolerance of it, past it
    assert decision.sizes_in_units(sizes, 0.004).tolist() == [[51, 51, 52]]
    # 4 mm of room: one unit more each (a box of exactly 51 units gets a slot of 52)
    assert decision.sizes_in_units(sizes, 0.004, clearance_m=0.004).tolist() == [[52, 52, 53]]
    assert decision.sizes_in_units(np.array([[0.001, 0.0, 0.5]]), 0.004).tolist() == [[1, 1, 125]]


def test_state_filter__held_box_keeps_its_grasp_unless_a_regrasp_is_allowed():
    faces = np.zeros((2, 3, 2), bool)
    faces[0, 0, 1] = True   # box 0: only its +X face is free
    faces[1, :, 1] = True
    held = decision.state_filter(faces, np.zeros((2, 3), bool), held=0).reshape(2, 6)
    assert held[0].tolist() == [False, False, False, False, True, True] and not held[1].any()
    regrasp = decision.state_filter(faces, np.zeros((2, 3), bool), held=0, any_grasp=True).reshape(2, 6)
    assert regrasp[0].tolist() == [True, True, False, False, False, False] and not regrasp[1].any()


def test_state_filter__an_excluded_grasp_axis_removes_its_two_states_only():
    faces = np.ones((2, 3, 2), bool)
    excluded = np.zeros((2, 3), bool)
    excluded[0, 2] = True  # box 0 may not be taken by its Z faces (a plan of that grasp failed)
    excluded[1] = True     # box 1 not at all
    ok = decision.state_filter(faces, excluded, held=None).reshape(2, 6)
    assert ok[0].tolist() == [True, True, True, True, False, False] and not ok[1].any()
    faces[0, 0] = False    # and +-X blocked: only Y is left for a regrasp
    regrasp = decision.state_filter(faces, excluded, held=0, any_grasp=True).reshape(2, 6)
    assert regrasp[0].tolist() == [False, False, True, True, False, False]


def test_matching_axes__each_axis_to_its_parallel_one_in_the_other_fit():
    perceived, measured = np.eye(4), np.eye(4)
    measured[:3, :3] = Rotation.from_euler("y", -90, degrees=True).as_matrix()  # X along +Z, Z along -X
    assert decision.matching_axes(measured, perceived).tolist() == [2, 1, 0]
    turned = np.eye(4)
    turned[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()  # X along +Y, Y along -X
    assert decision.matching_axes(turned, perceived).tolist() == [1, 0, 2]


def test_in_measured_frame__blocked_faces_follow_the_permuted_and_flipped_axes():
    n = 2
    ab = np.zeros((n, 3, 2, n), bool)
    ab[0, 0, 0, 1] = True  # box 1 blocks box 0's -X face (perceived frame)
    ab[0, 2, 0, 0] = True  # box 0's bottom (-Z) is its own blocker: it rests on the floor
    prec = Precedence(mb=np.zeros((n, n), bool), ab=ab)
    perceived = np.eye(4)
    measured = np.eye(4)
    # measured frame: local X along perceived +Z, local Z along perceived -X (a rotation about Y by -90 deg)
    measured[:3, :3] = Rotation.from_euler("y", -90, degrees=True).as_matrix()
    np.testing.assert_allclose(measured[:3, [0, 2]], [[0, -1], [0, 0], [1, 0]], atol=1e-12)
    moved = decision.in_measured_frame(prec, 0, perceived, measured)
    # (axis, side, blocker): perceived -X (blocked by 1) is measured +Z; perceived -Z (the floor) is measured -X
    assert np.argwhere(moved.ab[0]).tolist() == [[0, 0, 0], [2, 1, 1]]
    assert (moved.ab[1] == prec.ab[1]).all() and (moved.mb == prec.mb).all()


def test_graspable_faces__a_face_that_looks_into_the_source_wall_is_not():
    area = decision.SourceArea(min_xy=(-0.35, -0.74), max_xy=(0.35, -0.18), wall_top_z=1.0)
    pose = np.eye(4)
    pose[:3, 3] = [0.3, -0.46, 0.85]  # 0.2 m cube, its +X face 1 cm from the +X wall: no room for the cup
    prec = Precedence(mb=np.zeros((1, 1), bool), ab=np.zeros((1, 3, 2, 1), bool))
    faces = decision.graspable_faces(prec, pose[None], np.array([[0.2, 0.2, 0.2]]), area)
    assert faces[0].tolist() == [[True, False], [True, True], [False, True]]  # the bottom faces down
    pose[2, 3] = 1.1  # the same face above the wall tops: the cup comes over the wall
    assert decision.graspable_faces(prec, pose[None], np.array([[0.2, 0.2, 0.2]]), area)[0, 0, 1]
