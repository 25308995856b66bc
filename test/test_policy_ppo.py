"""The trainer: advantage estimation, the environment pool's reward, search distillation, tiny runs."""
import csv

import numpy as np
import pytest
import torch

from tapnet_policy import expert_iteration, group_advantage, ppo
from tapnet_policy.baselines import MaxContact
from tapnet_policy.env import EnvConfig, TapEnv
from tapnet_policy.env_pool import EnvPool
from tapnet_policy.generators import generate, source_layout
from tapnet_policy.instances import Instance
from tapnet_policy.network import Actor, NetworkConfig, TapNetPP
from tapnet_policy.learned import argmax_pair
from tapnet_policy.metrics import fill_squared
from tapnet_policy.search import search_pair
from tapnet_policy.policy_io import load_policy
from tapnet_policy.settings import Target

torch.set_num_threads(1)


def test_gae__hand_computed_advantages_and_returns():
    rewards = torch.tensor([[0.1], [0.2], [0.3]])
    values = torch.tensor([[0.5], [0.4], [0.2]])
    dones = torch.tensor([[0.0], [1.0], [0.0]])
    advantages, returns = ppo.gae(rewards, values, dones, torch.tensor([0.7]), gamma=1.0, lam=0.5)
    torch.testing.assert_close(advantages.flatten(), torch.tensor([-0.1, -0.2, 0.8]))
    torch.testing.assert_close(returns.flatten(), torch.tensor([0.4, 0.2, 1.0]))


def _random_actions(pool_feats, rng):
    actions = []
    for f in pool_feats:
        rows, ks = np.nonzero(f.valid)
        pick = rng.integers(len(rows))
        actions.append(f.env_action(rows[pick], ks[pick]))
    return actions


def _finished_episodes(pool, count, seed):
    """``(return, C)`` of the first ``count`` episodes ``pool`` finishes under seeded random actions."""
    feats, rng = pool.reset(), np.random.default_rng(seed)
    sums, finals = np.zeros(len(feats)), []
    while len(finals) < count:
        transitions = pool.step(_random_actions(feats, rng))
        for e, t in enumerate(transitions):
            sums[e] += t.reward
            if t.done:
                finals.append((sums[e], t.final[0]))
                sums[e] = 0.0
        feats = [t.features for t in transitions]
    return np.array(finals[:count]).T


def test_env_pool__episode_rewards_sum_to_the_final_compactness():
    pool = EnvPool("rand", 10, EnvConfig(target=Target.MULTI_LAST), num_envs=3, num_workers=0, seed=2)
    total, final = _finished_episodes(pool, 6, seed=0)
    np.testing.assert_allclose(total, final, atol=1e-9)
    assert np.all((final > 0.2) & (final <= 1.0))


def test_fill_squared__mean_squared_fill_of_the_used_containers():
    assert fill_squared([50, 30, 0], 100) == pytest.approx((0.25 + 0.09) / 2)
    assert fill_squared([], 100) == 0.0


def test_env_pool__fill_squared_returns_rank_packings_that_compactness_ties():
    single = EnvPool("rand", 8, EnvConfig(target=Target.SINGLE), num_envs=2, num_workers=0, seed=3,
                     reward="fill-squared")
    ret, c = _finished_episodes(single, 4, seed=1)
    np.testing.assert_allclose(ret, c ** 2, atol=1e-9)  # one container: the fill squared
    multi = EnvPool("rand", 10, EnvConfig(target=Target.MULTI_LAST), num_envs=3, num_workers=0, seed=2,
                    reward="fill-squared")
    ret, c = _finished_episodes(multi, 6, seed=0)
    assert np.all(ret >= c ** 2 - 1e-9) and np.all(ret <= c + 1e-9)
    assert np.any(ret > c ** 2 + 1e-3)  # unequal fills score above C squared
    with pytest.raises(ValueError, match="reward 'volume'"):
        EnvPool("rand", 8, EnvConfig(), num_envs=1, num_workers=0, seed=0, reward="volume")


def test_env_pool__a_worker_process_steps_the_same_episodes_as_the_trainer_process():
    config = EnvConfig(target=Target.SINGLE)
    local = EnvPool("rand", 8, config, num_envs=2, num_workers=0, seed=4)
    remote = EnvPool("rand", 8, config, num_envs=2, num_workers=1, seed=4)
    try:
        a, b = local.reset(), remote.reset()
        for _ in range(3):
            np.testing.assert_array_equal(a[1].boxes, b[1].boxes)
            actions = _random_actions(a, np.random.default_rng(1))
            a = [t.features for t in local.step(actions)]
            b = [t.features for t in remote.step(actions)]
    finally:
        remote.close()


def test_tapnet_train__smoke_run_writes_checkpoint_log_curve_and_export_then_resumes(tmp_path):
    run, model = tmp_path / "run", tmp_path / "models" / "m.pt"
    common = ["--setting", "rand-multi-last", "--boxes", "8", "--num-envs", "4", "--rollout-steps", "8",
              "--minibatch-size", "16", "--num-workers", "0", "--eval-every", "2",
              "--eval-instances", "2", "--run-dir", str(run), "--minutes", "2"]
    assert ppo.main(common + ["--max-updates", "2", "--bc-minutes", "0.05", "--export", str(model)]) == 0
    assert {p.name for p in run.iterdir()} == {"checkpoint.pt", "best.pt", "log.csv", "curve.png"}
    assert load_policy(str(model)).meta["ppo_updates"] == 2
    with open(run / "log.csv", "a", newline="") as f:  # logged after the checkpoint, then a crash
        csv.DictWriter(f, ppo.LOG_FIELDS).writerow({"phase": "ppo", "update": 3, "minutes": 9})
    assert ppo.main(common + ["--max-updates", "3", "--resume", "--learning-rate", "1e-4"]) == 0
    with open(run / "log.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["phase"] == "ppo"]
    assert [int(r["update"]) for r in rows] == [1, 2, 3]
    saved = torch.load(run / "checkpoint.pt", weights_only=False)["optimizer"]["param_groups"]
    assert [g["lr"] for g in saved] == [1e-4]  # the resume's step size, not the first run's
    assert rows[1]["val_C"] and float(rows[1]["val_C"]) > 0


def test_tapnet_train__anneal_lr_decays_the_step_size_towards_zero_over_the_budget(tmp_path):
    run = tmp_path / "run"
    assert ppo.main(["--setting", "rand-single", "--boxes", "6", "--num-envs", "2", "--rollout-steps", "4",
                     "--minibatch-size", "8", "--num-workers", "0", "--eval-every", "100",
                     "--eval-instances", "1", "--run-dir", str(run), "--minutes", "5", "--max-updates", "4",
                     "--learning-rate", "1e-3", "--anneal-lr"]) == 0
    with open(run / "log.csv", newline="") as f:
        rates = [float(r["learning_rate"]) for r in csv.DictReader(f) if r["phase"] == "ppo"]
    assert 0.9e-3 < rates[0] <= 1e-3  # a few seconds of the five minutes are gone (logged to 3 digits)
    assert rates[1:] == pytest.approx([0.75e-3, 0.5e-3, 0.25e-3])  # the four updates are the nearer end


def test_tapnet_train__weight_average_is_the_moving_average_of_the_ppo_weights_across_a_resume(tmp_path):
    run, decay = tmp_path / "run", 0.75
    common = ["--setting", "rand-single", "--boxes", "6", "--num-envs", "2", "--rollout-steps", "4",
              "--minibatch-size", "8", "--num-workers", "0", "--eval-every", "1", "--eval-instances", "1",
              "--run-dir", str(run), "--minutes", "2", "--weight-average", str(decay)]
    assert ppo.main(common + ["--max-updates", "1"]) == 0
    first = torch.load(run / "checkpoint.pt", weights_only=False)
    for name, value in first["model"].items():  # the average starts at the first update's weights
        torch.testing.assert_close(first["average"]["module." + name], value)
    assert ppo.main(common + ["--max-updates", "2", "--resume"]) == 0
    second = torch.load(run / "checkpoint.pt", weights_only=False)
    assert int(second["average"]["n_averaged"]) == 2
    moved = 0
    for name, value in second["model"].items():
        expected = decay * first["model"][name] + (1 - decay) * value
        torch.testing.assert_close(second["average"]["module." + name], expected)
        moved += not torch.equal(value, first["model"][name])
    assert moved  # the second update changed the raw weights, so the average is not just a copy
    best = torch.load(run / "best.pt")  # the better validated of the two averages, never raw weights
    averages = [{n: ckpt["average"]["module." + n] for n in best} for ckpt in (first, second)]
    assert any(all(torch.equal(best[n], a[n]) for n in best) for a in averages)
    with pytest.raises(ValueError, match="--weight-average 1.0"):
        ppo.Args(weight_average=1.0)


def test_tapnet_train__search_distillation_follows_ppo_and_its_labels_are_valid_search_choices(tmp_path):
    run, model = tmp_path / "run", tmp_path / "models" / "m.pt"
    assert ppo.main(["--setting", "rand-single", "--boxes", "6", "--num-envs", "2", "--rollout-steps", "4",
                     "--minibatch-size", "8", "--num-workers", "1", "--eval-every", "2",
                     "--eval-instances", "2", "--run-dir", str(run), "--minutes", "5",
                     "--distill-minutes", "4", "--max-updates", "1", "--max-distill-rounds", "2",
                     "--distill-episodes", "2", "--export", str(model)]) == 0
    with open(run / "log.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["phase"], r["update"]) for r in rows] == [("ppo", "1"), ("distill", "1"), ("distill", "2")]
    assert all(0 <= float(r["agreement"]) <= 1 and float(r["search_C"]) > 0 for r in rows[1:])
    meta = load_policy(str(model)).meta
    assert meta["distill_rounds"] == 2 and meta["distill_states"] == int(rows[-1]["steps"]) > 0
    assert meta["command"].startswith("tapnet-train --setting rand-single")


def test_expert_iteration__labels_are_the_search_choice_of_a_valid_pair():
    net = TapNetPP(NetworkConfig(dim=16, heads=2))
    job = expert_iteration.Job({k: v.clone() for k, v in net.state_dict().items()}, NetworkConfig(dim=16, heads=2),
                               "rand", 6, EnvConfig(target=Target.MULTI_LAST), 3, [[5, 1]], [True])
    out = expert_iteration.play(job)
    assert len(out.states) == 6 and len(out.search_C) == 1 and out.argmax_C == []
    env = TapEnv(job.config)
    sizes = generate("rand", 6, np.random.default_rng([5, 1]))
    env.reset(Instance("x", sizes, source_layout(sizes)))
    scorer = Actor(net.eval())
    for feats, (row, k) in out.states:
        assert feats.valid[row, k]
        j = int(feats.state_index[row])
        assert (j, k) == search_pair(scorer, env, 3)
        env.step(j, k)
    assert env.done and env.metrics().C == out.search_C[0]


def test_expert_iteration__opening_labels_search_the_first_placements_and_argmax_after():
    net = TapNetPP(NetworkConfig(dim=16, heads=2))
    config = EnvConfig(target=Target.MULTI_LAST)
    job = expert_iteration.Job({k: v.clone() for k, v in net.state_dict().items()}, NetworkConfig(dim=16, heads=2),
                               "rand", 8, config, 3, [[6, 2]], [True], opening=1)
    out = expert_iteration.play(job)
    env = TapEnv(config)
    sizes = generate("rand", 8, np.random.default_rng([6, 2]))
    env.reset(Instance("x", sizes, source_layout(sizes)))
    scorer = Actor(net.eval())
    for feats, (row, k) in out.states:
        pair = (int(feats.state_index[row]), k)
        opening = len(env.containers[-1].placements) == 0
        assert pair == (search_pair(scorer, env, 3) if opening else argmax_pair(scorer, feats))
        env.step(*pair)
    assert env.done and env.metrics().C == out.search_C[0]


def test_args__distillation_needs_pair_actions_and_a_budget_inside_the_run():
    with pytest.raises(ValueError, match="needs --action pair"):
        ppo.Args(action="state", distill_minutes=1, minutes=5)
    with pytest.raises(ValueError, match="must be in"):
        ppo.Args(distill_minutes=5, minutes=5)
    with pytest.raises(ValueError, match="is not one of"):
        ppo.Args(action="ems")


def test_args__behaviour_cloning_teacher_is_a_known_heuristic_the_action_can_follow():
    with pytest.raises(ValueError, match="is not one of"):
        ppo.Args(bc_teacher="best-fit")
    with pytest.raises(ValueError, match="can only clone greedy-ems"):
        ppo.Args(action="state", bc_teacher="max-contact")


def test_args__packing_corners_are_one_or_four():
    with pytest.raises(ValueError, match="--packing-corners 2 is not one of"):
        ppo.Args(packing_corners=2)
    assert ppo.Args(packing_corners=4).env_config.packing_corners == 4


def test_env_pool__expert_is_the_named_heuristic():
    pool = EnvPool("rand", 8, EnvConfig(), num_envs=2, num_workers=0, seed=3, expert="max-contact")
    pool.reset()
    assert pool.expert_actions() == [MaxContact().select(env) for env in pool._local.envs]


def test_leave_one_out_advantages__each_episode_against_the_rest_of_its_group():
    adv = group_advantage.leave_one_out_advantages(np.array([0.5, 0.7, 0.9, 0.6, 0.6, 0.6]), 3)
    np.testing.assert_allclose(adv, [-0.3, 0.0, 0.3, 0.0, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="do not make groups of 4"):
        group_advantage.leave_one_out_advantages(np.zeros(6), 4)
    with pytest.raises(ValueError, match="at least 2"):
        group_advantage.leave_one_out_advantages(np.zeros(6), 1)


def test_group_rollout__groups_pack_one_instance_and_steps_carry_their_episode_advantage():
    torch.manual_seed(0)
    net = TapNetPP(NetworkConfig(dim=16, heads=2))
    pool = EnvPool("rand", 6, EnvConfig(target=Target.SINGLE), num_envs=4, num_workers=0, seed=2)
    first = pool.reset_instances(group_advantage.instance_keys(2, 0, 4, 2))
    np.testing.assert_array_equal(first[0].boxes, first[1].boxes)
    assert not np.array_equal(first[0].boxes, first[2].boxes)
    r = group_advantage.group_rollout(net, pool, 4, 2, seed=2, update=0)
    finals = np.array([f[0] for f in r["finals"]])
    assert len(r["batch"]) == len(r["rows_k"]) == len(r["logprobs"]) == len(r["advantages"])
    np.testing.assert_array_equal(r["batch"][0].boxes, first[0].boxes)  # the episode starts there
    expected = group_advantage.leave_one_out_advantages(finals, 2)
    np.testing.assert_allclose(expected.reshape(2, 2).sum(axis=1), 0, atol=1e-12)
    # transitions run environment by environment: the first is env 0's first step, the last env 3's last
    assert float(r["advantages"][0]) == pytest.approx(expected[0])
    assert float(r["advantages"][-1]) == pytest.approx(expected[3])
    assert float(r["returns"][0]) == pytest.approx(finals[0], rel=1e-5)  # return-to-go of step 0: C
    for feats, (row, k) in zip(r["batch"], r["rows_k"]):
        assert feats.valid[row, k]


def test_args__group_advantage_needs_groups_that_divide_the_environments():
    with pytest.raises(ValueError, match="must be at least 2 and divide"):
        ppo.Args(advantage="group", num_envs=10, group_size=4)
    with pytest.raises(ValueError, match="is not one of"):
        ppo.Args(advantage="vtrace")


def test_tapnet_train__group_advantage_run_logs_whole_episodes_and_records_it(tmp_path):
    run, model = tmp_path / "run", tmp_path / "m.pt"
    assert ppo.main(["--setting", "rand-single", "--boxes", "6", "--num-envs", "4", "--advantage", "group",
                     "--group-size", "2", "--minibatch-size", "8", "--num-workers", "1",
                     "--eval-every", "2", "--eval-instances", "2", "--run-dir", str(run),
                     "--minutes", "2", "--max-updates", "2", "--export", str(model)]) == 0
    with open(run / "log.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["phase"] == "ppo"]
    assert len(rows) == 2 and all(0 < float(r["train_C"]) <= 1 for r in rows)
    meta = load_policy(str(model)).meta
    assert (meta["advantage"], meta["group_size"]) == ("group", 2)
    assert meta["ppo_transitions"] == int(rows[-1]["steps"]) >= 2 * 4  # at least one box an episode
