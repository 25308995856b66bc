"""Policy names as the benchmark and the nodes take them: ``NAME`` or ``NAME:ARTIFACT``.

- ``greedy-ems``, ``lowest-top``, ``random``: the heuristics of :mod:`tapnet_policy.baselines`.
- ``tapnet++:PATH``: the exported TAP-Net++ actor at ``PATH``, argmax decoding.
- ``tapnet++``: the shipped model of ``models/manifest.json`` trained for the requested source kind
  and target setting (both must then be given).
- ``tapnet++-search[:PATH][@K]``: the same model with rollout search over its top ``K`` pairs
  (:mod:`tapnet_policy.search`, default ``K`` = 4).
"""
from __future__ import annotations

import os
from typing import Protocol

from .baselines import GreedyEMS, LowestTop, RandomPolicy
from .env import TapEnv
from .export import read_manifest
from .learned import NetworkPolicy
from .policy_io import load_policy
from .search import RolloutSearch
from .settings import Target


class Policy(Protocol):
    """Chooses a valid ``(state j, EMS k)`` pair for the environment's current state."""

    name: str

    def select(self, env: TapEnv) -> tuple[int, int]: ...


HEURISTICS = {"greedy-ems": GreedyEMS, "lowest-top": LowestTop, "random": RandomPolicy}
LEARNED = ("tapnet++", "tapnet++-search")
SEARCH_BUDGET = 4
"""Default ``K`` of ``tapnet++-search``."""
MODELS_DIR = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", "..", "models"))
"""The repository's ``models/`` folder, where the shipped models and their manifest lie."""


def shipped_model(source: str, target: Target, models_dir: str = MODELS_DIR) -> str:
    """Path of the shipped model for ``source`` and ``target``; ``ValueError`` if there is none."""
    manifest = os.path.join(models_dir, "manifest.json")
    models = read_manifest(manifest)["models"]
    for name, entry in sorted(models.items()):
        if entry["setting"]["source"] == source and entry["setting"]["target"] == target.value:
            return os.path.join(models_dir, name)
    raise ValueError(f"no shipped tapnet++ model for {source} {target.value} in {manifest}; "
                     f"give one as tapnet++:PATH")


def make_policy(spec: str, seed: int = 0, target: Target | None = None,
                source: str | None = None) -> Policy:
    """Build the policy that ``spec`` names; ``ValueError`` for an unknown name or a bad artifact.

    ``target`` and ``source`` (the setting the policy will run in) are needed only by plain
    ``tapnet++``, which picks its model by them.
    """
    name, _, artifact = spec.partition(":")
    if name in LEARNED:
        budget = SEARCH_BUDGET
        if name == "tapnet++-search" and "@" in artifact:
            artifact, _, k = artifact.rpartition("@")
            if not k.isdigit():
                raise ValueError(f"policy {spec!r}: search budget {k!r} is not a whole number")
            budget = int(k)
        if not artifact:
            if target is None or source is None:
                raise ValueError(f"policy {name!r} without a model file needs the source and target")
            artifact = shipped_model(source, Target(target))
        scorer = load_policy(artifact)
        return NetworkPolicy(scorer, spec) if name == "tapnet++" else RolloutSearch(scorer, budget, spec)
    if name not in HEURISTICS:
        known = sorted(HEURISTICS) + ["tapnet++[:MODEL.pt]", "tapnet++-search[:MODEL.pt][@K]"]
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(known)}")
    if artifact:
        raise ValueError(f"policy {name!r} takes no artifact, got {artifact!r}")
    return HEURISTICS[name](seed) if name == "random" else HEURISTICS[name]()
