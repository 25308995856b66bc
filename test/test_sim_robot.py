"""The UR5e model: joint limits as UR publishes them, and collision reports along a trajectory."""
import numpy as np
import pytest

from tapnet_sim.cell import Cell
from tapnet_sim.robot import JointTrajectory

TWO_PI = 2 * np.pi


@pytest.fixture(scope="module")
def cell():
    with Cell(prefer_egl=False) as cell:
        yield cell


def test_robot__joint_limits_match_the_ur5e(cell):
    # UR5e: +-360 deg on every joint but the elbow (+-180 deg in ur_description), 180 deg/s everywhere,
    # 150 N m on the three big joints, 28 N m on the wrists.
    np.testing.assert_allclose(cell.robot.lower_rad, [-TWO_PI, -TWO_PI, -np.pi, -TWO_PI, -TWO_PI, -TWO_PI])
    np.testing.assert_allclose(cell.robot.upper_rad, [TWO_PI, TWO_PI, np.pi, TWO_PI, TWO_PI, TWO_PI])
    np.testing.assert_allclose(cell.robot.velocity_radps, [np.pi] * 6)
    np.testing.assert_allclose(cell.robot.effort_nm, [150, 150, 150, 28, 28, 28])


def test_robot__tip_hangs_cup_length_below_tool0_pointing_down_at_home(cell):
    cell.robot.reset(np.array(cell.config.robot.home_q_rad))
    world_T_tip = cell.robot.world_T_tip()
    np.testing.assert_allclose(world_T_tip[:3, 2], [0, 0, -1], atol=1e-4)
    # UR5e DH at home: upper arm up (d1 + a2), forearm and wrist 2 horizontal (a3 + d5 out, d4 sideways),
    # wrist 3 down (d6), then the suction tool.
    tip_in_base = world_T_tip[:3, 3] - cell.scene.world_T_robot_base[:3, 3]
    cup = cell.config.robot.cup_length_m
    assert tip_in_base[2] == pytest.approx(0.1625 + 0.425 - 0.0996 - cup, abs=1e-3)
    assert np.hypot(*tip_in_base[:2]) == pytest.approx(np.hypot(0.3922 + 0.0997, 0.1333), abs=1e-3)


def test_robot__driving_the_arm_into_the_table_is_reported(cell):
    home = np.array(cell.config.robot.home_q_rad)
    down = home + [0.0, 2.4, -1.5708, 0.0, 0.0, 0.0]       # shoulder lift swings the stretched arm onto the table
    report = cell.robot.execute(JointTrajectory(np.array([0.0, 1.5]), np.array([home, down])))
    others = {c.other for c in report.collisions}
    assert "table" in others
    assert all(c.max_penetration_m >= 0 for c in report.collisions)
    cell.robot.reset(home)
