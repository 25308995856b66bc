"""A cell episode's figures, measured on what the simulator really finds in the containers."""
import pytest

from tapnet_policy.nodes.episode import episode_result


def test_episode_result__counts_true_volumes_in_each_container_not_the_planned_ones():
    # three boxes of 50^3, 50^3, 20^3; the first was perceived (and planned) twice as tall,
    # the third fell out of container 1 after its placement.
    true_sizes = [[50, 50, 50], [50, 50, 50], [20, 20, 20]]
    records = [(0, 0, 4, (0, 0, 0), (50, 50, 100)), (1, 1, 4, (0, 0, 0), (50, 50, 50)),
               (1, 2, 4, (50, 0, 0), (20, 20, 20))]
    result = episode_result(records, locations=[0, 1, -2], containers_opened=2, container_size=(100, 100, 100),
                            true_sizes_units=true_sizes, multi=True)
    assert result["C"] == pytest.approx(0.125)  # (0.125 + 0.125) / 2
    assert result["C_planned"] == pytest.approx((0.25 + 0.133) / 2)
    assert result["N_t"] == 2 and result["delta_N_t"] == 1
    assert (result["packed"], result["total"]) == (3, 3)


def test_episode_result__an_empty_container_does_not_count():
    result = episode_result([(0, 0, 4, (0, 0, 0), (10, 10, 10))], locations=[0, -1], containers_opened=2,
                            container_size=(100, 100, 100), true_sizes_units=[[10, 10, 10], [30, 30, 30]],
                            multi=False)
    assert result["N_t"] == 1 and result["C"] == pytest.approx(0.001) and result["delta_N_t"] is None
