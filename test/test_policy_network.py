"""The TAP-Net++ network and its input features: shapes, masking, variable sizes, the critic."""
import numpy as np
import pytest
import torch

from tapnet_policy.baselines import RandomPolicy
from tapnet_policy.contact import gap_volumes, pair_contacts, placements
from tapnet_policy.env import EnvConfig, TapEnv
from tapnet_policy.features import BOX_FEATURES, STATE_FEATURES, collate, features
from tapnet_policy.instances import make_instances
from tapnet_policy.learned import argmax_pair
from tapnet_policy.network import Actor, NetworkConfig, TapNetPP
from tapnet_policy.settings import Target

torch.set_num_threads(1)


def seeded_states(count: int, n_boxes: int = 12, seed: int = 0, target=Target.MULTI_LAST):
    """``count`` environment states (as features) met along random-policy episodes."""
    env, policy, out = TapEnv(EnvConfig(target=target)), RandomPolicy(seed), []
    for inst in make_instances("rand", count, n_boxes, seed):
        env.reset(inst)
        while not env.done and len(out) < count:
            out.append(features(env))
            if policy.rng.random() < 0.5:
                break
            env.step(*policy.select(env))
        if len(out) == count:
            return out
    raise AssertionError("not enough states")


def net(seed=0, **config):
    torch.manual_seed(seed)
    return TapNetPP(NetworkConfig(**config)).eval()


def test_features__rows_are_the_alive_states_of_the_env():
    env = TapEnv()
    env.reset(make_instances("rand", 1, 6, 3)[0])
    j, k = RandomPolicy(1).select(env)
    env.step(j, k)
    f = features(env)
    alive = [b for b in range(6) if b != j // 6]
    assert f.states.shape == (30, STATE_FEATURES)
    assert f.boxes.shape == (5, BOX_FEATURES)
    assert f.state_index.tolist() == [s for s in range(36) if s // 6 != j // 6]
    assert f.box_index.tolist() == [b for b in range(5) for _ in range(6)]
    np.testing.assert_array_equal(f.valid, env.observation.valid[f.state_index])
    # Row 0 is P^M, rows 1-3 the access rows of the states standing on X, Y, Z.
    p = env.observation.state_precedence
    np.testing.assert_array_equal(f.precedence[:, 0], p[6 * np.array(alive), 0][:, alive])
    np.testing.assert_array_equal(f.precedence[:, 3], p[6 * np.array(alive) + 4, 1][:, alive])


def test_features__contact_and_gap_columns_hold_each_valid_pairs_values_and_zero_elsewhere():
    env = TapEnv()
    env.reset(make_instances("rand", 1, 8, 2)[0])
    for _ in range(3):
        env.step(*RandomPolicy(2).select(env))
    f = features(env)
    r, k = np.nonzero(f.valid)
    bottom, side = pair_contacts(env, f.state_index[r], k)
    ext = env.observation.state_sizes[f.state_index[r]]
    np.testing.assert_allclose(f.pairs[r, k, 6], bottom / (ext[:, 0] * ext[:, 1]), rtol=1e-6)
    np.testing.assert_allclose(f.pairs[r, k, 7], side / (2 * ext[:, 2] * (ext[:, 0] + ext[:, 1])),
                               rtol=1e-6)
    np.testing.assert_allclose(f.pairs[r, k, 8], (bottom + side) / 100 ** 2, rtol=1e-6)
    gap = gap_volumes(*placements(env, f.state_index[r], k))
    np.testing.assert_allclose(f.pairs[r, k, 9], gap / ext.prod(axis=1), rtol=1e-6)
    np.testing.assert_allclose(f.pairs[r, k, 10], gap / 100 ** 3, rtol=1e-6)
    assert f.pairs[r, k, 9].any()  # some placement of this mid-episode state seals a gap
    assert (f.pairs[r, k, 6] > 0).all()  # a valid placement rests on something
    assert not f.pairs[~f.valid][:, 6:].any()


def test_features__ems_rows_carry_their_packing_corner():
    env = TapEnv(EnvConfig(packing_corners=4))
    env.reset(make_instances("rand", 1, 8, 2)[0])
    env.step(*RandomPolicy(2).select(env))
    f, corner = features(env), env.observation.ems_corner
    np.testing.assert_array_equal(f.ems[:, -2:], np.stack([corner & 1, corner >> 1], axis=1))
    assert set(corner.tolist()) == {0, 1, 2, 3}


def test_network__invalid_pairs_have_exactly_zero_probability():
    feats = seeded_states(6)
    x = collate(feats)
    logits, value = net()(**x)
    p = logits.softmax(-1).view(x["valid"].shape)
    assert value.shape == (6,)
    assert torch.all(p[~x["valid"]] == 0.0)
    assert torch.all(p[x["valid"]] > 0.0)
    torch.testing.assert_close(p.sum((1, 2)), torch.ones(6))


@pytest.mark.parametrize("n_boxes", [3, 20, 50])
def test_network__one_model_serves_any_box_and_ems_count(n_boxes):
    f = seeded_states(1, n_boxes=n_boxes)[0]
    logits, _ = net()(**collate([f]))
    assert logits.shape == (1, 6 * n_boxes * len(f.ems))
    j, k = argmax_pair(Actor(net()), f)
    assert f.valid[f.row_of(j), k]


def test_network__padding_a_state_into_a_batch_changes_nothing():
    feats = seeded_states(5, n_boxes=10) + seeded_states(2, n_boxes=25, seed=1)
    model = net()
    batch_logits, batch_values = model(**collate(feats))
    m = max(len(f.ems) for f in feats)
    for i, f in enumerate(feats):
        alone, value = model(**collate([f]))
        ns, mf = f.valid.shape
        padded = batch_logits[i].view(-1, m)[:ns, :mf].flatten()
        torch.testing.assert_close(padded, alone[0], rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(batch_values[i], value[0], rtol=1e-4, atol=1e-5)


def test_critic__changing_the_precedence_changes_the_value():
    f = seeded_states(1, n_boxes=12)[0]
    x = collate([f])
    model = net()
    with torch.no_grad():
        _, value = model(**x)
        _, cleared = model(**{**x, "precedence": torch.zeros_like(x["precedence"])})
        _, same = model(**{**x, "precedence": x["precedence"].clone()})
    assert f.precedence.any()
    assert abs(float(value - cleared)) > 1e-6
    assert float(value - same) == 0.0


def test_network__without_feasibility_the_logits_are_the_matching_scores():
    f = seeded_states(1)[0]
    x = collate([f])
    model = net(dim=64, feasibility=False, rest_term=False)
    logits, _ = model(**x)
    _, s, t = model.encode(x["boxes"], x["box_mask"], x["precedence"], x["states"], x["box_index"],
                           x["ems"], x["ems_mask"])
    matching = (s @ t.transpose(1, 2) / 8.0).flatten(1)  # sqrt(D) = sqrt(64)
    valid = x["valid"].flatten(1)
    torch.testing.assert_close(logits[valid], matching[valid])


def test_network__without_precedence_attention_only_the_precedence_input_stops_mattering():
    """The ablation's network: the precedence tensor no longer reaches the box embeddings."""
    f = seeded_states(1, n_boxes=12)[0]
    x = collate([f])
    cleared = {**x, "precedence": torch.zeros_like(x["precedence"])}
    blind, seeing = net(precedence_attention=False), net()
    with torch.no_grad():
        blind_boxes = blind.encode_boxes(x["boxes"], x["box_mask"], x["precedence"])
        torch.testing.assert_close(blind_boxes, blind.encode_boxes(cleared["boxes"], cleared["box_mask"],
                                                                   cleared["precedence"]))
        assert not torch.allclose(seeing.encode_boxes(x["boxes"], x["box_mask"], x["precedence"]),
                                  seeing.encode_boxes(cleared["boxes"], cleared["box_mask"],
                                                      cleared["precedence"]))
