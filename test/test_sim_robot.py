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


def test_robot__wrists_track_a_fast_swing_because_frame_links_weigh_next_to_nothing(cell):
    # The URDF's frame links (flange, tool0) have no inertial; pybullet would give each 1 kg and 1 kg m^2,
    # and wrist 2 (28 N m) lagged degrees behind a planned move. A half-second 1.2 rad swing of the wrists
    # and the pan, then rest: the arm follows within 20 mrad and ends within a milliradian.
    import pybullet as p

    for name in ("flange", "tool0"):
        link = next(j for j, link_name in cell.robot.link_names.items() if link_name == name)
        mass, _, inertia = p.getDynamicsInfo(cell.robot.body, link, physicsClientId=cell.client)[:3]
        assert mass < 0.01 and max(inertia) < 1e-6
    home = np.array(cell.config.robot.home_q_rad)
    swung = home + [1.2, 0.0, 0.0, 1.2, 1.2, 1.2]
    t = np.linspace(0.0, 0.5, 51)
    s = (10 * (t / 0.5) ** 3 - 15 * (t / 0.5) ** 4 + 6 * (t / 0.5) ** 5)[:, None]  # smooth start and stop
    trajectory = JointTrajectory(np.append(t, 0.7), np.vstack([home + s * (swung - home), swung]))
    report = cell.robot.execute(trajectory)
    assert report.max_tracking_error_rad < 0.02  # 0.87 rad behind at the end with pybullet's default inertia
    np.testing.assert_allclose(report.final_q_rad, swung, atol=1e-3)
    cell.robot.reset(home)


def test_robot__a_stretched_idle_arm_stays_put_while_boxes_settle(cell):
    # the arm over the container after a place (a cell run's joints): at the settle rate's coarse step its
    # position controller alone let the shoulder sag 0.34 rad within 0.8 s, down into the container
    stretched = np.array([1.54, -0.869, 0.986, 1.453, 1.571, 3.111])
    cell.robot.reset(stretched)
    box = cell.scene.spawn_box(np.array([40, 40, 30]), np.array([[1.0, 0, 0, 0.0], [0, 1, 0, -0.5], [0, 0, 1, 1.2],
                                                                 [0, 0, 0, 1]]))
    try:
        assert cell.scene.settle().settled
        np.testing.assert_allclose(cell.robot.q(), stretched, atol=1e-4)
    finally:
        assert box == len(cell.scene.box_bodies) - 1
        cell.scene.remove_last_box()
