"""Pick-and-place planning: a feasible plan, failures with reasons, the collision checker, the bench."""
import json

import numpy as np
import pinocchio as pin
import pytest

from tapnet_motion.bench import main as bench_main
from tapnet_motion.cell import translation
from tapnet_motion.collision import ARM_REACH_M, CollisionChecker, Obstacle
from tapnet_motion.planner import MotionPlanner, PickPlacePlan, PlanFailure, PlannerConfig, SceneBox

TARGET = SceneBox(0, translation(0.0, -0.5, 0.80), np.array([0.12, 0.10, 0.10]))
SLOT_CORNER, SLOT_EXTENT = np.array([0.10, 0.08, 0.0]), np.array([0.124, 0.104, 0.104])


@pytest.fixture(scope="module")
def planner():
    return MotionPlanner()


@pytest.fixture(scope="module")
def q_home(planner):
    return np.array(planner.layout.home_q)


def test_plan_pick_place__top_grasp_plan_is_at_rest_and_places_the_box(planner, q_home):
    plan = planner.plan_pick_place([TARGET], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    names = [seg.name for seg in plan.segments]
    assert names[0] == "approach" and names[-1] == "retreat"
    assert names.index("grasp") < names.index("transfer") < names.index("release")
    traj = plan.sample(500.0)
    np.testing.assert_allclose(traj.q[0], q_home, atol=1e-12)
    np.testing.assert_allclose(traj.qd[[0, -1]], 0.0, atol=1e-9)
    assert traj.t_s[-1] == pytest.approx(plan.duration_s)
    release = next(seg for seg in plan.segments if seg.name == "release")
    world_T_tcp = np.asarray(planner.layout.world_T_base) @ planner.kin.fk(release.q_start)
    np.testing.assert_allclose(world_T_tcp[:3, 3], plan.world_T_tool_place[:3, 3], atol=1e-4)
    container_p_box = plan.world_T_box_placed[:3, 3] - planner.layout.world_T_container[:3, 3]
    np.testing.assert_allclose(container_p_box[:2], SLOT_CORNER[:2] + SLOT_EXTENT[:2] / 2, atol=1e-12)


def test_plan_pick_place__box_missing_from_scene_fails(planner, q_home):
    result = planner.plan_pick_place([TARGET], 7, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert result == PlanFailure("box 7 not in scene")


def test_plan_pick_place__unreachable_pick_fails_with_ik_reason(planner, q_home):
    far = SceneBox(0, translation(1.4, 0.0, 0.80), np.array([0.1, 0.1, 0.1]))
    result = planner.plan_pick_place([far], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(result, PlanFailure)
    assert result.reason.startswith("no IK") and "out of reach" in result.reason


def test_plan_pick_place__slab_over_the_target_blocks_the_arm_at_the_pick_pose(planner, q_home):
    shelf = SceneBox(1, translation(0.0, -0.5, 1.05), np.array([0.30, 0.30, 0.02]))
    result = planner.plan_pick_place([TARGET, shelf], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(result, PlanFailure)
    assert result.reason.startswith("collision of") and "with box 1 at the pose (pick)" in result.reason
    assert result.at_pick   # whatever the slot


def test_check_line__batched_fk_matches_pinocchio_geometry(planner):
    checker = planner.checker
    geom_data = pin.GeometryData(checker.geom_model)
    q = np.random.default_rng(0).uniform(-3.0, 3.0, (5, 6))
    poses = checker.world_T_parts(q)
    for k in range(5):
        pin.forwardKinematics(planner.kin.model, planner.kin.data, q[k])
        pin.updateGeometryPlacements(planner.kin.model, planner.kin.data, checker.geom_model, geom_data)
        world_T_base = np.asarray(planner.layout.world_T_base)
        np.testing.assert_allclose(poses[k], [world_T_base @ m.homogeneous for m in geom_data.oMg], atol=1e-12)


def test_check_line__held_box_hits_wall_but_not_its_support(planner):
    checker: CollisionChecker = planner.checker
    q = np.array([-0.3, -1.6, 1.8, -1.77, -1.571, 0.0])
    base_T_tcp = planner.kin.fk(q)
    tcp_T_box = translation(0.0, 0.0, 0.05)
    world_T_box = np.asarray(planner.layout.world_T_base) @ base_T_tcp @ tcp_T_box
    support = Obstacle("support", translation(*(world_T_box[:3, 3] - [0, 0, 0.1])), np.array([0.3, 0.3, 0.1]))
    up = planner.kin.ik(base_T_tcp @ translation(0, 0, -0.1), q)  # tcp z points down: -z is up
    held = (tcp_T_box, np.array([0.1, 0.1, 0.1]))
    assert checker.check_line(q, up, [support], held, ignore_contacts_at=0.0) is None
    contact = checker.check_line(q, up, [support], held)
    assert contact is not None and contact.fraction == 0.0 and contact.parts == ("held box", "support")


def test_bench_main__writes_summary(tmp_path):
    out = tmp_path / "bench.json"
    bench_main(["--picks", "3", "--seed", "0", "--no-sim", "--out", str(out)])
    summary = json.loads(out.read_text())["summary"]
    assert summary["picks"] == 3
    assert 0.0 <= summary["success_rate"] <= 1.0
    assert set(summary) >= {"success_rate", "plan_ms_median", "cycle_s_median", "collisions"}


@pytest.mark.parametrize("cup_length_m", [0.15, 0.30])
def test_arm_reach__bounds_every_collision_part_beyond_each_joint(cup_length_m):
    planner = MotionPlanner(config=PlannerConfig.for_tool(cup_length_m))
    checker, kin = planner.checker, planner.kin
    assert checker.reach_m[0] == pytest.approx(ARM_REACH_M[0] + cup_length_m - 0.15)
    world_T_base = np.asarray(planner.layout.world_T_base)
    for q in np.random.default_rng(4).uniform(-np.pi, np.pi, (100, 6)):
        poses = checker.world_T_parts(q)[0]
        pin.forwardKinematics(kin.model, kin.data, q)
        for j in range(6):
            world_T_joint = world_T_base @ kin.data.oMi[j + 1].homogeneous
            axis, origin = world_T_joint[:3, 2], world_T_joint[:3, 3]
            for k in np.flatnonzero(checker._part_joint > j):
                r = poses[k, :3, :3] @ checker.local_centres[k] + poses[k, :3, 3] - origin
                assert np.linalg.norm(r - (r @ axis) * axis) + checker.radii[k] <= checker.reach_m[j]


def test_check_line__ignored_neighbour_is_not_a_collision_of_the_held_box(planner):
    checker: CollisionChecker = planner.checker
    q = np.array([-0.3, -1.6, 1.8, -1.77, -1.571, 0.0])
    base_T_tcp = planner.kin.fk(q)
    tcp_T_box = translation(0.0, 0.0, 0.05)
    held = (tcp_T_box, np.array([0.1, 0.1, 0.1]))
    world_T_box = np.asarray(planner.layout.world_T_base) @ base_T_tcp @ tcp_T_box
    beside = Obstacle("beside", translation(*(world_T_box[:3, 3] + [0.099, 0, 0])), np.array([0.1, 0.3, 0.3]))
    assert checker.held_contacts(q, [beside], held) == frozenset({"beside"})
    up = planner.kin.ik(base_T_tcp @ translation(0, 0, -0.1), q)
    assert checker.check_line(q, up, [beside], held, ignored=frozenset({"beside"})) is None
    assert checker.check_line(q, up, [beside], held).parts == ("held box", "beside")


def test_plan_pick_place__whole_chain_stays_on_one_ik_branch_and_rises_straight(planner, q_home):
    neighbour = SceneBox(1, translation(0.112, -0.5, 0.80), np.array([0.10, 0.10, 0.10]))
    plan = planner.plan_pick_place([TARGET, neighbour], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    after_approach = [seg for seg in plan.segments if seg.name != "approach"]
    assert len({planner.kin.branch(seg.q_end) for seg in after_approach}) == 1
    world_T_base = np.asarray(planner.layout.world_T_base)
    lift = [world_T_base @ planner.kin.fk(seg.q_end) for seg in plan.segments if seg.name in ("lift", "raise")]
    np.testing.assert_allclose([T[:2, 3] for T in lift], [plan.world_T_tool_pick[:2, 3]] * len(lift), atol=1e-6)
    assert lift[-1][2, 3] > plan.world_T_tool_pick[2, 3] + 0.1


def test_plan_pick_place__blocked_place_pose_is_reported_as_such(planner, q_home):
    # A flat box on the container floor against the wall nearest the robot: the forearm, reaching down
    # 0.19 m below the rim to hold it there, meets that wall on every branch.
    flat = SceneBox(0, translation(0.0, -0.5, 0.78), np.array([0.06, 0.06, 0.06]))
    result = planner.plan_pick_place([flat], 0, 4, 1, np.zeros(3), np.full(3, 0.064), q_home)
    assert isinstance(result, PlanFailure) and result.infeasible
    assert "at the pose (place)" in result.reason
    assert result.motion == "place" and not result.at_pick   # another slot may take it


@pytest.mark.parametrize("above_m", [0.005, 0.001])
def test_plan_pick_place__box_lying_over_the_target_is_an_infeasible_movement_block(planner, q_home, above_m):
    # Half over the target's +x edge, above its top (1 mm: the margins touch at the pick, and still count):
    # the tool reaches the face beside it, but the target cannot rise straight up.
    over = SceneBox(1, translation(0.09, -0.5, 0.87 + above_m), np.array([0.10, 0.10, 0.04]))
    result = planner.plan_pick_place([TARGET, over], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(result, PlanFailure) and result.infeasible
    assert "held box with box 1" in result.reason and ("(lift)" in result.reason or "(raise)" in result.reason)


@pytest.mark.parametrize("gap_m, escapes", [(0.001, False), (-0.0005, True)])
def test_plan_pick_place__box_against_a_source_wall_is_lifted_clear_of_it(planner, q_home, gap_m, escapes):
    # The source area's -y wall at y = -0.74. 1 mm off it the margins alone touch, and the lift slides by
    # straight up; leaning on it, straight up would drag the box up the 0.25 m wall, so the lift-off moves
    # it the smallest escape away from the wall (+y) and it rises from there.
    against = SceneBox(0, translation(0.0, -0.74 + 0.05 + gap_m, 0.80), np.array([0.12, 0.10, 0.10]))
    plan = planner.plan_pick_place([against], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    lift_off = next(seg for seg in plan.segments if seg.name == "lift")
    world_T_tcp = np.asarray(planner.layout.world_T_base) @ planner.kin.fk(lift_off.q_end)
    escape_m = planner.config.lift_escapes_m[0] if escapes else 0.0
    np.testing.assert_allclose(world_T_tcp[:3, 3] - plan.world_T_tool_pick[:3, 3],
                               [0.0, escape_m, planner.config.lift_off_m], atol=1e-6)


@pytest.mark.parametrize("over_y, bottom_z, blocks", [(-0.44, 0.93, True), (-0.39, 0.93, False),
                                                     (-0.44, 0.79, False)])
def test_overhanging__a_box_above_the_target_whose_top_view_covers_its_side(over_y, bottom_z, blocks):
    # The target spans y -0.55..-0.45; the other box overlaps it by 4 cm or stays 1 cm off it, seen from
    # above; its bottom above the target's centre (0.80) or below it (a neighbour leaning on it, no block).
    from tapnet_motion.plan_scene import PlanScene

    target = Obstacle("box 0", TARGET.world_T_box, TARGET.size_m)
    other = Obstacle("box 1", translation(0.0, over_y, bottom_z + 0.02), np.array([0.12, 0.10, 0.04]))
    scene = PlanScene([other], [other], target, target, target, 0.1)
    assert scene.overhanging(scene.over_target(), 0.004) == ("box 1" if blocks else None)


@pytest.mark.parametrize("offset_m, yaw_deg, depth_m, overlap", [(0.12, 0.0, 0.0, False), (0.09, 0.0, 0.004, True),
                                                                 (0.09, 0.0, 0.02, False), (0.11, 45.0, 0.0, False),
                                                                 (0.07, 45.0, 0.0, True)])
def test_top_views_overlap__oriented_boxes_seen_from_above(offset_m, yaw_deg, depth_m, overlap):
    # 10 cm cubes; the second moved along x (level) or along the diagonal and turned 45 degrees, where
    # their axis-aligned bounding boxes overlap at 11 cm but the boxes are 3.5 cm apart.
    from tapnet_motion.plan_scene import top_views_overlap

    yaw = np.radians(yaw_deg)
    world_T_b = translation(offset_m, offset_m if yaw_deg else 0.0, 0.0)
    world_T_b[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    a = Obstacle("a", np.eye(4), np.full(3, 0.1))
    assert top_views_overlap(a, Obstacle("b", world_T_b, np.full(3, 0.1)), depth_m) is overlap


@pytest.mark.parametrize("overlap_m", [0.0005, 0.0015])
def test_plan_pick_place__box_wedged_against_a_wall_slides_straight_up_it(planner, q_home, overlap_m):
    # Flush with the source area's -y wall (y = -0.74) and with a taller neighbour on its +y side, each
    # overlapping it by overlap_m at detected sizes: within slide_depth_m (1 mm) of both, no escape moves
    # it away from either, so it rises straight up along them. Deeper, the neighbour is perception's error
    # (two boxes cannot overlap): cut back clear of the box, it leaves room to lift the box off the wall.
    y = -0.74 + 0.05 - overlap_m
    wedged = SceneBox(0, translation(0.0, y, 0.80), np.array([0.12, 0.10, 0.10]))
    neighbour = SceneBox(1, translation(0.0, y + 0.10 - overlap_m, 0.85), np.array([0.12, 0.10, 0.20]))
    plan = planner.plan_pick_place([wedged, neighbour], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    lift_off = next(seg for seg in plan.segments if seg.name == "lift")
    world_T_tcp = np.asarray(planner.layout.world_T_base) @ planner.kin.fk(lift_off.q_end)
    moved = world_T_tcp[:3, 3] - plan.world_T_tool_pick[:3, 3]
    if overlap_m < planner.config.slide_depth_m:
        np.testing.assert_allclose(moved, [0.0, 0.0, planner.config.lift_off_m], atol=1e-6)
    else:
        assert moved[1] > 0.0005 and moved[2] == pytest.approx(planner.config.lift_off_m, abs=1e-6)


@pytest.mark.parametrize("shift_m", [0.0, 0.01])
def test_plan_pick_place__lift_escapes_a_neighbour_leaning_on_the_side(planner, q_home, shift_m):
    # A slab tilted 30 degrees whose upper edge reaches over the target's +x side. Touching the target it
    # leans on it; 1 cm off, it only overhangs, and the straight lift meets it. Either way the lift-off
    # moves the box away from it (-x), from under it (the slab's bottom lies below the target's centre:
    # no movement block).
    tilt = np.radians(-30.0)
    leaning = translation(0.06 + 0.05 + 0.004 + shift_m, -0.5, 0.80)
    leaning[:3, :3] = [[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]]
    plan = planner.plan_pick_place([TARGET, SceneBox(1, leaning, np.array([0.04, 0.10, 0.20]))], 0, 4, 1,
                                   SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    lift_off = next(seg for seg in plan.segments if seg.name == "lift")
    world_T_tcp = np.asarray(planner.layout.world_T_base) @ planner.kin.fk(lift_off.q_end)
    assert world_T_tcp[0, 3] < plan.world_T_tool_pick[0, 3] - 0.001


@pytest.mark.parametrize("beyond_tip_m, hits", [(0.015, True), (0.021, False)])
def test_check_line__tool_reaches_to_the_cup_tip(planner, beyond_tip_m, hits):
    # A 4 cm cube centred this far beyond the TCP along the tool axis: 5 mm into the cup, or 1 mm clear of it.
    q = np.array([-0.3, -1.6, 1.8, -1.77, -1.571, 0.0])
    world_T_tcp = np.asarray(planner.layout.world_T_base) @ planner.kin.fk(q)
    cube = Obstacle("cube", world_T_tcp @ translation(0.0, 0.0, beyond_tip_m), np.full(3, 0.04))
    contact = planner.checker.check_line(q, q, [cube])
    assert (contact is not None and contact.parts == ("tool", "cube")) if hits else contact is None


def test_folded__arm_rises_to_its_home_shape_at_the_same_bearing_with_the_tool_still_down(planner, q_home):
    # The top grasp of the target: folding keeps the pan and the last two wrists, so the tool still points
    # down, high above the pick (upper arm up, forearm level).
    plan = planner.plan_pick_place([TARGET], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    q_pick = next(seg for seg in plan.segments if seg.name == "grasp").q_end
    folded = planner._folded(q_pick)
    np.testing.assert_array_equal(folded[[0, 4, 5]], q_pick[[0, 4, 5]])
    base_T_pick, base_T_folded = planner.kin.fk(q_pick), planner.kin.fk(folded)
    np.testing.assert_allclose(base_T_folded[:3, 2], base_T_pick[:3, 2], atol=1e-4)  # home_q to 4 decimals
    assert base_T_folded[2, 3] > base_T_pick[2, 3] + 0.2


def test_highest_ik__rises_to_within_its_tolerance_of_the_arm_s_reach(planner, q_home):
    # Straight above the target the arm reaches some height below 2 m: the bisection returns a
    # configuration at most 5 mm below the first height without IK.
    from tapnet_motion.kinematics import IkFailure
    from tapnet_motion.planner import _highest_ik

    ik = lambda world_T, seed: planner.kin.ik(planner.base_T_world @ world_T, seed)
    world_T_pick = plan_pick_tool(planner, q_home)
    q = _highest_ik(ik, world_T_pick, world_T_pick[2, 3], 2.0, q_home)
    assert not isinstance(q, IkFailure)
    reached = (np.asarray(planner.layout.world_T_base) @ planner.kin.fk(q))[2, 3]
    higher = world_T_pick.copy()
    higher[2, 3] = reached + 0.005
    assert isinstance(ik(higher, q), IkFailure)
    assert reached > world_T_pick[2, 3] + 0.2


def plan_pick_tool(planner, q_home) -> np.ndarray:
    """The TCP pose of the target's top grasp, world frame."""
    return planner.plan_pick_place([TARGET], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home).world_T_tool_pick


@pytest.mark.parametrize("tilt_deg, leans", [(-30.0, True), (0.0, False)])
def test_leaning_over__a_slab_whose_upper_edge_reaches_over_the_target_s_top(tilt_deg, leans):
    # The slab stands on the target's +x side: tilted 30 degrees its upper edge reaches 1.3 cm over the
    # target's top (its lowest point is beside the target, below its centre: not over_target); upright,
    # 2 mm off, nothing of it is over the target.
    from tapnet_motion.plan_scene import PlanScene

    tilt = np.radians(tilt_deg)
    world_T_slab = translation(0.06 + 0.05 + 0.004 if tilt_deg else 0.06 + 0.02 + 0.002, -0.5, 0.80)
    world_T_slab[:3, :3] = [[np.cos(tilt), 0, np.sin(tilt)], [0, 1, 0], [-np.sin(tilt), 0, np.cos(tilt)]]
    target = Obstacle("box 0", TARGET.world_T_box, TARGET.size_m)
    slab = Obstacle("box 1", world_T_slab, np.array([0.04, 0.10, 0.20]))
    scene = PlanScene([slab], [slab], target, target, target, 0.1)
    assert "box 1" not in scene.over_target()
    assert scene.leaning_over(0.001) == ("box 1" if leans else None)


@pytest.mark.parametrize("tilt_deg, gap_m, rests", [(22.0, 0.0, True), (0.0, 0.0, False), (22.0, 0.005, False)])
def test_resting_on__a_box_lying_on_a_tilted_target_s_upper_side(tilt_deg, gap_m, rests):
    # A 4 cm slab face to face with the target's +y side, both turned tilt_deg about x: tilted 22 degrees
    # the slab lies on that side (contact normal rising 0.37) without being over the target (its bottom is
    # below the target's centre); upright it only stands beside it; 5 mm off it touches nothing.
    from tapnet_motion.plan_scene import PlanScene

    tilt = np.radians(tilt_deg)
    R = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    world_T_target = translation(0.0, -0.5, 0.80)
    world_T_target[:3, :3] = R
    world_T_slab = world_T_target.copy()
    world_T_slab[:3, 3] += R[:, 1] * (0.05 + 0.02 + gap_m)
    target = Obstacle("box 0", world_T_target, np.array([0.12, 0.10, 0.10]))
    slab = Obstacle("box 1", world_T_slab, np.array([0.10, 0.04, 0.10]))
    scene = PlanScene([slab], [slab], target, target, target, 0.1)
    assert "box 1" not in scene.over_target()
    assert scene.resting_on(0.001, PlannerConfig().support_normal_z) == ("box 1" if rests else None)


@pytest.mark.parametrize("neighbour_gap_m, escape_m", [(0.003, 0.001), (0.006, 0.001)])
def test_plan_pick_place__box_between_a_wall_it_leans_on_and_a_near_neighbour_escapes_towards_the_wider_gap(
        planner, q_home, neighbour_gap_m, escape_m):
    # Leaning on the source area's -y wall (0.5 mm into it at detected sizes) with a taller neighbour
    # 3 mm or 6 mm off its +y side. At 3 mm the enlarged sizes touch both sides, whose pushes would
    # cancel; weighed by their gaps the wall's wins, and the lift-off moves 1 mm towards the neighbour.
    y = -0.74 + 0.05 - 0.0005
    wedged = SceneBox(0, translation(0.0, y, 0.80), np.array([0.12, 0.10, 0.10]))
    neighbour = SceneBox(1, translation(0.0, y + 0.10 + neighbour_gap_m, 0.85), np.array([0.12, 0.10, 0.20]))
    plan = planner.plan_pick_place([wedged, neighbour], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    lift_off = next(seg for seg in plan.segments if seg.name == "lift")
    world_T_tcp = np.asarray(planner.layout.world_T_base) @ planner.kin.fk(lift_off.q_end)
    np.testing.assert_allclose(world_T_tcp[:3, 3] - plan.world_T_tool_pick[:3, 3],
                               [0.0, escape_m, planner.config.lift_off_m], atol=1e-6)


def test_plan_pick_place__arm_at_rest_within_the_size_margin_of_a_box_leaves_it(planner, q_home):
    # A 10 cm box 1 mm from the arm at home (beside the upper arm, on its +x side): at enlarged sizes the
    # start itself collides, at detected sizes it is free, and the approach leaves without touching it.
    from tapnet_motion.collision import _transform
    import coal

    upper_arm = planner.checker.names.index("upper_arm_link_0")
    world_T_part = planner.checker.world_T_parts(q_home)[0]
    centre = world_T_part[upper_arm, :3, :3] @ planner.checker.local_centres[upper_arm] + world_T_part[upper_arm, :3, 3]
    size = np.full(3, 0.10)

    def gap(offset_x):
        tf = _transform(translation(*(centre + [offset_x, 0.0, 0.0])))
        return min(planner.checker._distance(shape, _transform(world_T), coal.Box(*size), tf)
                   for shape, world_T in zip(planner.checker.shapes, world_T_part))

    lo, hi = 0.0, 0.5  # bisect to the offset where the box is 1 mm from the nearest arm part
    for _ in range(40):
        lo, hi = ((lo + hi) / 2, hi) if gap((lo + hi) / 2) < 0.001 else (lo, (lo + hi) / 2)
    beside = SceneBox(1, translation(*(centre + [hi, 0.0, 0.0])), size)
    enlarged = Obstacle("box 1", beside.world_T_box, size + planner.config.grasp.size_margin_m)
    assert planner.checker.check_path(np.array([q_home, q_home]), [enlarged]) is not None
    plan = planner.plan_pick_place([TARGET, beside], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    detected = Obstacle("box 1", beside.world_T_box, size)
    assert planner.checker.check_path(plan.sample(50.0).q, [detected]) is None


def test_touching__within_a_distance(planner):
    a = Obstacle("a", np.eye(4), np.full(3, 0.1))
    others = [Obstacle(f"{gap}", translation(0.1 + gap, 0.0, 0.0), np.full(3, 0.1)) for gap in (-0.001, 0.001, 0.003)]
    assert planner.checker.touching(a, others) == frozenset({"-0.001"})
    assert planner.checker.touching(a, others, within_m=0.002) == frozenset({"-0.001", "0.001"})


def test_plan_pick_place__box_lowered_into_a_corner_slot_with_only_the_size_margin_to_spare(planner, q_home):
    # the slot is the box plus the planner's size margin, against walls -x and -y: the held box, inflated by
    # that margin, touches both walls all the way down, and slides down them checked at its detected size
    plan = planner.plan_pick_place([TARGET], 0, 4, 1, np.zeros(3), SLOT_EXTENT, q_home)
    assert isinstance(plan, PickPlacePlan), plan
    container_p_box = plan.world_T_box_placed[:3, 3] - planner.layout.world_T_container[:3, 3]
    np.testing.assert_allclose(container_p_box[:2], SLOT_EXTENT[:2] / 2, atol=1e-12)


def test_pick_failure__top_face_taken_faces_looking_away_or_down_not(planner, q_home):
    far = SceneBox(0, translation(0.0, -0.62, 0.84), np.array([0.16, 0.20, 0.18]))
    assert planner.pick_failure([far], 0, 2, 1, q_home) is None
    down = planner.pick_failure([far], 0, 2, -1, q_home)
    assert down.infeasible and "faces down" in down.reason
    away = planner.pick_failure([far], 0, 1, -1, q_home)   # the face looking away from the arm
    assert away.infeasible and away.reason.startswith("no IK for the pick pose") and "out of reach" in away.reason
    assert away.at_pick
    assert planner.pick_failure([far], 3, 2, 1, q_home) == PlanFailure("box 3 not in scene")


def test_pick_failure__agrees_with_a_whole_plan_into_an_empty_container(planner, q_home):
    size = np.array([0.16, 0.20, 0.18])
    agree, taken = 0, 0
    for x in (-0.2, 0.2):
        for y in (-0.6, -0.45, -0.3):
            box = SceneBox(0, translation(x, y, 0.75 + size[2] / 2), size)
            for axis in range(3):
                u, v = (i for i in range(3) if i != axis)
                for side in (1, -1):
                    pick = planner.pick_failure([box], 0, axis, side, q_home)
                    plan = planner.plan_pick_place([box], 0, 2 * axis, side, np.zeros(3),
                                                   size[[u, v, axis]] + 0.004, q_home)
                    agree += (pick is None) == isinstance(plan, PickPlacePlan)
                    taken += pick is None
    assert agree == 36 and 6 <= taken < 36   # every top face, and not every face


def test_cleared_of__a_neighbour_perceived_into_the_target_is_cut_back_by_the_least_it_takes():
    from tapnet_motion.collision import box_contact
    from tapnet_motion.plan_scene import cleared_of

    target = Obstacle("box 1", translation(0.03, -0.6, 0.985), np.array([0.2, 0.23, 0.18]))
    neighbour = Obstacle("box 0", translation(0.2, -0.6, 1.02), np.array([0.22, 0.25, 0.04]))  # 4 cm into it
    cut = cleared_of(neighbour, target, 0.001, 0.006)
    np.testing.assert_allclose(cut.size_m, [0.174, 0.25, 0.04])   # its -x face back beyond the target's +x
    assert cut.world_T_box[0, 3] == pytest.approx(0.223)
    assert box_contact(cut, target)[0] == pytest.approx(0.006, abs=1e-6)
    apart = Obstacle("box 2", translation(0.3, -0.6, 1.02), np.array([0.2, 0.2, 0.04]))
    assert cleared_of(apart, target, 0.001, 0.006) is apart
    assert cleared_of(neighbour, target, 0.05, 0.006) is neighbour    # within the allowed depth


def test_plan_pick_place__a_neighbour_perceived_into_the_target_does_not_stop_its_lift(planner, q_home, monkeypatch):
    # the target re-measured while held, taller than perceived: the perceived neighbour beside it, whose
    # near side the target hid, now reaches 2 cm into it
    target = SceneBox(0, translation(0.0, -0.5, 0.84), np.array([0.20, 0.20, 0.18]))
    neighbour = SceneBox(1, translation(0.18, -0.5, 0.88), np.array([0.20, 0.20, 0.04]))
    slot = (np.zeros(3), np.array([0.204, 0.204, 0.184]))
    assert isinstance(planner.plan_pick_place([target, neighbour], 0, 4, 1, *slot, q_home), PickPlacePlan)
    import tapnet_motion.planner as planner_module
    monkeypatch.setattr(planner_module, "cleared_of", lambda ob, target, depth_m, gap_m: ob)
    kept = planner.plan_pick_place([target, neighbour], 0, 4, 1, *slot, q_home)
    assert isinstance(kept, PlanFailure) and "with box 1" in kept.reason


def test_plan_pick_place__boxes_packed_in_the_container_are_obstacles(planner, q_home):
    """A packed box beside the slot is lowered past; one in the slot blocks the place."""
    units = 0.004
    corner, extent = np.round(SLOT_CORNER / units), np.round(SLOT_EXTENT / units)
    beside = planner.layout.packed_obstacles([(0, corner + [extent[0], 0, 0], [30, 30, 60])], units)
    plan = planner.plan_pick_place([TARGET], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home, beside)
    assert isinstance(plan, PickPlacePlan), plan
    in_slot = planner.layout.packed_obstacles([(3, corner, [30, 30, 20])], units)
    result = planner.plan_pick_place([TARGET], 0, 4, 1, SLOT_CORNER, SLOT_EXTENT, q_home, in_slot)
    assert isinstance(result, PlanFailure) and "packed box 3" in result.reason, result
