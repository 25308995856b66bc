"""Policy-guided search at decision time (beyond the paper): greedy rollouts from the top-k pairs.

At every decision the ``k`` valid pairs with the highest logits are each tried on a copy of the
environment, which is then packed to the end by argmax decoding; the pair whose rollout ends with
the highest compactness ``C`` (in the multi settings: fewest containers first, then ``C``) is played.
With ``k = 1`` this is plain argmax. The cost grows as ``k`` times the remaining episode length.
"""
from __future__ import annotations

import copy

import torch

from .env import TapEnv
from .features import collate, features
from .learned import Scorer, argmax_pair, no_feasible_placement


def top_pairs(scorer: Scorer, env: TapEnv, k: int) -> list[tuple[int, int]]:
    """The up to ``k`` valid environment pairs ``(j, m)`` with the highest logits, best first."""
    feats = features(env)
    if not feats.valid.any():
        raise no_feasible_placement()
    with torch.no_grad():
        logits = scorer(**collate([feats]))[0]
    best = torch.topk(logits, min(k, int(feats.valid.sum()))).indices
    return [feats.env_action(*divmod(int(a), feats.valid.shape[1])) for a in best]


def rollout_score(scorer: Scorer, env: TapEnv) -> tuple[float, float]:
    """Pack ``env`` (a copy) to the end by argmax; the sort key ``(-N_t, C)`` of the final state."""
    while not env.done:
        env.step(*argmax_pair(scorer, features(env)))
    m = env.metrics()
    return (-m.N_t if env.config.target.multi else 0, m.C)


class RolloutSearch:
    """Benchmark policy: the best of ``k`` argmax rollouts (ties to the higher logit)."""

    def __init__(self, scorer: Scorer, k: int, name: str):
        if k < 1:
            raise ValueError(f"search budget k must be at least 1, got {k}")
        self.scorer, self.k, self.name = scorer, k, name

    def select(self, env: TapEnv) -> tuple[int, int]:
        candidates = top_pairs(self.scorer, env, self.k)
        if len(candidates) == 1:
            return candidates[0]
        scores = []
        for pair in candidates:
            trial = copy.deepcopy(env)
            trial.step(*pair)
            scores.append(rollout_score(self.scorer, trial))
        return candidates[max(range(len(candidates)), key=lambda i: (scores[i], -i))]
