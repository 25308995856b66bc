"""UR5e kinematics: FK against UR's published DH table, analytic IK round trips and seed preference."""
import numpy as np
import pinocchio as pin
import pytest

from tapnet_motion.kinematics import IkFailure, Ur5eKinematics

# UR5e DH parameters as published by Universal Robots (metres, radians).
DH_D = (0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996)
DH_A = (0.0, -0.425, -0.3922, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)
ROS_BASE_T_UR_BASE = np.diag([-1.0, -1.0, 1.0, 1.0])


@pytest.fixture(scope="module")
def kin():
    return Ur5eKinematics()


def dh_fk(q):
    """Classic DH chain ``prod Rz(q) Tz(d) Tx(a) Rx(alpha)`` in UR's controller base frame."""
    T = np.eye(4)
    for qi, d, a, alpha in zip(q, DH_D, DH_A, DH_ALPHA):
        ct, st, ca, sa = np.cos(qi), np.sin(qi), np.cos(alpha), np.sin(alpha)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
    return T


def random_q(rng, kin, n):
    return rng.uniform(kin.lower, kin.upper, (n, 6))


def test_fk__tool0_matches_published_dh(kin):
    rng = np.random.default_rng(0)
    for q in random_q(rng, kin, 50):
        np.testing.assert_allclose(kin.fk(q, "tool0"), ROS_BASE_T_UR_BASE @ dh_fk(q), atol=1e-8)


def test_fk__zero_pose_flange_position(kin):
    # Arm stretched along UR base -x, i.e. ROS +x: x = a2 + a3, y = d4 + d6 (the wrist offset), z = d1 - d5.
    np.testing.assert_allclose(kin.fk(np.zeros(6), "tool0")[:3, 3], [0.8172, 0.2329, 0.0628], atol=1e-9)


def test_fk__tcp_is_tool_offset_along_tool0_z(kin):
    q = np.array([0.3, -1.2, 1.4, -1.7, -1.5, 0.4])
    tool0, tcp = kin.fk(q, "tool0"), kin.fk(q)
    np.testing.assert_allclose(tcp[:3, 3], tool0[:3, 3] + kin.config.tool_offset_m * tool0[:3, 2], atol=1e-12)


def test_ik__round_trip_on_random_reachable_poses(kin):
    rng = np.random.default_rng(1)
    for q_true in random_q(rng, kin, 100):
        base_T_tcp = kin.fk(q_true)
        q = kin.ik(base_T_tcp, rng.uniform(kin.lower, kin.upper))
        assert not isinstance(q, IkFailure)
        assert kin.within_limits(q)
        err = pin.log(pin.SE3(kin.fk(q)).actInv(pin.SE3(base_T_tcp))).vector
        assert np.linalg.norm(err[:3]) < 1e-4  # 0.1 mm
        assert np.degrees(np.linalg.norm(err[3:])) < 0.01


def test_ik__prefers_solution_closest_to_seed(kin):
    rng = np.random.default_rng(2)
    for q_true in random_q(rng, kin, 30):
        base_T_tcp = kin.fk(q_true)
        q = kin.ik(base_T_tcp, q_true + rng.normal(0.0, 0.01, 6))
        np.testing.assert_allclose(q, q_true, atol=1e-6)
        seed = rng.uniform(kin.lower, kin.upper)
        all_solutions = kin.ik_all(base_T_tcp, seed)
        q_far = kin.ik(base_T_tcp, seed)
        assert len(all_solutions) >= 2
        assert np.linalg.norm(q_far - seed) == pytest.approx(min(np.linalg.norm(s - seed) for s in all_solutions), abs=1e-6)


def test_ik__unreachable_pose_fails_with_reason(kin):
    base_T_tcp = np.eye(4)
    base_T_tcp[:3, 3] = (1.5, 0.0, 0.3)
    result = kin.ik(base_T_tcp, np.zeros(6))
    assert isinstance(result, IkFailure)
    assert "out of reach" in result.reason


def test_branch__elbow_up_has_the_elbow_above_the_shoulder_wrist_line(kin):
    base_T_tcp = np.eye(4)
    base_T_tcp[:3, :3] = np.diag([1.0, -1.0, -1.0])  # tool pointing down
    base_T_tcp[:3, 3] = (0.1, -0.5, -0.1)
    solutions = kin.ik_all(base_T_tcp, np.zeros(6))
    assert len({kin.branch(q) for q in solutions}) == 8
    for q in solutions:
        pin.forwardKinematics(kin.model, kin.data, q)
        shoulder, elbow, wrist = (kin.data.oMi[j].translation for j in (2, 3, 4))
        along = np.linalg.norm(elbow[:2] - shoulder[:2]) / np.linalg.norm(wrist[:2] - shoulder[:2])
        line_z = shoulder[2] + along * (wrist[2] - shoulder[2])
        assert kin.branch(q)[1] == (1 if elbow[2] > line_z else -1)


def test_ik_branch__returns_the_solution_on_the_asked_branch(kin):
    rng = np.random.default_rng(3)
    for q_true in random_q(rng, kin, 20):
        base_T_tcp = kin.fk(q_true)
        branch = kin.branch(q_true)
        q = kin.ik_branch(base_T_tcp, branch, rng.uniform(kin.lower, kin.upper))
        assert not isinstance(q, IkFailure)
        assert kin.branch(q) == branch
        np.testing.assert_allclose(kin.fk(q), base_T_tcp, atol=1e-5)
