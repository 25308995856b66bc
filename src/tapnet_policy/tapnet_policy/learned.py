"""A learned pair scorer as a benchmark policy: argmax decoding over the valid pairs.

A *scorer* maps the batch of :func:`tapnet_policy.features.collate` to flat pair logits
``(B, Ns * M)`` with ``-inf`` on invalid pairs: the eager :class:`~tapnet_policy.network.Actor` and
the exported TorchScript module (:func:`tapnet_policy.policy_io.load_policy`) both are one.
"""
from __future__ import annotations

from typing import Callable

import torch

from .env import TapEnv
from .features import Features, collate, features

Scorer = Callable[..., torch.Tensor]
"""``scorer(**collate(batch)) -> (B, Ns * M)`` logits."""


def no_feasible_placement() -> ValueError:
    """The error every learned policy raises for a state without a valid pair."""
    return ValueError("no feasible placement: the state has no valid (box state, EMS) pair")


def argmax_pair(scorer: Scorer, feats: Features) -> tuple[int, int]:
    """The environment pair ``(j, k)`` with the highest logit; never a random or invalid one."""
    if not feats.valid.any():
        raise no_feasible_placement()
    with torch.no_grad():
        logits = scorer(**collate([feats]))[0]
    row, k = divmod(int(torch.argmax(logits)), feats.valid.shape[1])
    return feats.env_action(row, k)


class NetworkPolicy:
    """Benchmark policy of a scorer with argmax decoding (``name`` as given)."""

    def __init__(self, scorer: Scorer, name: str):
        self.scorer = scorer
        self.name = name

    def select(self, env: TapEnv) -> tuple[int, int]:
        return argmax_pair(self.scorer, features(env))
