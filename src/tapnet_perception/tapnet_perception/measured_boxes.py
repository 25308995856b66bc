"""Boxes measured while held, remembered where they lie (the paper's re-measurement, sec. 3.1, kept).

A box that the cell picked, measured in front of the measuring camera and put back (it fitted nowhere
in the open container, or the policy then chose another) lies where it lay, and the next view above
the pile shows its top again and guesses its hidden extent again, as wrongly as before. So every
measurement is remembered with the box's pose, and a detection whose top is that box's top takes the
measured size and pose, no longer uncertain: the policy ranks it, and the precedence is built from it,
as it is. A box that moved (a neighbour's pick shoved it) no longer matches and is guessed again.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeasurementMatch:
    """When a detection is a remembered measured box."""

    max_height_m: float = 0.01
    """The two tops' heights differ by at most this (m)."""
    max_tilt_deg: float = 8.0
    """The two tops' normals differ by at most this."""
    side_margin_m: float = 0.012
    """The detection's top lies inside the measured top grown by this on every side (m): a partly hidden
    top shows less than the whole, a box shoved or turned by a neighbour's pick sticks out of where it was
    measured, and a detection spanning two boxes is larger (seen sides err by 3 mm at the 95th percentile)."""


def up_face(world_T_box: np.ndarray) -> tuple[int, int]:
    """(local axis, side +-1) of the box face that looks most upward."""
    axis = int(np.argmax(np.abs(world_T_box[2, :3])))
    return axis, 1 if world_T_box[2, axis] > 0 else -1


def top_centre(world_T_box: np.ndarray, size) -> np.ndarray:
    """World centre of the box's upward face."""
    axis, side = up_face(world_T_box)
    return world_T_box[:3, 3] + side * world_T_box[:3, axis] * float(size[axis]) / 2


def matches(size, world_T_box, uncertain, measured_size, world_T_measured,
            config: MeasurementMatch = MeasurementMatch()) -> bool:
    """Whether the detected box (``size``, ``world_T_box``, ``uncertain`` extents) shows the top of the
    measured one. A side of the top that was not seen whole is a guess and only its centre is held to the
    measured top."""
    axis, side = up_face(world_T_box)
    measured_axis, measured_side = up_face(world_T_measured)
    normal = side * world_T_box[:3, axis]
    measured_normal = measured_side * world_T_measured[:3, measured_axis]
    if float(normal @ measured_normal) < np.cos(np.radians(config.max_tilt_deg)):
        return False
    seen, measured_top = top_centre(world_T_box, size), top_centre(world_T_measured, measured_size)
    if abs(seen[2] - measured_top[2]) > config.max_height_m:
        return False
    sides = [k for k in range(3) if k != axis]
    measured_sides = [k for k in range(3) if k != measured_axis]
    seen_sides = np.where(np.asarray(uncertain, bool)[sides], 0.0, np.asarray(size, float)[sides])
    half = world_T_box[:3, sides] * (seen_sides / 2)
    corners = seen + np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) @ half.T
    offsets = (corners - measured_top) @ world_T_measured[:3, measured_sides]
    return bool(np.all(np.abs(offsets) <= np.asarray(measured_size, float)[measured_sides] / 2 + config.side_margin_m))


def with_measurements(sizes, poses, uncertain, measured_sizes, measured_poses,
                      config: MeasurementMatch = MeasurementMatch()):
    """(sizes (n, 3), poses (n, 4, 4), uncertain (n, 3), measured (n,) index or -1): the detections with
    each remembered measured box put in place of the one detection that shows its top (nearest top
    centre first), certain; the rest as detected."""
    sizes, poses = np.array(sizes, float).reshape(-1, 3), np.array(poses, float).reshape(-1, 4, 4)
    uncertain = np.array(uncertain, bool).reshape(-1, 3)
    source = np.full(len(sizes), -1)
    pairs = sorted((float(np.linalg.norm(top_centre(poses[i], sizes[i]) - top_centre(T, s))), i, m)
                   for m, (s, T) in enumerate(zip(measured_sizes, measured_poses)) for i in range(len(sizes))
                   if matches(sizes[i], poses[i], uncertain[i], s, T, config))
    used = set()
    for _, i, m in pairs:
        if source[i] >= 0 or m in used:
            continue
        source[i], sizes[i], poses[i], uncertain[i] = m, measured_sizes[m], measured_poses[m], False
        used.add(m)
    return sizes, poses, uncertain, source
