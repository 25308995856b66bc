"""Policy names as the benchmark and the nodes take them: ``NAME`` or ``NAME:ARTIFACT``."""
from __future__ import annotations

from typing import Protocol

from .baselines import GreedyEMS, LowestTop, RandomPolicy
from .env import TapEnv


class Policy(Protocol):
    """Chooses a valid ``(state j, EMS k)`` pair for the environment's current state."""

    name: str

    def select(self, env: TapEnv) -> tuple[int, int]: ...


HEURISTICS = {"greedy-ems": GreedyEMS, "lowest-top": LowestTop, "random": RandomPolicy}


def make_policy(spec: str, seed: int = 0) -> Policy:
    """Build the policy that ``spec`` names; ``ValueError`` for an unknown name or a bad artifact."""
    name, _, artifact = spec.partition(":")
    if name not in HEURISTICS:
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(sorted(HEURISTICS))}")
    if artifact:
        raise ValueError(f"policy {name!r} takes no artifact, got {artifact!r}")
    return HEURISTICS[name](seed) if name == "random" else HEURISTICS[name]()
