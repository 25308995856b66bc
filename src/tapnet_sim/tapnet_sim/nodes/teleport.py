"""The ``--motion teleport`` shortcut and the bookkeeping of the sim node, without ROS.

A perceived box frame need not be the simulator's: perception orders a box's axes by what it sees. To put
the simulator's box where a plan puts the perceived one, the relative rotation of the two frames at the pick
is snapped to the nearest signed permutation (box frames differ by one) and applied at the place.
"""
from __future__ import annotations

import numpy as np
import pybullet as p

from tapnet_sim.frames import matrix_from_pose, pose_from_matrix
from tapnet_sim.robot import JointTrajectory

SOURCE, ELSEWHERE = -1, -2
"""Ground-truth locations besides a container index."""
CUP_REACH_M = 0.05
"""A plan's suction cup takes the first box it meets within this distance of the planned contact, either
way along its axis (a perceived face is off by the error of a hidden extent, and a cup on a compliant
bellows seals a little before or after where it was sent). Met earlier, it would have crashed into it."""
CUP_LOOKOUT_M = 0.06
"""How far before the planned contact the cup's straight final approach starts (the motion planner's
``approach_distance_m``): what it meets there it would crash into; beyond the contact, the same distance."""
ACCESS_DEPTH_M, ACCESS_TOLERANCE_M = 0.04, 0.003
"""A pick needs nothing resting on the box and the access volume of the face the cup takes free of other boxes
by more than the tolerance: the depth and tolerance of the precedence graph's access volumes
(``OrientedPrecedenceConfig``), so a cell run on true boxes does not meet a block, and one whose perception
missed a neighbour cannot take a box that a real gripper could not reach."""
PLACE_PUSH_M = 0.002
"""A box lowered into a slot a little too tight for it pushes its neighbours aside by up to this much
(light boxes slide, cardboard gives); one that overlaps something deeper stops higher (``lowered``)."""
LOWER_FROM_M, LOWER_STEP_M, LOWER_RESOLUTION_M = 0.5, 0.005, 0.0005
"""``lowered`` comes down from this far above the planned pose, in steps of this, and finds where the box
first meets something to within the last (m)."""
STORAGE_ORIGIN_M = np.array([4.0, 0.0, 0.3])
"""Where boxes of swapped-out containers are kept, far outside every camera's view (world, m)."""


def snap_rotation(rotation: np.ndarray) -> np.ndarray:
    """The signed permutation matrix nearest (3, 3) ``rotation`` (greedy on the largest entries), det +1."""
    out = np.zeros((3, 3))
    free = np.abs(np.asarray(rotation, float))
    for _ in range(3):
        r, c = np.unravel_index(np.argmax(free), free.shape)
        out[r, c] = np.sign(rotation[r, c]) or 1.0
        free[r, :], free[:, c] = -1.0, -1.0
    if np.linalg.det(out) < 0:
        out[:, 2] *= -1.0
    return out


def teleport_target(world_T_sim: np.ndarray, world_T_perceived: np.ndarray, world_T_perceived_placed: np.ndarray,
                    sim_size_m: np.ndarray, perceived_size_m: np.ndarray, clearance_m: float = 0.001) -> np.ndarray:
    """(4, 4) pose to put the simulator's box at so that it rests where the plan puts the perceived box.

    The box is centred on the planned centre and lifted so that its true bottom is ``clearance_m`` above
    the planned bottom (the perceived and true heights may differ).
    """
    perceived_R_sim = snap_rotation(world_T_perceived[:3, :3].T @ world_T_sim[:3, :3])
    target = np.eye(4)
    target[:3, :3] = world_T_perceived_placed[:3, :3] @ perceived_R_sim
    target[:3, 3] = world_T_perceived_placed[:3, 3]
    true_half_z = float(np.abs(target[2, :3]) @ (np.asarray(sim_size_m) / 2))
    planned_half_z = float(np.abs(world_T_perceived_placed[2, :3]) @ (np.asarray(perceived_size_m) / 2))
    target[2, 3] += true_half_z - planned_half_z + clearance_m
    return target


def lowered(client: int, body: int, world_T_target: np.ndarray,
            push_m: float = PLACE_PUSH_M) -> tuple[np.ndarray, int, float]:
    """``(pose (4, 4), body, depth m)``: where box ``body``, lowered straight down onto ``world_T_target``,
    stops, and the body it overlaps most at the target and by how much (-1 and 0 for none). It stops at the
    target unless it overlaps something there deeper than ``push_m``; then at the lowest pose above it
    where it does not yet (it meets a neighbour's top or a wall's rim first, as an arm lowering it would).

    Put down overlapping a neighbour by centimetres (a box larger than perceived, or another box than the
    one planned for), the physics engine pushes the two apart at once, and boxes flew out of the container
    (11 in the 20 episodes of the perceived-box cell benchmark, some onto the floor metres away). Leaves
    ``body`` at the pose returned.
    """
    def raised(lift_m: float) -> np.ndarray:
        pose = np.array(world_T_target, float)
        pose[2, 3] += lift_m
        p.resetBasePositionAndOrientation(body, *pose_from_matrix(pose), physicsClientId=client)
        return pose

    def deepest(lift_m: float) -> tuple[int, float]:
        raised(lift_m)
        p.performCollisionDetection(physicsClientId=client)
        contact = min(p.getContactPoints(bodyA=body, physicsClientId=client), key=lambda c: c[8], default=None)
        return (contact[2], -contact[8]) if contact is not None and contact[8] < 0.0 else (-1, 0.0)

    met, depth = deepest(0.0)
    if depth <= push_m:
        return raised(0.0), met, depth
    clear, lift = LOWER_FROM_M, LOWER_FROM_M
    while lift > 0.0 and deepest(lift)[1] <= push_m:
        clear, lift = lift, max(lift - LOWER_STEP_M, 0.0)
    while clear - lift > LOWER_RESOLUTION_M:
        middle = (clear + lift) / 2.0
        clear, lift = (clear, middle) if deepest(middle)[1] > push_m else (middle, lift)
    return raised(clear), met, depth


def storage_pose(slot: int) -> np.ndarray:
    """(4, 4) pose of storage slot ``slot`` far from the cell, one box a 0.5 m cell (the sim parks shipped
    boxes there static: most slots lie beyond the floor's edge)."""
    return matrix_from_pose(STORAGE_ORIGIN_M + [0.5 * (slot % 20), 0.5 * (slot // 20), 0.0], [0, 0, 0, 1])


def park(client: int, body: int, slot: int) -> None:
    """Put a shipped box's pybullet ``body`` in storage slot ``slot``, static: most slots lie beyond the
    floor, and a box falling there for ever kept every later settle from coming to rest (each ran its full
    ``settle_max_s``)."""
    p.resetBasePositionAndOrientation(body, *pose_from_matrix(storage_pose(slot)), physicsClientId=client)
    p.changeDynamics(body, -1, mass=0.0, physicsClientId=client)
    p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=client)


def chunks(times_s: np.ndarray, positions_rad: np.ndarray, chunk_s: float) -> list[JointTrajectory]:
    """Split a joint trajectory into consecutive pieces about ``chunk_s`` long that share their end points,
    so that execution can be cancelled and reported between them."""
    times_s, positions_rad = np.asarray(times_s, float), np.asarray(positions_rad, float)
    if len(times_s) < 2:
        return [JointTrajectory(times_s - times_s[0], positions_rad)]
    bounds = [0]
    for k in range(1, len(times_s)):
        if times_s[k] - times_s[bounds[-1]] >= chunk_s or k == len(times_s) - 1:
            bounds.append(k)
    return [JointTrajectory(times_s[a:b + 1] - times_s[a], positions_rad[a:b + 1]) for a, b in zip(bounds, bounds[1:])]


def location_of(centre: np.ndarray, source_lo: np.ndarray, source_hi: np.ndarray, table_z: float,
                in_container: bool, open_container: int, shipped: int | None) -> int:
    """Ground-truth location code of a box: its container when shipped or inside the open one, the source
    when its centre is over the source area and above the table, else ELSEWHERE."""
    if shipped is not None:
        return shipped
    if in_container:
        return open_container
    over_source = np.all(centre[:2] >= source_lo - 0.02) and np.all(centre[:2] <= source_hi + 0.02)
    return SOURCE if over_source and centre[2] > table_z else ELSEWHERE
