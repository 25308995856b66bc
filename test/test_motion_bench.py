"""The planner in the simulated cell: one layout for both, nothing executed after a failed plan, the bench."""
import json

import numpy as np
import pytest

from tapnet_motion import bench
from tapnet_motion.bench import (REST_CHECK_S, REST_MOVE_M, ContainerMap, _wait_for_rest, main as bench_main,
                                 pick_and_place, rests_in_slot)
from tapnet_motion.cell import CellLayout
from tapnet_motion.planner import MotionPlanner, PlanFailure, PlannerConfig, SceneBox
from tapnet_sim.cell import Cell
from tapnet_sim.config import SimConfig
from tapnet_sim.workspace import motion_layout_params

SLOT_CORNER, SLOT_EXTENT = np.array([0.10, 0.08, 0.0]), np.array([0.164, 0.124, 0.084])


def test_layout__sim_parameters_give_the_default_cell_layout():
    assert CellLayout(**motion_layout_params(SimConfig())) == CellLayout()


@pytest.fixture(scope="module")
def cell_and_planner():
    config = SimConfig()
    with Cell(config, prefer_egl=False) as cell:
        cell.scene.add_boxes_layout(np.array([[40, 30, 20]]), np.array([[50, 50, 0]]))
        planner = MotionPlanner(CellLayout(**motion_layout_params(config)),
                                PlannerConfig.for_tool(config.robot.cup_length_m))
        yield cell, planner


def truth(cell):
    return [SceneBox(b.box_id, b.world_T_box, b.size_m) for b in cell.scene.boxes()]


@pytest.mark.parametrize("case, reason", [("missing box", "box 7 not in scene"),
                                          ("unreachable", "out of reach"),
                                          ("start beyond joint limits", "outside the joint limits")])
def test_pick_and_place__failed_plan_executes_nothing_and_the_arm_stays_put(cell_and_planner, case, reason):
    cell, planner = cell_and_planner
    boxes, box_id = truth(cell), 0
    if case == "missing box":
        box_id = 7
    elif case == "unreachable":
        far = boxes[0].world_T_box.copy()
        far[:3, 3] = (0.0, -1.3, 0.77)
        boxes = [SceneBox(0, far, boxes[0].size_m)]
    else:
        planner = MotionPlanner(planner.layout, planner.config)
        cell.robot.reset(np.array([0.0, -1.57, 4.0, 0.0, 0.0, 0.0]))  # elbow past its +-180 degree limit
    q_before, box_before = cell.robot.q(), cell.scene.world_T_box(0)
    plan, _, _, collisions, held = pick_and_place(cell, planner, boxes, box_id, 4, 1, SLOT_CORNER, SLOT_EXTENT)
    assert isinstance(plan, PlanFailure) and reason in plan.reason
    assert collisions == [] and not held and not cell.suction.holding
    np.testing.assert_array_equal(cell.robot.q(), q_before)
    np.testing.assert_array_equal(cell.scene.world_T_box(0), box_before)
    cell.robot.reset(np.array(cell.config.robot.home_q_rad))


def test_bench_main__sim_mode_executes_and_writes_placement_figures(tmp_path):
    out = tmp_path / "bench.json"
    bench_main(["--picks", "2", "--seed", "0", "--out", str(out)])
    report = json.loads(out.read_text())
    summary = report["summary"]
    assert summary["mode"] == "executed in simulation" and summary["picks"] == 2
    assert set(summary) >= {"success_rate", "placement_err_mm_p95", "placement_err_deg_p95", "plan_ms_median",
                            "cycle_s_median", "collisions"}
    assert [r["pick"] for r in report["picks"]] == [0, 1]
    assert all(r["outcome"] in {"success", "infeasible", "no plan", "collision", "not held", "beyond tolerance"}
               for r in report["picks"])


def test_wait_for_rest__reads_the_scene_only_once_a_sliding_box_has_stopped():
    import pybullet as p

    with Cell(SimConfig(), prefer_egl=False) as cell:
        cell.scene.add_boxes_layout(np.array([[40, 30, 20]]), np.array([[50, 50, 0]]))
        p.resetBaseVelocity(cell.scene.box_bodies[0], [0.4, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cell.client)
        _wait_for_rest(cell)
        before = cell.scene.world_T_box(0)[:3, 3]
        cell.scene.step(REST_CHECK_S)
        assert np.linalg.norm(cell.scene.world_T_box(0)[:3, 3] - before) <= REST_MOVE_M


@pytest.mark.parametrize("pillar_cells, expected_z", [(10, None), (80, 0.3)])
def test_dbl_slot__needs_support_under_most_of_the_footprint(pillar_cells, expected_z):
    container_map = ContainerMap(CellLayout())
    heights = np.full((100, 100), 0.2)
    heights[:pillar_cells, :pillar_cells] = 0.3  # a pillar the box would rest on: 1 % or 64 % of its footprint
    slots = container_map.dbl_slots(heights, np.array([98, 98]), 0.05)
    assert (len(slots) == 0) if expected_z is None else slots[0, 2] == pytest.approx(expected_z)


def test_dbl_slot__needs_support_on_every_side_of_the_centre():
    container_map = ContainerMap(CellLayout())
    heights = np.full((100, 100), 0.3)
    heights[51:, 51:] = 0.2  # a support under 3 of the 4 quadrants, the centre cell included: 75 %
    assert len(container_map.dbl_slots(heights, np.array([98, 98]), 0.05)) == 0
    heights[60:, 60:] = 0.3  # a support in the last quadrant too
    assert container_map.dbl_slots(heights, np.array([98, 98]), 0.05)[0, 2] == pytest.approx(0.3)


def test_dbl_slots__lowest_first_then_far_side_then_left():
    container_map = ContainerMap(CellLayout())
    heights = np.full((100, 100), 0.1)
    heights[:, :40] = 0.0  # a low floor on the near side: every slot there comes before those on the step
    slots = container_map.dbl_slots(heights, np.array([20, 20]), 0.05)
    assert np.all(np.diff(slots[:, 2]) >= 0) and slots[0, 2] == 0.0
    floor = slots[slots[:, 2] == 0.0]
    assert floor[0, 1] == floor[:, 1].max() and floor[0, 0] == floor[floor[:, 1] == floor[0, 1], 0].min()


@pytest.mark.parametrize("tilt_deg, spread_m", [(0.0, 0.0), (5.0, 0.08 * np.sin(np.radians(5.0)))])
def test_heights__a_tilted_box_tops_its_cells_with_its_slope(tilt_deg, spread_m):
    # A 8 cm cube on the container floor: level, every cell under its top face is at 8 cm; tilted about y,
    # the cells under its top face span the face's rise (7 mm at 5 degrees), not its bounding box's top.
    layout = CellLayout()
    t = np.radians(tilt_deg)
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = [[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]]
    world_T_box[:3, 3] = np.array(layout.container_min_corner) + [0.2, 0.2, 0.04]
    heights = ContainerMap(layout).heights([SceneBox(0, world_T_box, np.full(3, 0.08))])
    under_face = heights[45:55, 45:55]  # the middle 4 cm of the face, clear of its edges and the gap around
    assert under_face.max() - under_face.min() == pytest.approx(spread_m / 2, abs=0.0015)


def _box_on_a_support(cell, layout):
    """A 16 x 12 x 8 cm support on the container floor, centred 0.2 m into it along x and y; the 16 x 16
    x 8 cm box 1 beside it in the source area. Returns the packed ids and box 1."""
    cell.scene.add_boxes_layout(np.array([[40, 30, 20], [40, 40, 20]]), np.array([[10, 10, 0], [70, 10, 0]]))
    support = np.array(layout.world_T_container, dtype=float)
    support[:3, 3] += [0.2, 0.2, 0.04]
    cell.scene.move_box(0, support)
    cell.scene.settle()
    return set(cell.scene.container_contents()[0]), truth(cell)[1]


def _slot_over_the_support(planner, box, shift_x_m):
    """The slot (corner, extent) on the support's top whose centre lies ``shift_x_m`` from the support's
    centre along x (its edge is 8 cm out), for packing state 4 (local Z up, not turned)."""
    extent = np.asarray(box.size_m) + planner.config.grasp.size_margin_m
    return np.array([0.2 - extent[0] / 2 + shift_x_m, 0.2 - extent[1] / 2, 0.08]), extent


@pytest.mark.parametrize("shift_x_m, rests", [(0.0, True), (0.12, False)])
def test_rests_in_slot__a_box_over_its_support_s_edge_tips_and_the_trial_leaves_no_trace(shift_x_m, rests):
    # The box set on the support's top, centred over it or with its centre 4 cm beyond its edge (the
    # height map's rule alone does not judge the second: it sees only the top under the slot).
    config = SimConfig()
    layout = CellLayout(**motion_layout_params(config))
    planner = MotionPlanner(layout, PlannerConfig.for_tool(config.robot.cup_length_m))
    with Cell(config, prefer_egl=False) as cell:
        packed, box = _box_on_a_support(cell, layout)
        assert packed == {0}
        before = [cell.scene.world_T_box(i) for i in range(2)]
        corner, extent = _slot_over_the_support(planner, box, shift_x_m)
        assert rests_in_slot(cell, planner, box, 4, 1, corner, extent, packed) is rests
        for i in range(2):
            np.testing.assert_allclose(cell.scene.world_T_box(i), before[i], atol=1e-9)


@pytest.mark.parametrize("nudge_m, rests", [(0.0, True), (bench.SLOT_NUDGE_M, False)])
def test_rests_in_slot__a_box_that_stands_only_at_the_exact_spot_is_refused(monkeypatch, nudge_m, rests):
    # The box's centre 3 mm inside the support's edge: it stands let go exactly there (it tips from 1-2 mm
    # beyond the edge on), but not let go 5 mm off towards the edge, so the nudged trial refuses the slot.
    config = SimConfig()
    layout = CellLayout(**motion_layout_params(config))
    planner = MotionPlanner(layout, PlannerConfig.for_tool(config.robot.cup_length_m))
    monkeypatch.setattr(bench, "SLOT_NUDGE_M", nudge_m)
    with Cell(config, prefer_egl=False) as cell:
        packed, box = _box_on_a_support(cell, layout)
        corner, extent = _slot_over_the_support(planner, box, 0.08 - 0.003)
        assert rests_in_slot(cell, planner, box, 4, 1, corner, extent, packed) is rests
