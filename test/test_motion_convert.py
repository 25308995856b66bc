"""The executor's cuts of a sampled pick-and-place chain: the parts between vacuum switches and the way back
up from a grasp that found no box."""
import numpy as np
import pytest

pytest.importorskip("builtin_interfaces", reason="the ros-jazzy-* wheels are not installed (part of make setup)")
from tapnet_motion.nodes.convert import back_out, vacuum_parts  # noqa: E402  (a node module: ROS messages)

NAMES = ["approach", "descend", "descend", "grasp", "lift", "transfer", "place", "release", "retreat"]
DURATIONS = [1.0, 0.4, 0.6, 0.2, 0.5, 1.0, 0.5, 0.2, 0.6]


def sampled():
    t = np.linspace(0.0, sum(DURATIONS), 501)
    return t, np.column_stack([t * (j + 1) for j in range(6)])   # joint j at (j + 1) * t: time readable back


def test_back_out__plays_the_way_to_the_grasp_backwards_to_where_the_chain_began():
    t, q = sampled()
    times, q_back = back_out(NAMES, DURATIONS, t, q)
    assert times[0] == pytest.approx(0.0) and np.all(np.diff(times) > 0) and times[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(q_back[0] / np.arange(1, 7), 2.0)    # at the grasp dwell's start
    np.testing.assert_allclose(q_back[-1], 0.0)                     # the chain's start


def test_vacuum_parts__split_at_the_grasp_dwell_s_end_and_the_release_s_start():
    t, _ = sampled()
    parts = dict(vacuum_parts(NAMES, DURATIONS, t))
    assert t[parts["to grasp"]].max() == pytest.approx(2.2) and t[parts["holding"]].min() == pytest.approx(2.2)
    assert t[parts["holding"]].max() == pytest.approx(4.2) and t[parts["after release"]].min() == pytest.approx(4.2)
