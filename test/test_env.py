"""The TAP environment: validity, target settings (paper sec. 4.1), rewards and metrics."""
import numpy as np
import pytest

from tapnet_policy.baselines import GreedyEMS, LowestTop, MaxContact, RandomPolicy
from tapnet_policy.env import EnvConfig, TapEnv
from tapnet_policy.instances import Instance, make_instances
from tapnet_policy.metrics import episode_metrics
from tapnet_perception.precedence import extract_precedence
from tapnet_policy.settings import Target


def line_instance(sizes):
    """Boxes side by side on the source floor, far enough apart to be free on every side."""
    sizes = np.array(sizes)
    positions = np.zeros_like(sizes)
    positions[:, 0] = np.concatenate([[0], np.cumsum(sizes[:-1, 0] + 20)])
    return Instance("line", sizes, positions)


def run(env, instance, policy):
    env.reset(instance)
    rewards = []
    while not env.done:
        _, r, _, _ = env.step(*policy.select(env))
        rewards.append(r)
    return rewards


def test_env__single_ends_when_nothing_fits():
    env = TapEnv(EnvConfig(target=Target.SINGLE))
    rewards = run(env, line_instance([[60, 60, 60]] * 3), LowestTop())
    m = env.metrics()
    assert (m.N_t, m.packed, m.delta_N_t) == (1, 1, None)
    assert m.C == pytest.approx(0.216)
    assert rewards == [pytest.approx(0.216)]


@pytest.mark.parametrize("target, n_t", [(Target.MULTI_LAST, 3), (Target.MULTI_ALL, 3)])
def test_env__multi_opens_a_container_when_nothing_fits(target, n_t):
    env = TapEnv(EnvConfig(target=target))
    rewards = run(env, line_instance([[60, 60, 60]] * 3), LowestTop())
    m = env.metrics()
    assert (m.N_t, m.packed, m.delta_N_t) == (n_t, 3, n_t - 1)
    assert rewards[:-1] == [0.0, 0.0] and rewards[-1] == pytest.approx(0.216)


def test_env__multi_all_returns_to_an_earlier_container():
    # Box 0 nearly fills container 1. Box 2 lies under box 1 in the source, and box 1 fits only a
    # fresh container, so container 2 opens; then box 2 is free and still fits beside box 0.
    sizes = np.array([[90, 90, 90], [90, 90, 90], [10, 10, 10]])
    positions = np.array([[200, 0, 0], [0, 0, 10], [0, 0, 0]])
    for target, container_of_small in ((Target.MULTI_ALL, 0), (Target.MULTI_LAST, 1)):
        env = TapEnv(EnvConfig(target=target))
        env.reset(Instance("under", sizes, positions))
        assert not env.observation.state_accessible[12:].any()
        for box in range(3):
            j, k = np.argwhere(env.observation.valid[6 * box:6 * box + 6])[0]
            _, _, _, info = env.step(6 * box + j, k)
        assert info["placed_in"] == container_of_small
        assert env.done and env.metrics().N_t == 2


def test_env__invalid_pair_is_refused():
    env = TapEnv()
    obs = env.reset(line_instance([[20, 20, 20]]))
    with pytest.raises(ValueError, match="not valid"):
        env.step(0, len(obs.ems))


def test_env__box_too_large_for_the_container_is_an_error():
    with pytest.raises(ValueError, match="box 1 of size \\[120, 10, 10\\]"):
        TapEnv().reset(line_instance([[10, 10, 10], [120, 10, 10]]))


def test_env__precedence_masks_a_box_under_another():
    sizes = np.array([[40, 40, 20], [40, 40, 20]])
    positions = np.array([[0, 0, 0], [0, 0, 20]])  # box 1 on box 0
    obs = TapEnv().reset(Instance("stack", sizes, positions))
    assert not obs.state_accessible[:6].any() and not obs.valid[:6].any()
    assert obs.state_accessible[6:].any()


def test_env__observation_shapes():
    env = TapEnv(EnvConfig(target=Target.MULTI_ALL))
    inst = make_instances("rand", 1, 20, 0)[0]
    obs = env.reset(inst)
    m = len(obs.ems)
    assert obs.state_sizes.shape == (120, 3) and obs.state_precedence.shape == (120, 2, 20)
    assert obs.valid.shape == (120, m) and obs.z_rest.shape == (120, m) and obs.ems.shape == (m, 6)
    assert obs.valid.dtype == bool and obs.ems_container.shape == (m,)


def test_env__four_packing_corners_push_the_box_into_each_bottom_corner_of_the_ems():
    """The packing-corner ablation (paper Table 11): every EMS is offered once per bottom corner; in
    the empty container the box goes into each of the container's four corners."""
    inst = line_instance([[30, 20, 10], [40, 40, 40]])
    dbl, four = TapEnv(EnvConfig()), TapEnv(EnvConfig(packing_corners=4))
    one, obs = dbl.reset(inst), four.reset(inst)
    assert not one.ems_corner.any()
    np.testing.assert_array_equal(obs.ems[obs.ems_corner == 0], one.ems)
    np.testing.assert_array_equal(obs.ems_corner, np.tile(np.arange(4), len(one.ems)))
    j = 0
    sx, sy, _ = obs.state_sizes[j]
    corners = []
    for k in np.flatnonzero(obs.valid[j]):
        corners.append(tuple(int(v) for v in obs.footprint(j, k)))
    assert sorted(corners) == sorted([(0, 0), (100 - sx, 0), (0, 100 - sy), (100 - sx, 100 - sy)])
    assert sorted(obs.corner_used(j, k) for k in np.flatnonzero(obs.valid[j])) == [0, 1, 2, 3]
    k = int(np.flatnonzero(obs.valid[j] & (obs.ems_corner == 3))[0])
    four.step(j, k)
    assert four.placements[0][0].position == (100 - sx, 100 - sy, 0)
    assert not four.observation.valid[:6].any()


def test_env__packing_corners_other_than_one_or_four_are_refused():
    with pytest.raises(ValueError, match="packing corners must be one of"):
        TapEnv(EnvConfig(packing_corners=2)).reset(line_instance([[30, 20, 10]]))


@pytest.mark.parametrize("target", list(Target))
def test_env__every_policy_packs_only_valid_stable_boxes(target):
    env = TapEnv(EnvConfig(target=target))
    for policy in (GreedyEMS(), MaxContact(), LowestTop(), RandomPolicy(3)):
        for inst in make_instances("rand", 2, 20, 5):
            run(env, inst, policy)
            m = env.metrics()
            placed = sum(len(c) for c in env.placements)
            assert placed == m.packed
            if target.multi:
                assert m.packed == 20
            for c in env.containers:  # the height map is exactly the placed boxes' tops
                rebuilt = np.zeros((100, 100), int)
                for p in c.placements:
                    x, y, z = p.position
                    assert rebuilt[x:x + p.extent[0], y:y + p.extent[1]].max() == z
                    rebuilt[x:x + p.extent[0], y:y + p.extent[1]] = z + p.extent[2]
                np.testing.assert_array_equal(rebuilt, c.heightmap)


def test_metrics__delta_counts_ideal_containers():
    m = episode_metrics([600_000, 500_000, 0], 1_000_000, 1_150_000, packed=5, total=5, multi=True)
    assert (m.N_t, m.delta_N_t) == (2, 0) and m.C == pytest.approx(0.55)


def test_env__restore_replays_containers_and_takes_a_perceived_source():
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST))
    inst = make_instances("rand", 1, 12, 2)[0]
    run(env, inst, GreedyEMS())
    packed = env.placements
    heightmaps = [c.heightmap.copy() for c in env.containers]
    sizes = np.array([[30, 20, 10], [10, 10, 10]])
    obs = env.restore(sizes, extract_precedence(sizes, np.array([[0, 0, 0], [50, 0, 0]])), packed)
    assert [c.placements for c in env.containers] == packed
    for c, h in zip(env.containers, heightmaps):
        np.testing.assert_array_equal(c.heightmap, h)
    assert obs.state_sizes.shape == (12, 3) and set(obs.ems_container) == {len(packed) - 1}
    held_only = np.zeros(12, bool)
    held_only[[10, 11]] = True  # box 1 held along its local Z: states 4 and 5
    obs = env.restore(sizes, extract_precedence(sizes, np.array([[0, 0, 0], [50, 0, 0]])), packed, held_only)
    assert set(np.nonzero(obs.valid)[0]) <= {10, 11} and obs.valid.any()


def test_env__restore_keeps_an_oversized_perceived_box_as_blocker_only():
    sizes = np.array([[30, 30, 30], [40, 40, 130]])  # box 1's hidden extent estimated far too long
    env = TapEnv()
    obs = env.restore(sizes, extract_precedence(sizes, np.array([[0, 0, 0], [60, 0, 0]])), [])
    assert not obs.valid[6:].any() and obs.valid[:6].any() and env.unpackable.tolist() == [1]
