"""Scoring perception against ground truth: free tops from the segmentation, matching by the seen top, edges by kind."""
import numpy as np

from tapnet_perception import perception_scoring as scoring
from tapnet_perception.synthetic_rgbd import top_down_camera

TABLE_Z = 0.75
K, WORLD_T_CAMERA = top_down_camera((0.0, 0.0), TABLE_Z + 1.0)


def box_pose(x, y, z) -> np.ndarray:
    world_T_box = np.eye(4)
    world_T_box[:3, 3] = [x, y, z]
    return world_T_box


def test_match__a_wrong_hidden_height_does_not_move_the_match_to_the_box_below():
    sizes = np.array([[0.3, 0.3, 0.1], [0.2, 0.2, 0.1]])
    poses = np.array([box_pose(0, 0, TABLE_Z + 0.05), box_pose(0, 0, TABLE_Z + 0.15)])
    seen_top = [[0.0, 0.0, TABLE_Z + 0.2]]  # the upper box's top, its cuboid estimated down to the table
    assert scoring.match(sizes, poses, seen_top, [[0.0, 0.0, 1.0]]).tolist() == [1]
    assert scoring.match(sizes, poses, [[0.5, 0.0, TABLE_Z + 0.2]], [[0.0, 0.0, 1.0]]).tolist() == [-1]


def test_free_tops__a_top_partly_covered_in_the_segmentation_is_not_free():
    sizes = np.array([[0.2, 0.2, 0.1]])
    poses = np.array([box_pose(0, 0, TABLE_Z + 0.05)])
    ids = np.full((480, 640), -1, np.int32)
    ids[240 - 70:240 + 70, 320 - 70:320 + 70] = 0  # the 0.2 m top spans 133 px from 0.9 m at f = 600 px
    covered = ids.copy()
    covered[240 - 70:240 - 20, :] = 1  # another box lies over a third of it
    assert scoring.free_tops(sizes, poses, ids, K, WORLD_T_CAMERA).tolist() == [True]
    assert scoring.free_tops(sizes, poses, covered, K, WORLD_T_CAMERA).tolist() == [False]


def test_precedence_counts__a_box_under_another_seen_too_short_is_scored_by_kind():
    # A 0.2 m box on a 0.3 m box; perception puts the lower one's bottom 5 cm above the table.
    sizes = np.array([[0.3, 0.3, 0.1], [0.2, 0.2, 0.1]])
    poses = np.array([box_pose(0, 0, TABLE_Z + 0.05), box_pose(0, 0, TABLE_Z + 0.15)])
    short = sizes.copy()
    short[0, 2] = 0.05
    short_poses = poses.copy()
    short_poses[0, 2, 3] = TABLE_Z + 0.075
    both = np.array([True, True])
    exact = scoring.precedence_counts(sizes, poses, sizes, poses, np.array([0, 1]), TABLE_Z, both)
    # MB 1 -> 0, ZAB 1 -> 0 on 0's top and 0 -> 1 on 1's bottom, the floor self-edge of 0.
    assert exact == {"MB": [1, 0, 0], "XAB": [0, 0, 0], "YAB": [0, 0, 0], "ZAB": [2, 0, 0], "self": [1, 0, 0]}
    wrong = scoring.precedence_counts(sizes, poses, short, short_poses, np.array([0, 1]), TABLE_Z, both)
    assert wrong["self"] == [0, 0, 1]  # the lower box no longer stands on the table
    assert wrong["MB"] == [1, 0, 0] and wrong["ZAB"] == [2, 0, 0]
