"""Boxes measured held and left where they lie replace the detections that show their tops."""
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_perception.measured_boxes import matches, with_measurements

TABLE_Z = 0.75
YAW = Rotation.from_euler("z", 20, degrees=True).as_matrix()


def pose(position, rotation=YAW):
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, position
    return out


# A 0.2 x 0.16 x 0.12 m box resting on a 0.1 m box, measured held: its top at 0.97 m.
MEASURED_SIZE = np.array([0.2, 0.16, 0.12])
MEASURED_POSE = pose([0.1, -0.4, TABLE_Z + 0.1 + 0.06])


def guessed_down_to_the_table(size_xy, shift_along_x=0.0, uncertain_x=False):
    """Its detection from above: the seen top (``size_xy``, centre moved along the box's x), the height
    guessed down to the table."""
    height = 0.22
    centre = MEASURED_POSE[:3, 3] + YAW[:, 0] * shift_along_x
    centre[2] = TABLE_Z + height / 2
    return [size_xy[0], size_xy[1], height], pose(centre), [uncertain_x, False, True]


def test_a_detection_of_the_measured_top_takes_the_measured_size_and_pose_even_partly_hidden():
    whole = guessed_down_to_the_table([0.2, 0.16])
    part = guessed_down_to_the_table([0.14, 0.16], shift_along_x=0.03)  # 6 cm of the top under a neighbour
    for size, world_T_box, uncertain in (whole, part):
        sizes, poses, unsure, source = with_measurements([size], [world_T_box], [uncertain], [MEASURED_SIZE],
                                                         [MEASURED_POSE])
        assert source.tolist() == [0]
        np.testing.assert_allclose(sizes[0], MEASURED_SIZE)
        np.testing.assert_allclose(poses[0], MEASURED_POSE)
        assert not unsure.any()


def test_a_measured_box_lying_turned_still_matches_its_detection():
    lying = YAW @ Rotation.from_euler("x", 90, degrees=True).as_matrix()  # local y points up
    measured_size, measured_pose = np.array([0.2, 0.12, 0.16]), pose(MEASURED_POSE[:3, 3], lying)
    size, world_T_box, uncertain = guessed_down_to_the_table([0.2, 0.16])
    assert matches(size, world_T_box, uncertain, measured_size, measured_pose)


def test_boxes_that_are_not_the_measured_one_keep_their_detection():
    shoved = guessed_down_to_the_table([0.2, 0.16], shift_along_x=0.04)  # a neighbour's pick pushed it 4 cm
    merged = guessed_down_to_the_table([0.3, 0.16], shift_along_x=0.05)  # a detection over it and a neighbour
    size, world_T_box, uncertain = guessed_down_to_the_table([0.2, 0.16])
    lower = (size, world_T_box @ pose([0, 0, -0.03], np.eye(3)), uncertain)  # its top 3 cm lower
    turned = (size, pose(world_T_box[:3, 3], Rotation.from_euler("z", 35, degrees=True).as_matrix()), uncertain)
    beside = (size, world_T_box @ pose([0.0, 0.2, 0.0], np.eye(3)), uncertain)
    for size, world_T_box, uncertain in (shoved, merged, lower, turned, beside):
        assert not matches(size, world_T_box, uncertain, MEASURED_SIZE, MEASURED_POSE)
    sizes, poses, unsure, source = with_measurements(*zip(shoved, merged, beside), [MEASURED_SIZE], [MEASURED_POSE])
    assert source.tolist() == [-1, -1, -1]
    np.testing.assert_allclose(sizes[0], shoved[0])
    assert unsure[:, 2].all()


def test_an_uncertain_side_is_held_to_the_measured_top_by_its_centre_only():
    # The side under the neighbour was completed too far (a guess, flagged): still the measured box.
    size, world_T_box, uncertain = guessed_down_to_the_table([0.26, 0.16], shift_along_x=0.02, uncertain_x=True)
    assert matches(size, world_T_box, uncertain, MEASURED_SIZE, MEASURED_POSE)
    uncertain = [False, False, True]
    assert not matches(size, world_T_box, uncertain, MEASURED_SIZE, MEASURED_POSE)


def test_each_measured_box_replaces_one_detection_the_nearest():
    near = guessed_down_to_the_table([0.16, 0.16], shift_along_x=0.005)
    far = guessed_down_to_the_table([0.16, 0.16], shift_along_x=-0.018)  # a duplicate of the same top
    sizes, poses, unsure, source = with_measurements(*zip(far, near), [MEASURED_SIZE], [MEASURED_POSE])
    assert source.tolist() == [-1, 0]
    assert unsure[0, 2] and not unsure[1].any()
