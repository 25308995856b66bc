"""Collision check of joint-space segments against a scene of oriented boxes, with the held box.

Geometry: the UR5e's own collision meshes from the airo-models URDF (loaded by Pinocchio, each replaced
by its convex hull so coal runs GJK instead of a mesh BVH), a cylinder for the suction tool from the
flange to the cup's tip (the TCP), as the simulated tool is, and the held box rigidly on the TCP. The tip
touches only the grasped face, and the planner models that face where it was detected, below the size
margin the TCP stops on (``planner.cup_side_trimmed``). The scene is oriented boxes only: table, the
container's floor and walls, the source boxes and those already packed.

Sampling: segments are phase-synchronised, so each one is the straight joint line ``q0 + f (q1 - q0)``
whatever its timing. It is checked at fractions ``f`` close enough that no point of the arm or the held
box moves more than ``check_step_m`` between checks (bound: ``sum_j |dq_j| * reach_j``, ``reach_j`` the
farthest point beyond joint ``j`` from its axis, ``ARM_REACH_M`` plus the held box's diagonal). Between checks
nothing is proven; obstacle sizes already carry the grasp's size margin.

Speed: a bounding-sphere test per (moving part, obstacle) runs in numpy over all samples of a segment
at once, first on spheres that bound a few consecutive samples, then sample by sample where those reach
an obstacle; coal's narrow phase only runs on pairs whose spheres reach the obstacle, and skips along
each pair by conservative advancement.
"""
from __future__ import annotations

import bisect
import os
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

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
        self.shapes, centres, radii = [], [], []
        for g in geom_model.geometryObjects:
            shape = g.geometry
            if isinstance(shape, coal.BVHModelBase):
                shape.buildConvexHull(True, "Qt")
                shape = shape.convex
            shape.computeLocalAABB()
            self.shapes.append(shape)
            centres.append(np.array(shape.aabb_center))
            radii.append(shape.aabb_radius)
        self.local_centres, self.radii = np.array(centres), np.array(radii)
        self.fixed_parts = np.flatnonzero(self._part_joint == 0)
        """Parts on the base, which never move: the pedestal they stand on is no collision of theirs."""
        self.self_pairs = np.array([(self.names.index(a), self.names.index(b)) for a, b in _SELF_PAIRS])
        self.held_partners = np.array([self.names.index(n) for n in _HELD_PAIRS])
        self._request = coal.DistanceRequest()
        self._prepared_cache: dict[tuple, _PreparedObstacles] = {}

    def world_T_parts(self, q: np.ndarray) -> np.ndarray:
        """``(n, n_parts, 4, 4)`` world poses of the robot collision parts (last: the tool) at ``q`` (n, 6).

        Batched forward kinematics in numpy over the URDF's joint placements (every UR5e joint turns
        about its own z), one matrix product per joint for all samples at once.
        """
        q = np.atleast_2d(q)
        c, s = np.cos(q), np.sin(q)
        rot_z = np.zeros(q.shape + (4, 4))
        rot_z[..., 0, 0], rot_z[..., 0, 1], rot_z[..., 1, 0], rot_z[..., 1, 1] = c, -s, s, c
        rot_z[..., 2, 2] = rot_z[..., 3, 3] = 1.0
        joint_poses = [np.broadcast_to(self.world_T_base, (len(q), 4, 4))]
        for j in range(6):
            joint_poses.append(joint_poses[-1] @ self._parent_T_joint[j] @ rot_z[:, j])
        joint_poses = np.stack(joint_poses, axis=1)  # (n, 7, 4, 4): universe, then the six joints
        return joint_poses[:, self._part_joint] @ self._joint_T_part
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
                   ignore_contacts_at: float | None = None, ignored: frozenset[str] = frozenset()) -> Contact | None:
        """``check_line`` along the joint polyline ``waypoints`` (m, 6) in one batch; the contact's
        fraction is of the whole polyline (piece ``i`` spans ``i / (m - 1)`` to ``(i + 1) / (m - 1)``).
        Equal waypoints check that one configuration."""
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
        poses = self.world_T_parts(q)  # (n, parts, 4, 4)
        names, shapes, radii = list(self.names), list(self.shapes), self.radii
        centres = (poses[:, :, :3, :3] @ self.local_centres[:, :, None])[..., 0] + poses[:, :, :3, 3]
        pairs = self.self_pairs
        if held is not None:
            tcp_T_box, size_m = held
            world_T_held = poses[:, -1] @ self.tool_T_tcp @ tcp_T_box
            poses = np.concatenate([poses, world_T_held[:, None]], axis=1)
            centres = np.concatenate([centres, world_T_held[:, None, :3, 3]], axis=1)
            radii = np.append(radii, np.linalg.norm(size_m) / 2.0)
            names.append("held box")
            shapes.append(coal.Box(*size_m))
            held_index = len(names) - 1
            pairs = np.concatenate([pairs, [(held_index, j) for j in self.held_partners]])
        step_m = max(float(np.max(travel / np.maximum(counts, 1))), 1e-9)  # bound on any point's motion between samples
        scene = self._prepared(obstacles)
        boxes = scene.boxes
        near_obstacle = _spheres_reach_boxes(centres, radii, scene)  # (n, parts, obstacles)
        near_obstacle[:, self.fixed_parts] = False
        if held is not None and ignored:
            near_obstacle[:, held_index, [o for o, ob in enumerate(obstacles) if ob.name in ignored]] = False
        if held is not None and ignore_contacts_at is not None:
            k = 0 if ignore_contacts_at == 0 else n - 1
            held_tf = _transform(poses[k, -1])
            for o, (box, box_tf) in enumerate(boxes):
                if self._distance(shapes[-1], held_tf, box, box_tf) <= 0.0:
                    near_obstacle[:, held_index, o] = False
        gap = np.linalg.norm(centres[:, pairs[:, 0]] - centres[:, pairs[:, 1]], axis=-1)
        near_self = gap <= radii[pairs[:, 0]] + radii[pairs[:, 1]]  # (n, pairs)
        # Candidate pairs: (sample, part, other) with other = obstacle index, or -1 - i for self pair i.
        k_o, p_o, o_o = np.nonzero(near_obstacle)
        k_s, i_s = np.nonzero(near_self)
        ks, ps, others = (np.concatenate(v) for v in ((k_o, k_s), (p_o, pairs[i_s, 0]), (o_o, -1 - i_s)))
        order = np.lexsort((ks, others, ps))  # by pair, then in time
        ks, ps, others = ks[order], ps[order], others[order]
        starts = np.flatnonzero(np.diff(ps, prepend=-1) | np.diff(others, prepend=len(boxes) + 1))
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
                    d, moving = self._distance(shapes[p], tf, *boxes[o]), 1.0
                else:
                    b = int(pairs[-1 - o, 1])
                    tf_b = tfs.get((k, b)) or tfs.setdefault((k, b), _transform(poses[k, b]))
                    d, moving = self._distance(shapes[p], tf, shapes[b], tf_b), 2.0
                if d <= 0.0:
                    first = (k, names[p], obstacles[o].name if o >= 0 else names[int(pairs[-1 - o, 1])])
                    break
                i = bisect.bisect_left(samples, k + max(1, int(d / (moving * step_m))), i + 1)
        return None if first is None else Contact(float(fractions[first[0]]), first[1:])

    def held_contacts(self, q: np.ndarray, obstacles: list[Obstacle],
                      held: tuple[np.ndarray, np.ndarray]) -> frozenset[str]:
        """Names of the obstacles the held box ``(tcp_T_box, size_m)`` touches with the arm at ``q`` (6,)."""
        world_T_held = self.world_T_parts(q)[0, -1] @ self.tool_T_tcp @ held[0]
        box, tf = coal.Box(*held[1]), _transform(world_T_held)
        radius = np.linalg.norm(held[1]) / 2.0
        scene = self._prepared(obstacles)
        near = _spheres_reach_boxes(world_T_held[None, None, :3, 3], np.array([radius]), scene)[0, 0]
        return frozenset(ob.name for ob, n, placed in zip(obstacles, near, scene.boxes)
                         if n and self._distance(box, tf, *placed) <= 0.0)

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


def _transform(world_T: np.ndarray) -> coal.Transform3s:
    """A 4x4 pose as coal's transform."""
    return coal.Transform3s(world_T[:3, :3], world_T[:3, 3])


@dataclass(frozen=True, eq=False)
class _PreparedObstacles:
    """Obstacles as coal shapes and as stacked arrays for the batched sphere test."""

    obstacles: list[Obstacle]
    """The list these were made from (kept, so its ids stay valid while cached)."""
    boxes: list
    """``(coal.Box, coal.Transform3s)`` per obstacle."""
    world_R: np.ndarray
    """``(o, 3, 3)`` obstacle rotations."""
    world_p: np.ndarray
    """``(o, 1, 3)`` obstacle centres."""
    half: np.ndarray
    """``(o, 1, 3)`` half extents."""

    @classmethod
    def of(cls, obstacles: list[Obstacle]) -> "_PreparedObstacles":
        empty = np.zeros((0, 1, 3))
        return cls(obstacles, [(coal.Box(*ob.size_m), _transform(ob.world_T_box)) for ob in obstacles],
                   np.stack([ob.world_T_box[:3, :3] for ob in obstacles]) if obstacles else np.zeros((0, 3, 3)),
                   np.stack([ob.world_T_box[:3, 3] for ob in obstacles])[:, None, :] if obstacles else empty,
                   np.stack([np.asarray(ob.size_m) / 2.0 for ob in obstacles])[:, None, :] if obstacles else empty)


def _spheres_reach_boxes(centres: np.ndarray, radii: np.ndarray, scene: _PreparedObstacles) -> np.ndarray:
    """Whether sphere ``(k, p)`` (centres ``(n, parts, 3)``, radii ``(parts,)``) reaches each obstacle box.

    Returns ``(n, parts, obstacles)`` bool from the exact sphere-to-oriented-box distance. Two levels, both
    batched: ``BROAD_CHUNK`` consecutive samples of a part are first bounded by one sphere about the
    chunk's middle sample (grown by the farthest centre of the chunk from it), and only chunks whose
    sphere reaches an obstacle are tested sample by sample, so the far obstacles cost one test a chunk.
    """
    n, parts = centres.shape[:2]
    found = np.zeros((n, parts, len(scene.obstacles)), dtype=bool)
    if not scene.obstacles:
        return found
    starts = np.arange(0, n, BROAD_CHUNK)
    middle = np.minimum(starts + BROAD_CHUNK // 2, n - 1)
    chunk_of = np.arange(n) // BROAD_CHUNK
    spread = np.linalg.norm(centres - centres[middle][chunk_of], axis=-1)  # (n, parts)
    grown = np.maximum.reduceat(spread, starts, axis=0) + radii  # (chunks, parts)
    c, p, o = np.nonzero(_sphere_box_gap(centres[middle][:, :, None], scene.world_p[:, 0], scene.world_R,
                                         scene.half[:, 0]) <= grown[..., None] ** 2)
    if not len(c):
        return found
    k = starts[c][:, None] + np.arange(BROAD_CHUNK)  # (hits, BROAD_CHUNK) samples of each hit chunk
    k, p, o = k.ravel(), np.repeat(p, BROAD_CHUNK), np.repeat(o, BROAD_CHUNK)
    keep = k < n
    k, p, o = k[keep], p[keep], o[keep]
    reach = _sphere_box_gap(centres[k, p], scene.world_p[o, 0], scene.world_R[o], scene.half[o, 0]) <= radii[p] ** 2
    found[k[reach], p[reach], o[reach]] = True
    return found


BROAD_CHUNK = 8
"""Samples of a motion bounded by one sphere in the first level of the broad phase."""


def _sphere_box_gap(centre: np.ndarray, box_p: np.ndarray, box_R: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Squared distance from points ``centre`` (..., 3) to oriented boxes (centres ``box_p`` (..., 3),
    rotations ``box_R`` (..., 3, 3), half extents ``half`` (..., 3)), broadcast together; 0 inside."""
    local = ((centre - box_p)[..., None, :] @ box_R)[..., 0, :]
    outside = np.maximum(np.abs(local) - half, 0.0)
    return (outside * outside).sum(axis=-1)
