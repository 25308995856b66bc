"""The collision check: its broad phase may add candidates, never drops a pair that touches; its cell is the simulator's."""
import coal
import numpy as np
import pybullet as p
import pytest
from scipy.spatial.transform import Rotation

from tapnet_motion.broadphase import candidates
from tapnet_motion.cell import CellLayout
from tapnet_motion.collision import Obstacle
from tapnet_motion.planner import MotionPlanner
from tapnet_sim.cell import Cell
from tapnet_sim.config import SimConfig
from tapnet_sim.workspace import motion_layout_params


@pytest.fixture(scope="module")
def checker():
    return MotionPlanner().checker


def _distance(shape_a, world_T_a, shape_b, world_T_b) -> float:
    result = coal.DistanceResult()
    coal.distance(shape_a, coal.Transform3s(world_T_a[:3, :3], world_T_a[:3, 3]), shape_b,
                  coal.Transform3s(world_T_b[:3, :3], world_T_b[:3, 3]), coal.DistanceRequest(), result)
    return result.min_distance


def _random_boxes(rng, count: int, centre, spread_m: float) -> list[Obstacle]:
    out = []
    for i in range(count):
        world_T = np.eye(4)
        world_T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        world_T[:3, 3] = np.asarray(centre) + rng.uniform(-spread_m, spread_m, 3)
        out.append(Obstacle(f"box {i}", world_T, rng.uniform(0.02, 0.3, 3)))
    return out


def test_overlaps__flags_every_part_and_box_that_coal_finds_touching(checker):
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    poses = checker.world_T_parts(q)
    boxes = _random_boxes(rng, 60, checker.world_T_base[:3, 3], 0.8)
    allowed = np.ones((len(checker.names), len(boxes)), dtype=bool)
    ks, ps, others, starts = candidates(
        poses, checker.local_centres, checker.local_halves, allowed, np.stack([b.world_T_box[:3, :3] for b in boxes]),
        np.stack([b.world_T_box[:3, 3] for b in boxes]), np.stack([b.size_m / 2 for b in boxes]), checker.self_pairs[:0])
    near = set(zip(ks.tolist(), ps.tolist(), others.tolist()))
    groups = np.split(np.column_stack([ps, others, ks]), starts[1:])
    assert all(len({(p, o) for p, o, _ in g}) == 1 and np.all(np.diff(g[:, 2]) > 0) for g in groups)
    touching = 0
    for k in range(len(q)):
        for p, shape in enumerate(checker.shapes):
            for o, box in enumerate(boxes):
                if _distance(shape, poses[k, p], coal.Box(*box.size_m), box.world_T_box) <= 0.0:
                    touching += 1
                    assert (k, p, o) in near, (k, checker.names[p], o)
    assert touching > 100  # the test is not vacuous
    assert len(near) < 3 * touching  # ... nor is the broad phase: the boxes are tight


def test_overlaps__flags_every_self_pair_that_coal_finds_touching(checker):
    q = np.random.default_rng(1).uniform(-2 * np.pi, 2 * np.pi, (3000, 6))
    poses = checker.world_T_parts(q)
    allowed = np.zeros((len(checker.names), 0), dtype=bool)
    ks, ps, others, _ = candidates(poses, checker.local_centres, checker.local_halves, allowed, np.zeros((0, 3, 3)),
                                   np.zeros((0, 3)), np.zeros((0, 3)), checker.self_pairs)
    near_self = set(zip(ks.tolist(), (-1 - others).tolist()))
    touching = 0
    for k in range(len(q)):
        for i, (a, b) in enumerate(checker.self_pairs):
            if _distance(checker.shapes[a], poses[k, a], checker.shapes[b], poses[k, b]) <= 0.0:
                touching += 1
                assert (k, i) in near_self, (k, checker.names[a], checker.names[b])
    assert touching > 20


@pytest.mark.parametrize("gap_m, hit", [(0.0005, False), (-0.0005, True)])
def test_check_path__held_box_beside_a_tilted_box_is_found_within_a_millimetre(checker, gap_m, hit):
    q = np.array([-0.3, -1.6, 1.8, -1.77, -1.571, 0.0])
    tcp_T_box = np.eye(4)
    tcp_T_box[2, 3] = 0.05
    held = (tcp_T_box, np.array([0.1, 0.1, 0.1]))
    world_T_held = checker.world_T_parts(q)[0, -1] @ checker.tool_T_tcp @ tcp_T_box
    # A box turned 45 degrees about the held box's z, its edge pointing at the held box's +x face.
    world_T_box = world_T_held.copy()
    c = np.sqrt(0.5)
    world_T_box[:3, :3] = world_T_held[:3, :3] @ np.array([[c, -c, 0], [c, c, 0], [0, 0, 1]])
    world_T_box[:3, 3] += world_T_held[:3, 0] * (0.05 + 0.1 / c + gap_m)
    contact = checker.check_line(q, q, [Obstacle("tilted", world_T_box, np.array([0.2, 0.2, 0.1]))], held)
    assert (contact.parts == ("held box", "tilted")) if hit else contact is None, contact


def test_check_line__the_pedestal_reaches_the_base_as_the_simulators_does():
    # a pick of a box close to the base (motion bench seed 3, scene 5): the forearm folded down past the
    # base meets the pedestal's top edge; a pedestal 1 cm short let the plan press it in with 1 kN
    folded = np.array([4.0722, -0.3845, 2.7123, -3.8987, -1.5708, 0.0])
    config = SimConfig()
    layout = CellLayout(**motion_layout_params(config))
    contact = MotionPlanner(layout).checker.check_line(folded, folded, layout.obstacles())
    assert contact is not None and contact.parts == ("forearm_link_0", "pedestal")
    with Cell(config, prefer_egl=False) as cell:
        cell.robot.reset(folded)
        points = p.getClosestPoints(cell.robot.body, cell.scene.pedestal, 0.0, physicsClientId=cell.client)
        assert "forearm_link" in {cell.robot.link_names[c[3]] for c in points}
