"""Policy names as the benchmark and the nodes take them: ``NAME`` or ``NAME:ARTIFACT``.

- ``greedy-ems``, ``max-contact``, ``lowest-top``, ``random``: the heuristics of :mod:`tapnet_policy.baselines`.
- ``tapnet++:PATH``: the exported TAP-Net++ actor at ``PATH``, argmax decoding.
- ``tapnet++``: the shipped model of ``models/manifest.json`` trained for the requested source kind
  and target setting (both must then be given).
- ``tapnet++-search[:PATH][@K[/D][hH]]``: the same model with rollout search over its top ``K`` pairs
  (:mod:`tapnet_policy.search`, default ``K`` = 4), at every decision or only at the first ``D``
  placements of each container, each rollout to the end or at most ``H`` steps long.
- ``tapnet[:PATH]``: the TAP-Net baseline (paper sec. 4.2), a model trained with ``--action state``:
  it chooses the box state, the Greedy EMS rule places it.
"""
from __future__ import annotations

import os
import re
from typing import Protocol

from .baselines import HEURISTICS
from .env import TapEnv
from .export import read_manifest
from .learned import NetworkPolicy
from .policy_io import ModelFileError, load_policy
from .search import RolloutSearch
from .settings import Target


class Policy(Protocol):
    """Chooses a valid ``(state j, EMS k)`` pair for the environment's current state."""

    name: str

    def select(self, env: TapEnv) -> tuple[int, int]: ...


LEARNED = {"tapnet++": "pair", "tapnet++-search": "pair", "tapnet": "state"}
"""Learned policy names and the action their model must have been trained for."""
SEARCH_BUDGET = 4
"""Default ``K`` of ``tapnet++-search``."""
CELL_POLICY = "tapnet++-search@2h3"
"""The cell's policy unless told otherwise (the policy node, ``tapnet-cell``, ``config/cell.yaml``):
the shipped model with two candidates whose rollouts run at most three steps, the decoding that packs
more than argmax in the cell and keeps ``GetNextPick`` within its 30 ms (README, *ROS graph*)."""
SEARCH_SPEC = re.compile(r"(\d+)(?:/(\d+))?(?:h(\d+))?")
"""``K[/D][hH]`` after the ``@`` of a ``tapnet++-search`` spec: candidates, opening, horizon."""
MODELS_DIR = os.environ.get("TAPNET_MODELS_DIR") or os.path.normpath(
    os.path.join(os.path.dirname(__file__), "..", "..", "..", "models"))
"""Where the shipped models and their manifest lie: ``$TAPNET_MODELS_DIR`` when set (an installed
workspace, e.g. the Docker image), else the repository's ``models/`` beside this source tree."""


def shipped_model(source: str, target: Target, action: str = "pair", models_dir: str = MODELS_DIR) -> str:
    """Path of the shipped model for ``source``, ``target`` and ``action``; ``ValueError`` if none.

    A model trained for exactly this setting wins; else one whose manifest entry lists the setting
    (``"KIND-TARGET"``) under ``serves``: a model trained on one setting that was benchmarked on
    others and kept for them (``python -m tapnet_policy.export MODEL --serves ...``).
    """
    manifest = os.path.join(models_dir, "manifest.json")
    models = sorted((name, entry) for name, entry in read_manifest(manifest)["models"].items()
                    if entry.get("action", "pair") == action)
    wanted = f"{source}-{target.value}"
    for name, entry in models:
        if f"{entry['setting']['source']}-{entry['setting']['target']}" == wanted:
            return os.path.join(models_dir, name)
    for name, entry in models:
        if wanted in entry.get("serves", []):
            return os.path.join(models_dir, name)
    policy = next(name for name, a in LEARNED.items() if a == action)
    raise ValueError(f"no shipped {policy} model for {source} {target.value} in {manifest}; "
                     f"give one as {policy}:PATH")


def packing_corners_of(policy: Policy) -> int:
    """The packing corners (:class:`tapnet_policy.env.EnvConfig`) a learned policy's model was trained
    with, so that it runs on the action set it learned; 1 for a heuristic, which takes either."""
    return getattr(getattr(policy, "scorer", None), "meta", {}).get("packing_corners", 1)


def make_policy(spec: str, seed: int = 0, target: Target | None = None,
                source: str | None = None) -> Policy:
    """Build the policy that ``spec`` names; ``ValueError`` for an unknown name or a bad artifact.

    ``target`` and ``source`` (the setting the policy will run in) are needed only by plain
    ``tapnet++``, which picks its model by them.
    """
    name, _, artifact = spec.partition(":")
    # The search budget ends the spec: tapnet++-search:MODEL.pt@K, or tapnet++-search@K for the shipped model.
    k = None
    if "@" in name:
        name, _, k = name.partition("@")
    elif name == "tapnet++-search" and "@" in artifact:
        artifact, _, k = artifact.rpartition("@")
    if k is not None and name != "tapnet++-search":
        raise ValueError(f"policy {spec!r}: only tapnet++-search takes a budget (@K)")
    if name in LEARNED:
        budget, opening, horizon = SEARCH_BUDGET, None, None
        if k is not None:
            match = SEARCH_SPEC.fullmatch(k)
            if match is None:
                raise ValueError(f"policy {spec!r}: search budget {k} is not K, K/D, KhH or K/DhH "
                                 f"with whole numbers")
            budget, opening, horizon = (None if g is None else int(g) for g in match.groups())
        if not artifact:
            if target is None or source is None:
                raise ValueError(f"policy {name!r} without a model file needs the source and target")
            artifact = shipped_model(source, Target(target), LEARNED[name])
        scorer = load_policy(artifact)
        trained_for = scorer.meta.get("action", "pair")
        if trained_for != LEARNED[name]:
            raise ModelFileError(f"{artifact}: trained to choose a {trained_for!r}, but policy {name!r} "
                                 f"needs a model that chooses a {LEARNED[name]!r} (see --action of tapnet-train)")
        if name == "tapnet++-search":
            return RolloutSearch(scorer, budget, spec, opening, horizon)
        return NetworkPolicy(scorer, spec, LEARNED[name])
    if name not in HEURISTICS:
        known = sorted(HEURISTICS) + ["tapnet++[:MODEL.pt]", "tapnet++-search[:MODEL.pt][@K[/D][hH]]",
                                      "tapnet[:MODEL.pt]"]
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(known)}")
    if artifact:
        raise ValueError(f"policy {name!r} takes no artifact, got {artifact!r}")
    return HEURISTICS[name](seed) if name == "random" else HEURISTICS[name]()
