"""The cell's geometry for re-measuring a picked box: tip on the top face, pose back in the pile, which
boxes to measure when nothing else can be packed."""
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_policy import held_measure


def pose(position, rotation=np.eye(3)):
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, position
    return out


def test_top_tip_pose__sits_on_the_upward_face_pointing_down_whatever_axis_is_up():
    lying = Rotation.from_euler("x", -90, degrees=True).as_matrix()  # local Y points down, Z along +y
    box = pose([0.1, 0.2, 0.5], lying)
    tip = held_measure.top_tip_pose(box, [0.3, 0.2, 0.1])
    np.testing.assert_allclose(tip[:3, 3], [0.1, 0.2, 0.6])  # half of the 0.2 m Y extent above the centre
    np.testing.assert_allclose(tip[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)
    assert np.isclose(np.linalg.det(tip[:3, :3]), 1.0)


def test_picked_pose__carries_the_held_measurement_back_to_the_pick_rigidly():
    tip_pick = pose([0.2, -0.4, 1.0], Rotation.from_euler("xz", [180, 30], degrees=True).as_matrix())
    tip_held = pose([3.0, 0.0, 1.5], np.diag([1.0, -1.0, -1.0]))
    box_held = pose([3.01, 0.0, 1.4], np.diag([1.0, -1.0, -1.0]))  # 0.1 m below the tip, 1 cm aside
    box = held_measure.picked_pose(tip_pick, tip_held, box_held)
    np.testing.assert_allclose(np.linalg.inv(tip_pick) @ box, np.linalg.inv(tip_held) @ box_held, atol=1e-12)
    np.testing.assert_allclose(box[2, 3], 0.9, atol=1e-12)  # below the tip, as it hangs at the station


def test_worth_measuring__uncertain_uncovered_boxes_that_could_fit_highest_first():
    container = [0.4, 0.4, 0.4]
    ids = [0, 1, 2, 3, 4, 5]
    sizes = [[0.2, 0.2, 0.45], [0.2, 0.2, 0.5], [0.2, 0.2, 0.3], [0.2, 0.2, 0.6], [0.5, 0.2, 0.2], [0.5, 0.2, 0.1]]
    poses = [pose([0, 0, 1.0]), pose([0.3, 0, 1.2]), pose([0, 0.3, 1.0]), pose([0.3, 0.3, 1.0]), pose([0, 0, 0.2]),
             pose([0.6, 0, 1.0])]
    uncertain = [[0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, 0], [0, 0, 1]]
    mb = [(1, 3)]  # box 1 lies on box 3
    # 3 is covered, 4 has no uncertain extent, 5 is 0.5 m long for sure: 1, 0 and 2 (which fits an empty
    # container as perceived, but may be too tall for the room left in a part-filled one), highest top first
    assert held_measure.worth_measuring(ids, sizes, poses, uncertain, mb, container, skip=set()) == [1, 0, 2]
    assert held_measure.worth_measuring(ids, sizes, poses, uncertain, mb, container, skip={1}) == [0, 2]
    assert held_measure.worth_measuring(ids, sizes, poses, uncertain, mb, container, skip=set(),
                                        covered_too=True) == [1, 3, 0, 2]
