"""Re-measuring a held box from a bottom-up view."""
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_perception.held_box import measure_held_box
from tapnet_perception.synthetic_rgbd import SyntheticBox, render

K = np.array([[600, 0, 319.5], [0, 600, 239.5], [0, 0, 1.0]])


WORLD_T_TIP = np.eye(4)
"""Cup tip at 1.2 m gripping a box from above (grasp axis world -z)."""
WORLD_T_TIP[:3, :3] = Rotation.from_euler("x", 180, degrees=True).as_matrix()
WORLD_T_TIP[:3, 3] = [0.0, 0.0, 1.2]


def _measured_from_below(size, world_T_box):
    """The held-box measurement of a box at ``world_T_box`` on the tip, seen by a camera 0.8 m below it
    looking up (OpenCV z forward = world +z)."""
    world_T_camera = np.eye(4)
    world_T_camera[:3, 3] = [0.0, 0.0, 0.4]
    frame = render([SyntheticBox(size, world_T_box)], K, world_T_camera, support_z=-10.0)
    return measure_held_box(frame, WORLD_T_TIP)


def test_measure_held_box__bottom_up_view_gives_all_three_extents():
    # gripping the top of a 0.24 x 0.16 x 0.11 box
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = Rotation.from_euler("z", 20, degrees=True).as_matrix()
    world_T_box[:3, 3] = [0.01, -0.02, 1.2 - 0.055]
    measured = _measured_from_below((0.24, 0.16, 0.11), world_T_box)
    assert measured.status == "ok"
    np.testing.assert_allclose(measured.size, [0.24, 0.16, 0.11], atol=0.002)
    np.testing.assert_allclose(measured.world_T_box[:3, 3], world_T_box[:3, 3], atol=0.002)


def test_measure_held_box__a_box_held_tilted_on_the_cup_is_measured_whole():
    # a cup put on a face whose perceived normal was 6 degrees off holds the box tilted by that much:
    # its far face spans 21 mm along the grasp axis, and a band perpendicular to the axis saw a strip of it
    tilt = Rotation.from_euler("zy", [20, 6], degrees=True).as_matrix()
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = tilt
    world_T_box[:3, 3] = [0.0, 0.0, 1.2] - tilt @ [0.03, 0.0, 0.10]  # gripped 3 cm off the face centre
    measured = _measured_from_below((0.20, 0.18, 0.20), world_T_box)
    assert measured.status == "ok"
    np.testing.assert_allclose(measured.size, [0.20, 0.18, 0.20], atol=0.003)
    np.testing.assert_allclose(measured.world_T_box[:3, 3], world_T_box[:3, 3], atol=0.003)
    assert abs(measured.world_T_box[:3, 2] @ world_T_box[:3, 2]) > np.cos(np.radians(1.0))
