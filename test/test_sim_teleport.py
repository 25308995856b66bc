"""The teleport shortcut's bookkeeping: which simulator box a perceived one is, and where it goes."""
import numpy as np

from tapnet_sim.nodes import teleport


def box_pose(x, y, z, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    pose[:3, 3] = [x, y, z]
    return pose


def test_nearest_box__a_perceived_box_too_tall_below_still_matches_its_box_by_the_top():
    """Two boxes side by side, 0.2 m tall; the perceived one's unseen bottom was put 0.16 m too low, so
    its centre sits 0.08 m below the true one: it must still be box 1, not nobody."""
    sizes = [np.array([0.2, 0.2, 0.2])] * 2
    truth = [box_pose(0.0, 0.0, 0.1), box_pose(0.25, 0.0, 0.1, yaw=0.3)]
    tops = np.array([teleport.top_centre(pose, size) for pose, size in zip(truth, sizes)])
    perceived_size = np.array([0.2, 0.2, 0.36])
    perceived = box_pose(0.25, 0.0, 0.2 - 0.18, yaw=0.3)
    assert np.linalg.norm(perceived[:3, 3] - truth[1][:3, 3]) > teleport.MATCH_RADIUS_M
    assert teleport.nearest_box(tops, [0, 1], teleport.top_centre(perceived, perceived_size)) == 1
    assert teleport.nearest_box(tops, [0], teleport.top_centre(perceived, perceived_size)) == -1


def test_top_centre__of_a_box_lying_on_its_side_uses_the_upward_extent():
    lying = np.eye(4)
    lying[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # local Y points up
    lying[:3, 3] = [0.1, 0.2, 0.05]
    np.testing.assert_allclose(teleport.top_centre(lying, [0.3, 0.1, 0.2]), [0.1, 0.2, 0.1])


def test_teleport_target__the_true_bottom_lands_on_the_planned_bottom():
    sim = box_pose(0.0, 0.0, 0.1)
    perceived = box_pose(0.0, 0.0, 0.02)
    placed = box_pose(1.0, 0.5, 0.18)
    target = teleport.teleport_target(sim, perceived, placed, np.array([0.2, 0.2, 0.2]),
                                      np.array([0.2, 0.2, 0.36]), clearance_m=0.0)
    assert np.isclose(target[2, 3] - 0.1, 0.18 - 0.18)
    np.testing.assert_allclose(target[:2, 3], [1.0, 0.5])
