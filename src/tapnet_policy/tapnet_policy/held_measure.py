"""Re-measuring a picked box before it is placed (paper sec. 3.1), the cell's side, without ROS.

From one view above the pile a box's hidden extent is a guess: its unseen bottom is put on the highest
lower level around it, and a box resting on boxes it covers completely comes out far too tall (in the
simulated cell up to 0.5 m for a 0.2 m box, larger than the container, so the policy could not pack it
at all). The paper's remedy: pick the box by a free face, measure it held in front of a camera that
sees the opposite face (``tapnet_perception.held_box``), then choose its placement with the measured
size (``GetNextPick`` with ``only_box_id``). This module holds the geometry the orchestrator needs for
that: the tip pose on a box's top face, the measured box's pose back where it was picked, and which
boxes are worth measuring when the policy finds nothing to pack.
"""
from __future__ import annotations

import numpy as np
from tapnet_perception.measured_boxes import up_face

from .decision import face_tool_pose

MB = 0
"""PrecedenceEdge.MB: the edge's src lies on top of its dst."""


def top_tip_pose(world_T_box: np.ndarray, size_m) -> np.ndarray:
    """(4, 4) suction tip pose on the centre of the box's upward face, z into the box."""
    axis, side = up_face(world_T_box)
    return face_tool_pose(world_T_box, size_m, axis, side)


def picked_pose(world_T_tip_pick: np.ndarray, world_T_tip_held: np.ndarray,
                world_T_box_held: np.ndarray) -> np.ndarray:
    """The measured box's world_T_box where it was picked: the box moves rigidly with the tip, so its
    pose relative to the tip while held (where it was measured) is its pose relative to the tip at the pick."""
    return world_T_tip_pick @ np.linalg.inv(world_T_tip_held) @ world_T_box_held


def worth_measuring(ids, sizes_m, poses, uncertain, mb_edges, container_m, skip,
                    covered_too: bool = False) -> list[int]:
    """Ids of the boxes to pick and measure when the policy packs nothing (and, in the cell's ``measure_free``,
    before each decision): an extent of theirs is uncertain,
    their certain extents alone fit the container in some orientation, nothing lies on them, they are not in
    ``skip``; highest top first (the likeliest to be free). ``mb_edges`` are (src, dst) id pairs,
    ``container_m`` the container's inner size.

    ``covered_too`` takes boxes that perceived ``mb_edges`` say something lies on as well: the last resort
    when not even an empty container takes a box. Those edges come from guessed hidden extents and can be
    wrong, and the cell would otherwise leave every box behind (in the cell benchmark a box's hidden height
    was guessed as 0.43 m, which no container takes, and a box leaning beside it seemed to lie on it).

    Not only boxes too large for an empty container: a box whose guessed height is 0.3 m instead of 0.13 m
    fits an empty container but not the room left in a part-filled one, and leaving it out closes that
    container early (in the cell benchmark, most containers closed while a box that fitted was still in view).
    """
    covered = set() if covered_too else {dst for _, dst in mb_edges}
    room = np.sort(np.asarray(container_m, float))
    chosen = []
    for box_id, size, pose, unsure in zip(ids, sizes_m, poses, uncertain):
        certain = np.where(unsure, 0.0, np.asarray(size, float))
        if box_id in covered or box_id in skip or not np.any(unsure) or not np.all(np.sort(certain) <= room):
            continue
        axis, _ = up_face(pose)
        chosen.append((pose[2, 3] + abs(pose[2, axis]) * size[axis] / 2, int(box_id)))
    return [box_id for _, box_id in sorted(chosen, reverse=True)]
