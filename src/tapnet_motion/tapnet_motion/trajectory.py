"""Jerk-limited joint trajectories: Ruckig rest-to-rest segments, chained, sampled at a controller rate.

Ruckig's community edition computes state-to-state motions only (its intermediate waypoints call a
cloud API), so a pick and place is a chain of segments that each start and end at rest. Every segment
uses phase synchronisation: with zero boundary velocities all joints then move on one straight line in
joint space, which keeps the swept path predictable for the collision check and makes short moves near
straight TCP lines (``linear.py``). Joint vectors are ``(6,)`` radians, times seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import ruckig

UR5E_MAX_VELOCITY = (np.pi,) * 6
"""UR5e datasheet joint speeds: 180 deg/s for base, shoulder, elbow and the three wrists, rad/s."""


@dataclass(frozen=True)
class TrajectoryConfig:
    """Joint limits for the time parametrisation."""

    max_velocity_rad_s: tuple[float, ...] = UR5E_MAX_VELOCITY
    """Per-joint speed limit, rad/s."""
    max_acceleration_rad_s2: float = 4.0
    """Acceleration limit of every joint, rad/s^2."""
    max_jerk_rad_s3: float = 40.0
    """Jerk limit of every joint, rad/s^3."""
    contact_speed_scale: float = 0.5
    """Fraction of the speed and acceleration limits for moves near contact (descend, lift, release)."""
    rate_hz: float = 500.0
    """Controller rate the trajectory is sampled at."""


@dataclass(frozen=True)
class Segment:
    """One rest-to-rest joint motion of a pick and place."""

    name: str
    """What the motion does: approach, descend, lift, transfer, release, retreat."""
    q_start: np.ndarray
    """``(6,)`` joints at the start, radians."""
    q_end: np.ndarray
    """``(6,)`` joints at the end, radians."""
    holding: bool
    """Whether the box is on the suction cup during this motion."""
    trajectory: ruckig.Trajectory = field(repr=False, compare=False)
    """Ruckig's solution; ``at_time`` evaluates it."""

    @property
    def duration_s(self) -> float:
        """Length of the motion, seconds."""
        return float(self.trajectory.duration)


@dataclass(frozen=True)
class SampledTrajectory:
    """A chain of segments sampled at a fixed rate, ready for a joint position controller."""

    t_s: np.ndarray
    """``(T,)`` time stamps from the start of the chain, seconds."""
    q: np.ndarray
    """``(T, 6)`` joint positions, radians."""
    qd: np.ndarray
    """``(T, 6)`` joint velocities, rad/s."""
    qdd: np.ndarray
    """``(T, 6)`` joint accelerations, rad/s^2."""
    segment: np.ndarray
    """``(T,)`` index of the segment each sample belongs to."""


class SegmentPlanner:
    """Makes Ruckig rest-to-rest segments under one set of limits."""

    def __init__(self, config: TrajectoryConfig = TrajectoryConfig()):
        self.config = config
        self._otg = ruckig.Ruckig(6)

    def segment(self, name: str, q_start: np.ndarray, q_end: np.ndarray, holding: bool,
                slow: bool = False) -> Segment:
        """The time-optimal jerk-limited motion from rest at ``q_start`` to rest at ``q_end``.

        ``slow`` scales speed and acceleration by ``contact_speed_scale`` for moves near contact.
        """
        scale = self.config.contact_speed_scale if slow else 1.0
        return self._solve(name, self._input(q_start, q_end, scale), holding)

    def dwell(self, name: str, q: np.ndarray, duration_s: float, holding: bool) -> Segment:
        """Standing still at ``q`` for ``duration_s`` seconds (a vacuum valve switching)."""
        inp = self._input(q, q, 1.0)
        inp.minimum_duration = duration_s
        return self._solve(name, inp, holding)


    def _input(self, q_start: np.ndarray, q_end: np.ndarray, scale: float) -> ruckig.InputParameter:
        """Rest-to-rest, phase-synchronised input with speed and acceleration limits times ``scale``."""
        inp = ruckig.InputParameter(6)
        inp.current_position, inp.target_position = list(q_start), list(q_end)
        inp.max_velocity = [scale * v for v in self.config.max_velocity_rad_s]
        inp.max_acceleration = [scale * self.config.max_acceleration_rad_s2] * 6
        inp.max_jerk = [self.config.max_jerk_rad_s3] * 6
        inp.synchronization = ruckig.Synchronization.Phase
        return inp

    def _solve(self, name: str, inp: ruckig.InputParameter, holding: bool) -> Segment:
        trajectory = ruckig.Trajectory(6)
        result = self._otg.calculate(inp, trajectory)
        if result != ruckig.Result.Working:
            raise RuntimeError(f"ruckig failed on segment {name}: {result}")
        return Segment(name, np.array(inp.current_position), np.array(inp.target_position), holding, trajectory)


def sample(segments: list[Segment], rate_hz: float) -> SampledTrajectory:
    """Evaluate the chain on the uniform grid ``k / rate_hz`` seconds, plus its final instant."""
    ends = np.cumsum([seg.duration_s for seg in segments])
    t = np.arange(0.0, ends[-1], 1.0 / rate_hz)
    t = np.append(t, ends[-1]) if ends[-1] - t[-1] > 1e-9 else t
    index = np.minimum(np.searchsorted(ends, t, side="right"), len(segments) - 1)
    starts = ends - [seg.duration_s for seg in segments]
    pva = np.array([segments[i].trajectory.at_time(float(min(tk - starts[i], segments[i].duration_s)))
                    for tk, i in zip(t, index)])
    return SampledTrajectory(t, pva[:, 0], pva[:, 1], pva[:, 2], index)
