"""Instance-group advantages for PPO (``--advantage group``), beyond the paper.

With GAE the advantage of a whole episode is roughly its final ``C`` minus what the critic expected
of that instance, and how well a random instance can be packed at all varies far more (``C`` 0.6 to
0.85 on RAND) than the few hundredths that separate a good choice from a slightly worse one. A
learned critic has to predict that instance difficulty from the state, and whatever it misses is
noise in every advantage. Packing the same instance several times removes it: ``group_size``
environments get one instance, each samples its own episode from the policy, and an episode's
advantage is its final ``C`` minus the mean ``C`` of the group's other episodes (the leave-one-out
baseline of RLOO, Kool et al. 2019; POMO, Kwon et al. 2020, shares a baseline the same way; GRPO,
Shao et al. 2024, is this with PPO's clipped objective). With ``--reward fill-squared`` the episode's
return, its final mean squared fill, takes the place of ``C``. Every step of an episode gets the
episode's advantage, so no critic is needed; it is still trained on the returns-to-go so that a
run can switch back to GAE.

Measured (README, *Shipped models*): it does not lift PPO's plateau. Fine-tuning the shipped RAND
single model for 40 minutes (step size 1e-4, groups of 8) side by side with the same fine-tune by
GAE: benchmark ``C`` 0.726 ± 0.006 against 0.736 ± 0.006 (200 instances, seed 0), so the critic's
misjudged instance difficulty is not what holds the policy at about 0.74.
"""
from __future__ import annotations

import numpy as np
import torch

from .env_pool import EnvPool
from .features import collate, to_pairs


def leave_one_out_advantages(finals: np.ndarray, group_size: int) -> np.ndarray:
    """Each episode's return (its final ``C`` under the default reward) minus the mean of the other
    episodes of its group.

    ``finals (E,)`` holds groups of ``group_size`` consecutive episodes of one instance each.
    """
    if group_size < 2 or len(finals) % group_size:
        raise ValueError(f"{len(finals)} episodes do not make groups of {group_size} (at least 2)")
    groups = np.asarray(finals, float).reshape(-1, group_size)
    others = (groups.sum(axis=1, keepdims=True) - groups) / (group_size - 1)
    return (groups - others).reshape(-1)


def instance_keys(seed: int, update: int, num_envs: int, group_size: int) -> list[tuple[int, ...]]:
    """The instance seed of each environment in update ``update``: one per group, never reused."""
    return [(seed, 13, update, e // group_size) for e in range(num_envs)]


def group_rollout(net, pool: EnvPool, num_envs: int, group_size: int, seed: int, update: int) -> dict:
    """One sampled episode in every environment of ``pool``, groups packing the same instance.

    Returns the transitions flattened over environments and steps: ``batch`` (features),
    ``rows_k``, ``logprobs``, ``advantages``, ``returns`` (returns-to-go), and ``finals``, the
    ``(C, N_t, delta N_t)`` of every episode.
    """
    feats = pool.reset_instances(instance_keys(seed, update, num_envs, group_size))
    steps = [[] for _ in range(num_envs)]  # per environment: (features, row_k, logprob, reward)
    finals = [None] * num_envs
    while live := [e for e in range(num_envs) if finals[e] is None]:
        live_feats = [feats[e] for e in live]
        with torch.no_grad():
            logits, _ = net(**collate(live_feats))
        dist = torch.distributions.Categorical(logits=logits)  # -inf pairs are never drawn
        flat = dist.sample()
        logprobs = dist.log_prob(flat)
        rows_k, env_actions = to_pairs(flat, live_feats)
        actions = [None] * num_envs
        for i, e in enumerate(live):
            actions[e] = env_actions[i]
        transitions = pool.step(actions)
        for i, e in enumerate(live):
            t = transitions[e]
            steps[e].append((feats[e], rows_k[i], logprobs[i], t.reward))
            feats[e] = t.features
            if t.done:
                finals[e] = t.final
    returns_to_go = [np.cumsum(np.array([s[3] for s in episode])[::-1])[::-1] for episode in steps]
    advantages = leave_one_out_advantages(np.array([r[0] for r in returns_to_go]), group_size)
    out = {"batch": [], "rows_k": [], "logprobs": [], "advantages": [], "returns": [], "finals": finals}
    for e, episode in enumerate(steps):
        for (f, row_k, logprob, _), ret in zip(episode, returns_to_go[e]):
            out["batch"].append(f)
            out["rows_k"].append(row_k)
            out["logprobs"].append(logprob)
            out["advantages"].append(advantages[e])
            out["returns"].append(ret)
    out["logprobs"] = torch.stack(out["logprobs"])
    out["advantages"] = torch.tensor(out["advantages"], dtype=torch.float32)
    out["returns"] = torch.tensor(out["returns"], dtype=torch.float32)
    return out
