"""A learned pair scorer as a benchmark policy: argmax decoding over the valid pairs.

A *scorer* maps the batch of :func:`tapnet_policy.features.collate` to flat pair logits
``(B, Ns * M)`` with ``-inf`` on invalid pairs: the eager :class:`~tapnet_policy.network.Actor` and
the exported TorchScript module (:func:`tapnet_policy.policy_io.load_policy`) both are one.
"""
from __future__ import annotations

from typing import Callable

import torch

from .env import TapEnv
from .features import Features, collate, features, to_pairs

Scorer = Callable[..., torch.Tensor]
"""``scorer(**collate(batch)) -> (B, Ns * M)`` logits."""


def no_feasible_placement() -> ValueError:
    """The error every learned policy raises for a state without a valid pair."""
    return ValueError("no feasible placement: the state has no valid (box state, EMS) pair")


def argmax_pairs(scorer: Scorer, batch: list[Features]) -> list[tuple[int, int]]:
    """The environment pair ``(j, k)`` with the highest logit of each state, in one network call.

    Never a random or invalid pair: a state without a valid pair raises
    :func:`no_feasible_placement`.
    """
    if not all(f.valid.any() for f in batch):
        raise no_feasible_placement()
    with torch.no_grad():
        flat = torch.argmax(scorer(**collate(batch)), dim=1)
    return to_pairs(flat, batch)[1]


def argmax_pair(scorer: Scorer, feats: Features) -> tuple[int, int]:
    """:func:`argmax_pairs` of one state."""
    return argmax_pairs(scorer, [feats])[0]


class NetworkPolicy:
    """Benchmark policy of a scorer with argmax decoding (``name`` as given); ``action`` says what
    the scorer chooses (:data:`tapnet_policy.features.ACTIONS`)."""

    def __init__(self, scorer: Scorer, name: str, action: str = "pair"):
        self.scorer = scorer
        self.name = name
        self.action = action

    def select(self, env: TapEnv) -> tuple[int, int]:
        return argmax_pair(self.scorer, features(env, self.action))
