"""The policy node's decision helpers for a re-measured box: which states it may take, and its blocked faces
carried into its measured frame."""
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_perception.precedence import Precedence
from tapnet_policy import decision


def test_state_filter__held_box_keeps_its_grasp_unless_a_regrasp_is_allowed():
    faces = np.zeros((2, 3, 2), bool)
    faces[0, 0, 1] = True   # box 0: only its +X face is free
    faces[1, :, 1] = True
    held = decision.state_filter(faces, np.zeros(2, bool), held=0).reshape(2, 6)
    assert held[0].tolist() == [False, False, False, False, True, True] and not held[1].any()
    regrasp = decision.state_filter(faces, np.zeros(2, bool), held=0, any_grasp=True).reshape(2, 6)
    assert regrasp[0].tolist() == [True, True, False, False, False, False] and not regrasp[1].any()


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
