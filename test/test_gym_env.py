"""The gymnasium wrapper: spaces, padding and a full episode."""
import numpy as np
import pytest

from tapnet_policy.env import EnvConfig
from tapnet_policy.gym_env import TapGymEnv
from tapnet_policy.settings import Target


def test_gym_env__observations_lie_in_the_declared_space():
    # gymnasium's check_env steps random actions, which a masked action space refuses, so check
    # the spaces directly on every observation of an episode.
    env = TapGymEnv(n_boxes=8, max_boxes=10, max_ems=64)
    obs, _ = env.reset(seed=1)
    done = False
    while not done:
        assert env.observation_space.contains(obs)
        obs, _, done, _, _ = env.step(np.argwhere(obs["valid"])[-1])
    assert env.observation_space.contains(obs)


def test_gym_env__episode_with_padding_ends_with_metrics():
    env = TapGymEnv(EnvConfig(target=Target.MULTI_LAST), n_boxes=12, max_boxes=16, max_ems=48)
    obs, _ = env.reset(seed=3)
    assert obs["state_mask"][:72].all() and not obs["state_mask"][72:].any()
    assert obs["valid"][72:].sum() == 0 and obs["state_precedence"][:, :, 12:].sum() == 0
    done, steps = False, 0
    while not done:
        j, k = np.argwhere(obs["valid"])[0]
        assert obs["ems_mask"][k] == 1
        obs, reward, done, truncated, info = env.step((j, k))
        steps += 1
        assert not truncated and (reward == 0.0) != done
    assert steps == 12 and info["packed"] == 12 and info["N_t"] >= 1 and reward == pytest.approx(info["C"])


def test_gym_env__same_seed_same_instance():
    a, _ = TapGymEnv().reset(seed=5)
    b, _ = TapGymEnv().reset(seed=5)
    np.testing.assert_array_equal(a["state_sizes"], b["state_sizes"])


def test_gym_env__action_on_padding_is_refused():
    env = TapGymEnv(n_boxes=4, max_boxes=4, max_ems=16)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="padding"):
        env.step((0, 15))
