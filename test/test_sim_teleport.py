"""The teleport shortcut's bookkeeping: which simulator box a plan's suction cup takes, and where it goes."""
import numpy as np

from tapnet_sim.cell import Cell
from tapnet_sim.nodes import teleport


def box_pose(x, y, z, yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    pose[:3, 3] = [x, y, z]
    return pose


def test_teleport_target__the_true_bottom_lands_on_the_planned_bottom():
    sim = box_pose(0.0, 0.0, 0.1)
    perceived = box_pose(0.0, 0.0, 0.02)
    placed = box_pose(1.0, 0.5, 0.18)
    target = teleport.teleport_target(sim, perceived, placed, np.array([0.2, 0.2, 0.2]),
                                      np.array([0.2, 0.2, 0.36]), clearance_m=0.0)
    assert np.isclose(target[2, 3] - 0.1, 0.18 - 0.18)
    np.testing.assert_allclose(target[:2, 3], [1.0, 0.5])


def tip_pose(position, approach):
    """A suction tip at ``position`` whose z (into the face) is ``approach``."""
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    x = np.cross([0.0, 1.0, 0.0], z) if abs(z[1]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x / np.linalg.norm(x), np.cross(z, x / np.linalg.norm(x)), z])
    pose[:3, 3] = position
    return pose


def test_first_contact__the_cup_meets_what_is_there_not_what_the_plan_thought_was_there():
    """Box 1 (0.08 m tall) stands on box 0 (0.16 m), both on the table at z 0.75."""
    with Cell(prefer_egl=False) as cell:
        cell.scene.add_boxes_layout(np.array([[50, 50, 40], [30, 30, 20], [20, 20, 20]]),
                                    np.array([[0, 0, 0], [10, 10, 40], [70, 0, 0]]))
        truth, bodies = cell.scene.boxes(), cell.scene.box_bodies
        top = truth[1].world_T_box[:3, 3] + [0.0, 0.0, 0.04]
        down = [0.0, 0.0, -1.0]
        # a top perceived 3 cm too high (or low): the cup meets box 1 that far past (or before) the plan
        for error in (0.03, -0.03):
            body, offset = cell.scene.first_contact(tip_pose(top + [0, 0, error], down), teleport.CUP_LOOKOUT_M)
            assert body == bodies[1] and np.isclose(offset, error, atol=2e-3)
        # beside box 1, on box 0's top: box 0, though nothing there was planned as box 0
        beside = truth[0].world_T_box[:3, 3] + [0.08, 0.08, 0.08]
        assert cell.scene.first_contact(tip_pose(beside, down), teleport.CUP_LOOKOUT_M)[0] == bodies[0]
        # from the side, along -x onto box 0's +x face (box 2 is 8 cm further along x)
        side = truth[0].world_T_box[:3, 3] + [0.1, 0.0, 0.0]
        assert cell.scene.first_contact(tip_pose(side, [-1.0, 0.0, 0.0]), teleport.CUP_LOOKOUT_M)[0] == bodies[0]
        # over the gap between box 0 and box 2, 5 cm above the table: the table, 5 cm beyond the contact
        gap = [(truth[0].world_T_box[0, 3] + truth[2].world_T_box[0, 3]) / 2, truth[2].world_T_box[1, 3], 0.8]
        body, offset = cell.scene.first_contact(tip_pose(gap, down), teleport.CUP_LOOKOUT_M)
        assert cell.scene.box_id_of_body(body) == -1 and np.isclose(offset, 0.05, atol=2e-3)
        # high above the cell: nothing
        assert cell.scene.first_contact(tip_pose(top + [0, 0, 2.0], down), teleport.CUP_LOOKOUT_M)[0] == -1


def test_park__a_shipped_box_beyond_the_floor_stays_put_and_lets_the_scene_settle():
    with Cell(prefer_egl=False) as cell:
        box = cell.scene.spawn_box(np.array([40, 40, 30]), box_pose(0.0, -0.5, 0.9))
        teleport.park(cell.client, cell.scene.box_bodies[box], 30)   # x 9 m: beyond the 10 m floor's edge
        report = cell.scene.settle()
        assert report.settled and report.sim_time_s < 0.1
        np.testing.assert_allclose(cell.scene.world_T_box(box)[:3, 3], teleport.storage_pose(30)[:3, 3], atol=1e-6)


def test_lowered__a_box_overlapping_a_neighbour_stops_on_its_top_and_nothing_flies():
    with Cell(prefer_egl=False) as cell:
        container = cell.scene.containers[0]
        floor = container.world_T_grid[:3, 3]
        x, y = floor[0] + 0.1, floor[1] + 0.1
        resting = cell.scene.spawn_box(np.array([40, 40, 30]), box_pose(x, y, floor[2] + 0.06))  # 0.16 x 0.16 x 0.12
        cell.scene.settle()
        top = cell.scene.world_T_box(resting)[2, 3] + 0.06
        moved = cell.scene.spawn_box(np.array([40, 40, 30]), box_pose(x, y + 0.5, floor[2] + 0.06))
        body = cell.scene.box_bodies[moved]
        # a millimetre into the neighbour: pushed aside, put where planned
        slight = box_pose(x + 0.159, y, floor[2] + 0.061)
        pose, met, depth = teleport.lowered(cell.client, body, slight)
        np.testing.assert_allclose(pose, slight)
        assert met == cell.scene.box_bodies[resting] and 0.0005 < depth < 0.0015
        # 2 cm into it: stops where its bottom meets the neighbour's top (into it by at most the push)
        deep = box_pose(x + 0.14, y, floor[2] + 0.061)
        stopped, met, depth = teleport.lowered(cell.client, body, deep)
        assert met == cell.scene.box_bodies[resting] and np.isclose(depth, 0.02, atol=0.001)
        np.testing.assert_allclose(stopped[:2], deep[:2])
        assert top - teleport.PLACE_PUSH_M - 0.001 <= stopped[2, 3] - 0.06 <= top
        np.testing.assert_allclose(cell.scene.world_T_box(moved), stopped, atol=1e-6)
        cell.scene.settle()
        assert all(container.contains(cell.scene.world_T_box(i)[:3, 3]) for i in (resting, moved))


def test_in_the_way_and_lying_on__a_box_on_the_top_or_in_a_face_access_volume_blocks_a_touching_side_does_not():
    """Box 1 lies on box 0; box 2 stands 8 cm beyond box 0's +x face, box 3 8 mm beyond box 2's +x face, and
    box 4 touches box 2's +y side (all on the table)."""
    with Cell(prefer_egl=False) as cell:
        cell.scene.add_boxes_layout(np.array([[50, 50, 40], [30, 30, 20], [20, 20, 20], [10, 20, 20], [20, 10, 20]]),
                                    np.array([[0, 0, 0], [10, 10, 40], [70, 0, 0], [92, 0, 0], [70, 20, 0]]))
        way = lambda box, outward: cell.scene.in_the_way(box, outward, teleport.ACCESS_DEPTH_M,  # noqa: E731
                                                          teleport.ACCESS_TOLERANCE_M)
        assert way(0, [0, 0, 1]) == [1]
        assert way(0, [1, 0, 0]) == [] and way(2, [-1, 0, 0]) == []
        assert way(2, [1, 0, 0]) == [3]
        assert way(2, [0, 1, 0]) == [4] and way(2, [0, 0, 1]) == [] and way(4, [0, 0, 1]) == []
        assert way(1, [0, 0, 1]) == [] and way(1, [0, 0, -1]) == [0]
        assert [cell.scene.lying_on(box) for box in range(5)] == [[1], [], [], [], []]
