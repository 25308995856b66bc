"""Collision check of joint-space segments against a scene of oriented boxes, with the held box.

Geometry: the UR5e's own collision meshes from the airo-models URDF (loaded by Pinocchio, each replaced
by its convex hull so coal runs GJK instead of a mesh BVH), a cylinder for the suction tool from the
flange to the cup's tip (the TCP), as the simulated tool is, and the held box rigidly on the TCP. The tip
touches only the grasped face, and the planner models that face where it was detected, below the size
margin the TCP stops on (``plan_scene.cup_side_trimmed``). The scene is oriented boxes only: table, the
container's floor and walls, the source boxes and those already packed.

Sampling: segments are phase-synchronised, so each one is the straight joint line ``q0 + f (q1 - q0)``
whatever its timing. It is checked at fractions ``f`` close enough that no point of the arm or the held
box moves more than ``check_step_m`` between checks (bound: ``sum_j |dq_j| * reach_j``, ``reach_j`` the
farthest point beyond joint ``j`` from its axis, ``ARM_REACH_M`` plus the held box's diagonal). Between checks
nothing is proven; obstacle sizes already carry the grasp's size margin.

Speed: the broad phase (``broadphase.py``, numba) bounds every part by an oriented box and runs over all
samples of a path at once; coal's narrow phase only runs on (sample, part, obstacle) triples whose boxes
overlap, and skips along each pair by conservative advancement.
"""
from __future__ import annotations

import bisect
import os
from dataclasses import dataclass, field

import coal
import numpy as np
import pinocchio as pin

from .broadphase import candidates, part_poses
from .kinematics import Ur5eKinematics

ARM_REACH_M = np.array([1.1, 1.1, 0.75, 0.4, 0.3, 0.1])
"""Upper bound on the distance of any point of the arm and a ``ARM_REACH_TOOL_M`` tool beyond joint ``j``
from that joint's axis, metres. A longer tool adds its extra length to every joint's bound
(``CollisionChecker.reach_m``); a held box adds its diagonal (its points lie within that of the TCP)."""
ARM_REACH_TOOL_M = 0.15
"""Tool length (flange to TCP) that ``ARM_REACH_M`` was measured with, metres."""

# Pairs of robot parts that can touch each other; adjacent links always touch through their joint.
_SELF_PAIRS = (("tool", "base_link_inertia_0"), ("tool", "shoulder_link_0"), ("tool", "upper_arm_link_0"),
               ("wrist_2_link_0", "base_link_inertia_0"), ("wrist_2_link_0", "shoulder_link_0"),
               ("wrist_3_link_0", "shoulder_link_0"), ("wrist_3_link_0", "upper_arm_link_0"),
               ("forearm_link_0", "base_link_inertia_0"))
_HELD_PAIRS = ("base_link_inertia_0", "shoulder_link_0", "upper_arm_link_0", "forearm_link_0",
               "wrist_1_link_0")


@dataclass(frozen=True)
class CollisionConfig:
    """Tool geometry and check resolution."""

    tool_radius_m: float = 0.025
    """Radius of the cylinder that stands for the suction tool (extension and cup, flange to TCP), metres."""
    check_step_m: float = 0.02
    """Largest displacement of any moving point between two checked configurations, metres."""


@dataclass(frozen=True)
class Obstacle:
    """An oriented box in the scene, in the world frame."""

    name: str
    """Reported in failure reasons, e.g. ``table``, ``container wall +x``, ``box 3``."""
    world_T_box: np.ndarray
    """4x4 pose of the box centre."""
    size_m: np.ndarray
    """``(3,)`` full extents along the box axes, metres."""


@dataclass(frozen=True)
class Contact:
    """The first collision found along a segment."""

    fraction: float
    """Where along the segment's joint line, 0 at its start, 1 at its end."""
    parts: tuple[str, str]
    """The two colliding parts: a robot link, ``tool`` or ``held box``, and an obstacle or robot link."""


class CollisionChecker:
    """Collision queries of the UR5e, its tool and a held box against oriented boxes in the world."""

    def __init__(self, kin: Ur5eKinematics, world_T_base: np.ndarray,
                 config: CollisionConfig = CollisionConfig()):
        self.kin, self.world_T_base, self.config = kin, np.asarray(world_T_base, dtype=float), config
        geom_model = pin.buildGeomFromUrdf(kin.model, kin.urdf_path, pin.COLLISION,
                                         package_dirs=[os.path.dirname(kin.urdf_path)])
        tool_length = kin.config.tool_offset_m
        tcp = kin.model.frames[kin.tcp_id]
        tcp_M_tool = pin.SE3(np.eye(3), np.array([0.0, 0.0, -tool_length / 2.0]))
        geom_model.addGeometryObject(pin.GeometryObject("tool", tcp.parentJoint, tcp.placement * tcp_M_tool,
                                                        coal.Cylinder(config.tool_radius_m, tool_length)))
        self.tool_T_tcp = tcp_M_tool.inverse().homogeneous
        self.reach_m = ARM_REACH_M + max(0.0, kin.config.tool_offset_m - ARM_REACH_TOOL_M)
        """``(6,)`` bound on the distance of any point of the arm and tool beyond each joint from its axis."""
        self.geom_model = geom_model
        self._parent_T_joint = np.array([m.homogeneous for m in kin.model.jointPlacements[1:]])
        self._part_joint = np.array([g.parentJoint for g in geom_model.geometryObjects])
        self._joint_T_part = np.array([g.placement.homogeneous for g in geom_model.geometryObjects])
        self.names = [g.name for g in geom_model.geometryObjects]
        self.shapes, centres, radii, halves = [], [], [], []
        for g in geom_model.geometryObjects:
            shape = g.geometry
            if isinstance(shape, coal.BVHModelBase):
                shape.buildConvexHull(True, "Qt")
                shape = shape.convex
            shape.computeLocalAABB()
            self.shapes.append(shape)
            centres.append(np.array(shape.aabb_center))
            radii.append(shape.aabb_radius)
            halves.append((np.array(shape.aabb_local.max_) - np.array(shape.aabb_local.min_)) / 2.0)
        self.local_centres, self.radii = np.array(centres), np.array(radii)
        """``(parts, 3)`` centre of each part's local bounding box; ``(parts,)`` the radius of its bounding sphere."""
        self.local_halves = np.array(halves)
        """``(parts, 3)`` half extents of each part's local bounding box (the broad phase's oriented box)."""
        self.fixed_parts = np.flatnonzero(self._part_joint == 0)
        """Parts on the base, which never move: the pedestal they stand on is no collision of theirs."""
        self.self_pairs = np.array([(self.names.index(a), self.names.index(b)) for a, b in _SELF_PAIRS])
        self.held_partners = np.array([self.names.index(n) for n in _HELD_PAIRS])
        self._request = coal.DistanceRequest()
        self._robot_parts = _Parts(list(self.names), list(self.shapes), self._part_joint, self._joint_T_part,
                                   self.local_centres, self.local_halves, self.self_pairs)
        self._prepared_cache: dict[tuple, _PreparedObstacles] = {}

    def world_T_parts(self, q: np.ndarray) -> np.ndarray:
        """``(n, n_parts, 4, 4)`` world poses of the robot collision parts (last: the tool) at ``q`` (n, 6)."""
        return part_poses(np.atleast_2d(np.asarray(q, dtype=float)), self.world_T_base, self._parent_T_joint,
                          self._part_joint, self._joint_T_part)

    def check_line(self, q_start: np.ndarray, q_end: np.ndarray, obstacles: list[Obstacle],
                   held: tuple[np.ndarray, np.ndarray] | None = None,
                   ignore_contacts_at: float | None = None, ignored: frozenset[str] = frozenset()) -> Contact | None:
        """The first collision along the joint line ``q_start -> q_end`` (both (6,)), or None.

        ``held`` is ``(tcp_T_box (4x4), size_m (3,))`` of a box on the cup. ``ignore_contacts_at`` (0 or 1)
        drops held-box/obstacle pairs that already touch at that end of the line: the supports the box
        is lifted off or set down on, and its neighbours there. ``ignored`` names obstacles whose contact
        with the held box is dropped along the whole line (those it touched where a lift-off began, see
        ``held_contacts``).
        """
        return self.check_path(np.array([q_start, q_end], dtype=float), obstacles, held, ignore_contacts_at, ignored)

    def check_path(self, waypoints: np.ndarray, obstacles: list[Obstacle],
                   held: tuple[np.ndarray, np.ndarray] | None = None,
                   ignore_contacts_at: float | None = None, ignored: frozenset[str] = frozenset(),
                   depth_m: float = 0.0) -> Contact | None:
        """``check_line`` along the joint polyline ``waypoints`` (m, 6) in one batch; the contact's
        fraction is of the whole polyline (piece ``i`` spans ``i / (m - 1)`` to ``(i + 1) / (m - 1)``).
        Equal waypoints check that one configuration. Parts overlapping by up to ``depth_m`` (coal's signed
        distance) do not count: a box sliding along one it already touched."""
        waypoints = np.asarray(waypoints, dtype=float)
        dq = np.diff(waypoints, axis=0)  # (m - 1, 6)
        reach = self.reach_m + (np.linalg.norm(held[1]) if held is not None else 0.0)
        travel = np.abs(dq) @ reach  # (m - 1,) bound on any point's motion along each piece, metres
        counts = np.where(travel > 0, np.ceil(travel / self.config.check_step_m).astype(int), 0)
        fractions, samples = [np.zeros(1)], [waypoints[:1]]
        for i, count in enumerate(counts):
            f = np.arange(1, count + 1) / count if count else np.zeros(0)
            fractions.append((i + f) / len(dq))
            samples.append(waypoints[i] + f[:, None] * dq[i])
        fractions, q = np.concatenate(fractions), np.concatenate(samples)
        n = len(q)
        parts = self._parts(held)
        names, shapes, pairs = parts.names, parts.shapes, parts.pairs
        poses = part_poses(q, self.world_T_base, self._parent_T_joint, parts.joint, parts.joint_T_part)
        step_m = max(float(np.max(travel / np.maximum(counts, 1))), 1e-9)  # bound on any point's motion between samples
        scene = self._prepared(obstacles)
        allowed = np.ones((len(names), len(obstacles)), dtype=bool)
        allowed[self.fixed_parts] = False
        if held is not None and ignored:
            allowed[-1, [o for o, ob in enumerate(obstacles) if ob.name in ignored]] = False
        if held is not None and ignore_contacts_at is not None:
            held_tf = _transform(poses[0 if ignore_contacts_at == 0 else n - 1, -1])
            for o in range(len(obstacles)):
                if self._distance(shapes[-1], held_tf, *scene.coal(o)) <= 0.0:
                    allowed[-1, o] = False
        # Candidate triples (sample, part, other), other an obstacle index or -1 - i for self pair i, grouped
        # by pair and in time within a group.
        ks, ps, others, starts = candidates(poses, parts.local_centres, parts.halves, allowed, scene.world_R,
                                            scene.world_p, scene.half, pairs)
        stops = np.append(starts[1:], len(ks))
        # Conservative advancement along each pair's candidate samples: a pair found d metres apart cannot
        # touch for the next d / step samples (d / 2 step for two moving parts), so its narrow phase skips
        # them. Pairs go in the order of their first candidate; the earliest contact over all pairs wins.
        first, tfs = None, {}
        for g in np.argsort(ks[starts], kind="stable"):
            p, o, samples = int(ps[starts[g]]), int(others[starts[g]]), ks[starts[g]:stops[g]].tolist()
            i = 0
            while i < len(samples) and (first is None or samples[i] < first[0]):
                k = samples[i]
                tf = tfs.get((k, p)) or tfs.setdefault((k, p), _transform(poses[k, p]))
                if o >= 0:
                    d, moving = self._distance(shapes[p], tf, *scene.coal(o)), 1.0
                else:
                    b = int(pairs[-1 - o, 1])
                    tf_b = tfs.get((k, b)) or tfs.setdefault((k, b), _transform(poses[k, b]))
                    d, moving = self._distance(shapes[p], tf, shapes[b], tf_b), 2.0
                if d <= -depth_m:
                    first = (k, names[p], obstacles[o].name if o >= 0 else names[int(pairs[-1 - o, 1])])
                    break
                i = bisect.bisect_left(samples, k + max(1, int((d + depth_m) / (moving * step_m))), i + 1)
        return None if first is None else Contact(float(fractions[first[0]]), first[1:])

    def held_contacts(self, q: np.ndarray, obstacles: list[Obstacle],
                      held: tuple[np.ndarray, np.ndarray]) -> frozenset[str]:
        """Names of the obstacles the held box ``(tcp_T_box, size_m)`` touches with the arm at ``q`` (6,)."""
        parts = self._parts(held)
        poses = part_poses(np.atleast_2d(np.asarray(q, dtype=float)), self.world_T_base, self._parent_T_joint,
                           parts.joint, parts.joint_T_part)
        scene = self._prepared(obstacles)
        allowed = np.zeros((len(parts.names), len(obstacles)), dtype=bool)
        allowed[-1] = True
        _, _, near, _ = candidates(poses, parts.local_centres, parts.halves, allowed, scene.world_R, scene.world_p,
                                   scene.half, parts.pairs[:0])
        tf = _transform(poses[0, -1])
        return frozenset(obstacles[o].name for o in near.tolist()
                         if self._distance(parts.shapes[-1], tf, *scene.coal(o)) <= 0.0)

    def touching(self, box: Obstacle, obstacles: list[Obstacle], within_m: float = 0.0) -> frozenset[str]:
        """Names of the ``obstacles`` that ``box`` touches or overlaps, or comes within ``within_m`` of."""
        shape, tf = coal.Box(*box.size_m), _transform(box.world_T_box)
        scene = self._prepared(obstacles)
        return frozenset(ob.name for o, ob in enumerate(obstacles)
                         if self._distance(shape, tf, *scene.coal(o)) <= within_m)

    def _parts(self, held: tuple[np.ndarray, np.ndarray] | None) -> "_Parts":
        """The robot's collision parts, and the held box ``(tcp_T_box, size_m)`` as one more on the last joint."""
        if held is None:
            return self._robot_parts
        tcp_T_box, size_m = held
        robot = self._robot_parts
        held_index = len(robot.names)
        joint_T_held = self._joint_T_part[-1] @ self.tool_T_tcp @ tcp_T_box
        return _Parts(robot.names + ["held box"], robot.shapes + [coal.Box(*size_m)],
                      np.append(robot.joint, self._part_joint[-1]),
                      np.concatenate([robot.joint_T_part, joint_T_held[None]]),
                      np.concatenate([robot.local_centres, np.zeros((1, 3))]),
                      np.concatenate([robot.halves, np.asarray(size_m, dtype=float)[None] / 2.0]),
                      np.concatenate([robot.pairs, [(held_index, j) for j in self.held_partners]]))

    def _prepared(self, obstacles: list[Obstacle]) -> "_PreparedObstacles":
        """The coal shapes and stacked frames of ``obstacles``, built once per list and kept for the last
        few lists (a plan checks its motions against two or three)."""
        key = tuple(map(id, obstacles))
        found = self._prepared_cache.get(key)
        if found is None or found.obstacles != obstacles:
            found = _PreparedObstacles.of(list(obstacles))
            if len(self._prepared_cache) >= 8:
                self._prepared_cache.pop(next(iter(self._prepared_cache)))
            self._prepared_cache[key] = found
        return found

    def _distance(self, shape_a, tf_a: coal.Transform3s, shape_b, tf_b: coal.Transform3s) -> float:
        """coal's narrow-phase distance between two placed shapes, metres (<= 0 when touching)."""
        result = coal.DistanceResult()
        coal.distance(shape_a, tf_a, shape_b, tf_b, self._request, result)
        return result.min_distance


def box_contact(a: Obstacle, b: Obstacle) -> tuple[float, np.ndarray]:
    """Signed distance between the oriented boxes ``a`` and ``b`` (metres, negative where they overlap)
    and the unit normal (3,) pointing from ``a`` towards ``b``."""
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.enable_signed_distance = True
    coal.distance(coal.Box(*a.size_m), _transform(a.world_T_box), coal.Box(*b.size_m), _transform(b.world_T_box),
                  request, result)
    return float(result.min_distance), np.asarray(result.normal, dtype=float)


def _transform(world_T: np.ndarray) -> coal.Transform3s:
    """A 4x4 pose as coal's transform."""
    return coal.Transform3s(world_T[:3, :3], world_T[:3, 3])


@dataclass(frozen=True)
class _Parts:
    """The moving collision parts of one check, as the broad phase takes them."""

    names: list[str]
    shapes: list
    """coal shape per part."""
    joint: np.ndarray
    """``(parts,)`` joint each part moves with (0: the base)."""
    joint_T_part: np.ndarray
    """``(parts, 4, 4)`` pose of each part on its joint."""
    local_centres: np.ndarray
    """``(parts, 3)`` centre of each part's local bounding box."""
    halves: np.ndarray
    """``(parts, 3)`` its half extents."""
    pairs: np.ndarray
    """``(m, 2)`` the pairs of parts that can touch each other."""


@dataclass(frozen=True, eq=False)
class _PreparedObstacles:
    """Obstacles as stacked arrays for the broad phase, and as coal shapes for the narrow phase."""

    obstacles: list[Obstacle]
    """The list these were made from (kept, so its ids stay valid while cached)."""
    world_R: np.ndarray
    """``(o, 3, 3)`` obstacle rotations."""
    world_p: np.ndarray
    """``(o, 3)`` obstacle centres."""
    half: np.ndarray
    """``(o, 3)`` half extents."""
    shapes: dict = field(default_factory=dict)
    """``(coal.Box, coal.Transform3s)`` of the obstacles the narrow phase has met, by index."""

    @classmethod
    def of(cls, obstacles: list[Obstacle]) -> "_PreparedObstacles":
        if not obstacles:
            return cls(obstacles, np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
        poses = np.array([ob.world_T_box for ob in obstacles], dtype=float)
        return cls(obstacles, poses[:, :3, :3].copy(), poses[:, :3, 3].copy(),
                   np.array([ob.size_m for ob in obstacles], dtype=float) / 2.0)

    def coal(self, o: int) -> tuple:
        """Obstacle ``o`` as ``(coal.Box, coal.Transform3s)``, made on first use."""
        found = self.shapes.get(o)
        if found is None:
            ob = self.obstacles[o]
            found = self.shapes[o] = (coal.Box(*ob.size_m), _transform(ob.world_T_box))
        return found
