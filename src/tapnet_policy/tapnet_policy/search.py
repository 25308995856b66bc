"""Policy-guided search at decision time (beyond the paper): greedy rollouts from the top-k pairs.

At every decision the ``k`` valid pairs with the highest logits are each tried on a copy of the
environment, which is then packed to the end by argmax decoding; the pair whose rollout ends with
the best final packing (:func:`final_key`) is played.
With ``k = 1`` this is plain argmax. The cost grows as ``k`` times the remaining episode length;
a ``horizon`` stops every rollout after that many argmax steps and ranks where it got to, which
bounds a decision's cost by ``k`` times the horizon whatever the number of boxes. A rollout copy
stops revealing (:meth:`~tapnet_policy.env.TapEnv.stop_revealing`): it packs only the boxes known at
the decision, and of those only the ones of sure size, as the cell knows them.

The search can be limited to each container's opening: its first ``opening`` placements, argmax
after them. That is where its gain lies (``tools/search_gain_by_step.py``): the first box decides the
layer the rest is built on, and a network choosing it sees only the empty container and the boxes,
while a rollout sees how the rest would fit. Searching there alone costs a few rollouts per
container instead of a few per box.
"""
from __future__ import annotations

import copy

import torch

from .env import TapEnv
from .features import collate, features
from .learned import Scorer, argmax_pairs, no_feasible_placement
from .metrics import fill_squared


def top_pairs(scorer: Scorer, env: TapEnv, k: int) -> list[tuple[int, int]]:
    """The up to ``k`` valid environment pairs ``(j, m)`` with the highest logits, best first."""
    feats = features(env)
    if not feats.valid.any():
        raise no_feasible_placement()
    with torch.no_grad():
        logits = scorer(**collate([feats]))[0]
    best = torch.topk(logits, min(k, int(feats.valid.sum()))).indices
    return [feats.env_action(*divmod(int(a), feats.valid.shape[1])) for a in best]


def final_key(env: TapEnv) -> tuple[float, ...]:
    """The sort key of a finished rollout, best highest.

    In the multi settings fewest containers first, then ``C``. With every box packed, ``C`` is the
    source volume over ``N_t`` and ties for every rollout with as many containers, so the mean squared
    fill (:func:`~tapnet_policy.metrics.fill_squared`) comes next: denser early containers and an emptier
    last one, the packing nearer to needing one container fewer. Last, in every setting, the space
    sealed under the newest container's surface, least first. In the cell the source holds only the
    boxes perceived so far, which often all fit the open container: every rollout then packs the same
    volume into it, and only how much room it wastes below its top tells them apart.
    """
    m = env.metrics()
    newest = env.containers[-1]
    sealed = (int(newest.heightmap.sum()) - newest.packed_volume) / newest.volume
    if not env.config.target.multi:
        return (0.0, m.C, 0.0, -sealed)
    fill = fill_squared([c.packed_volume for c in env.containers], newest.volume)
    return (-m.N_t, m.C, fill, -sealed)


def rollout_scores(scorer: Scorer, envs: list[TapEnv], horizon: int | None = None) -> list[tuple[float, ...]]:
    """Pack every environment (copies: they are consumed) by argmax to the end, or for at most
    ``horizon`` steps; their keys (:func:`final_key`, of the packing so far where a rollout stopped).

    The rollouts advance in lockstep, so each step is one batched network call for all of them.
    """
    steps = 0
    while (live := [env for env in envs if not env.done]) and (horizon is None or steps < horizon):
        for env, pair in zip(live, argmax_pairs(scorer, [features(env) for env in live])):
            env.step(*pair)
        steps += 1
    return [final_key(env) for env in envs]


def in_opening(env: TapEnv, opening: int | None) -> bool:
    """Whether the newest container holds fewer than ``opening`` boxes (``0`` or ``None``: always)."""
    return not opening or len(env.containers[-1].placements) < opening


def scored_candidates(scorer: Scorer, env: TapEnv, k: int, horizon: int | None = None) -> tuple[list, list, int]:
    """The top-``k`` pairs, the key of each one's argmax rollout (at most ``horizon`` steps), and the
    index of the best (ties to the higher logit)."""
    candidates = top_pairs(scorer, env, k)
    if len(candidates) == 1:
        return candidates, [None], 0
    trials = []
    for pair in candidates:
        trial = copy.deepcopy(env)
        trial.stop_revealing()  # from the cell's view a rollout packs only the boxes seen now
        trial.step(*pair)
        trials.append(trial)
    scores = rollout_scores(scorer, trials, horizon)
    return candidates, scores, max(range(len(candidates)), key=lambda i: (scores[i], -i))


def search_pair(scorer: Scorer, env: TapEnv, k: int, horizon: int | None = None) -> tuple[int, int]:
    """The best of the top-``k`` pairs by their argmax rollouts (ties to the higher logit)."""
    candidates, _, best = scored_candidates(scorer, env, k, horizon)
    return candidates[best]


class RolloutSearch:
    """Benchmark policy: the best of ``k`` argmax rollouts (:func:`search_pair`), at every decision
    or, with ``opening``, only while the newest container holds fewer than ``opening`` boxes; each
    rollout at most ``horizon`` steps long (``None``: to the end)."""

    def __init__(self, scorer: Scorer, k: int, name: str, opening: int | None = None,
                 horizon: int | None = None):
        if k < 1:
            raise ValueError(f"search budget k must be at least 1, got {k}")
        if opening is not None and opening < 1:
            raise ValueError(f"search opening must be at least 1 placement, got {opening}")
        if horizon is not None and horizon < 1:
            raise ValueError(f"search horizon must be at least 1 step, got {horizon}")
        self.scorer, self.k, self.name, self.opening, self.horizon = scorer, k, name, opening, horizon

    def select(self, env: TapEnv) -> tuple[int, int]:
        return search_pair(self.scorer, env, self.k if in_opening(env, self.opening) else 1, self.horizon)
