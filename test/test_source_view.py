"""The cell's view of a TAP instance: only boxes whose top shows from above are known
(``tapnet_policy.source_view``, ``EnvConfig(observation="seen")``)."""
import numpy as np
import pytest

from tapnet_perception.precedence import extract_precedence
from tapnet_policy.env import EnvConfig, TapEnv
from tapnet_policy.features import features
from tapnet_policy.instances import Instance, make_instances
from tapnet_policy.settings import Target
from tapnet_policy.source_view import seen_from_above

# Box 0 on the floor, box 1 lying on it and covering it whole, box 2 beside them, box 3 on box 2
# covering all of it but a 10 x 3 strip (6 % of its 10 x 50 top), box 4 on the floor beside.
SIZES = np.array([[20, 20, 10], [20, 20, 10], [10, 50, 10], [10, 47, 10], [30, 30, 5]])
POSITIONS = np.array([[0, 0, 0], [0, 0, 10], [30, 0, 0], [30, 3, 10], [50, 0, 0]])


def test_seen_from_above__a_covered_top_is_hidden_until_what_covers_it_is_gone():
    alive = np.ones(5, bool)
    assert seen_from_above(SIZES, POSITIONS, alive).tolist() == [False, True, False, True, True]
    # 6 % of box 2 shows: seen at a 5 % threshold, not at the default 10 %
    assert seen_from_above(SIZES, POSITIONS, alive, share=0.05)[2]
    alive[[1, 3]] = False
    assert seen_from_above(SIZES, POSITIONS, alive).tolist() == [True, False, True, False, True]


def test_seen_observation__the_network_reads_only_seen_boxes_normalised_by_their_count():
    instance = Instance("stack", SIZES, POSITIONS)
    full, seen = TapEnv(EnvConfig(target=Target.MULTI_LAST)), TapEnv(EnvConfig(target=Target.MULTI_LAST,
                                                                                observation="seen"))
    full.reset(instance), seen.reset(instance)
    assert len(features(full).boxes) == 5 and full.known_count == 5
    f = features(seen)
    assert len(f.boxes) == 3 and seen.known_count == 3
    assert f.global_[0] == 1.0  # as in the cell's restored state: every known box is still in the source
    assert set(f.state_index // 6) == {1, 3, 4}
    # hidden boxes are never chosen: the validity mask offers only known boxes' states
    assert not seen.observation.state_accessible.reshape(5, 6)[[0, 2]].any()
    j = int(np.flatnonzero(seen.observation.valid.any(axis=1) & (np.arange(30) // 6 == 1))[0])
    seen.step(j, int(np.flatnonzero(seen.observation.valid[j])[0]))
    assert set(features(seen).state_index // 6) == {0, 3, 4}


@pytest.mark.parametrize("observation", ["full", "seen"])
def test_seen_observation__packs_every_box_and_full_is_the_alive_set(observation):
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST, observation=observation))
    for inst in make_instances("rand", 3, 20, seed=5):
        env.reset(inst)
        while not env.done:
            if observation == "full":
                assert (env.known == env.alive).all() and env.known_count == env.n
            else:
                assert not (env.known & ~env.alive).any() and env.known.any()
            j, k = map(int, np.argwhere(env.observation.valid)[0])
            env.step(j, k)
        assert env.metrics().packed == 20


def test_observation__unknown_name_is_refused():
    with pytest.raises(ValueError, match="observation 'all' is not one of"):
        EnvConfig(observation="all")


def test_stop_revealing__a_rollout_copy_packs_only_the_boxes_known_when_it_started():
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST, observation="seen"))
    env.reset(Instance("stack", SIZES, POSITIONS))
    env.stop_revealing()
    while not env.done:
        j, k = map(int, np.argwhere(env.observation.valid)[0])
        env.step(j, k)
    assert set(np.flatnonzero(~env.alive)) == {1, 3, 4}  # boxes 0 and 2, under them, stay unseen
    assert len(env.containers) == 1 and not env.stuck  # it ends where the known boxes end


def test_stop_revealing__a_restored_copy_packs_no_box_of_guessed_size():
    sizes = np.array([[20, 20, 10], [30, 30, 10], [10, 10, 40]])
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST))
    env.restore(sizes, extract_precedence(sizes, np.array([[0, 0, 0], [40, 0, 0], [80, 0, 0]])), [[]],
                sure=np.array([True, False, True]))
    assert env.known.all() and len(features(env).boxes) == 3  # the decision itself reads every box
    env.stop_revealing()
    while not env.done:
        j, k = map(int, np.argwhere(env.observation.valid)[0])
        env.step(j, k)
    assert env.alive.tolist() == [False, True, False] and not env.stuck
