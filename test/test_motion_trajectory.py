"""Ruckig rest-to-rest segments: limits, rest at both ends, uniform sampling of a chain."""
import numpy as np
import pytest

from tapnet_motion.trajectory import SegmentPlanner, TrajectoryConfig, UR5E_MAX_VELOCITY, sample

CONFIG = TrajectoryConfig(max_acceleration_rad_s2=4.0, max_jerk_rad_s3=40.0, contact_speed_scale=0.5)
Q0 = np.array([0.0, -1.6, 1.6, -1.5, -1.5, 0.0])
Q1 = Q0 + np.array([2.5, 0.4, -0.9, 0.2, 0.0, -3.0])


@pytest.fixture
def planner():
    return SegmentPlanner(CONFIG)


@pytest.mark.parametrize("slow, scale", [(False, 1.0), (True, 0.5)])
def test_segment__respects_velocity_and_acceleration_limits(planner, slow, scale):
    traj = sample([planner.segment("transfer", Q0, Q1, holding=True, slow=slow)], 500.0)
    assert np.all(np.abs(traj.qd) <= scale * np.array(UR5E_MAX_VELOCITY) + 1e-9)
    assert np.all(np.abs(traj.qdd) <= scale * CONFIG.max_acceleration_rad_s2 + 1e-9)
    assert np.abs(traj.qd).max() > 0.9 * scale * np.pi  # a 3 rad move reaches the speed limit


def test_segment__starts_and_ends_at_rest_on_its_targets(planner):
    traj = sample([planner.segment("approach", Q0, Q1, holding=False)], 500.0)
    np.testing.assert_allclose(traj.q[0], Q0, atol=1e-12)
    np.testing.assert_allclose(traj.q[-1], Q1, atol=1e-9)
    np.testing.assert_allclose(traj.qd[[0, -1]], 0.0, atol=1e-9)


def test_segment__phase_synchronised_motion_stays_on_the_joint_line(planner):
    traj = sample([planner.segment("approach", Q0, Q1, holding=False)], 500.0)
    moving = Q1 != Q0
    fraction = (traj.q - Q0)[:, moving] / (Q1 - Q0)[moving]
    np.testing.assert_allclose(fraction, fraction[:, :1].repeat(moving.sum(), axis=1), atol=1e-9)
    np.testing.assert_allclose(traj.q[:, ~moving] - Q0[~moving], 0.0, atol=1e-12)


def test_sample__chain_on_uniform_grid_with_continuous_positions(planner):
    chain = [planner.segment("a", Q0, Q1, False), planner.dwell("grasp", Q1, 0.15, True),
             planner.segment("b", Q1, Q0, True)]
    traj = sample(chain, 500.0)
    total = sum(seg.duration_s for seg in chain)
    np.testing.assert_allclose(np.diff(traj.t_s)[:-1], 0.002, atol=1e-12)
    assert traj.t_s[-1] == pytest.approx(total)
    assert traj.q.shape == (len(traj.t_s), 6)
    assert np.abs(np.diff(traj.q, axis=0)).max() <= np.pi * 0.002 + 1e-9
    assert list(np.unique(traj.segment)) == [0, 1, 2]
    np.testing.assert_allclose(traj.q[-1], Q0, atol=1e-9)


def test_dwell__holds_still_for_its_duration(planner):
    seg = planner.dwell("release", Q1, 0.2, holding=False)
    assert seg.duration_s == pytest.approx(0.2)
    np.testing.assert_allclose(sample([seg], 500.0).q, np.tile(Q1, (101, 1)), atol=1e-12)
