"""Heuristic packing policies: the paper's Greedy EMS baseline (sec. 4.2), max-contact, lowest-top, random.

A policy maps the environment's current state to a valid pair ``(j, k)``. All of them choose among
the same valid pairs as the learned policy, so they never place a box unstably.
"""
from __future__ import annotations

import numpy as np

from .contact import pair_contacts
from .env import TapEnv


def valid_pairs(env: TapEnv) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(j, k)`` of every valid pair; raises ``ValueError`` when there is none."""
    j, k = np.nonzero(env.observation.valid)
    if len(j) == 0:
        raise ValueError("no feasible placement: the state has no valid (box state, EMS) pair")
    return j, k


def placement_keys(env: TapEnv, j: np.ndarray, k: np.ndarray) -> dict[str, np.ndarray]:
    """Per-pair quantities the heuristics rank by: resulting top, volume, corner, step compactness.

    Step compactness is the packed volume of the receiving container over its footprint times its
    highest top after the placement (the TAP-Net measure): with a fixed container volume every
    placement would score alike, so the greedy rule needs the bounding height to tell them apart.
    """
    obs = env.observation
    ext = obs.state_sizes[j].astype(np.int64)
    z = obs.z_rest[j, k].astype(np.int64)
    top = z + ext[:, 2]
    volume = ext.prod(axis=1)
    c = obs.ems_container[k]
    packed = np.array([cont.packed_volume for cont in env.containers], dtype=np.int64)[c]
    highest = np.array([cont.heightmap.max() for cont in env.containers], dtype=np.int64)[c]
    length, width, _ = env.config.container_size
    step_c = (packed + volume) / (length * width * np.maximum(highest, top))
    x, y = obs.footprint(j, k)
    return {"top": top, "volume": volume, "z": z, "x": x, "y": y,
            "container": c, "step_C": step_c}


def _best(j, k, *keys_low_first):
    """The pair ranked first by ``keys_low_first``: lowest wins, the first key decides first."""
    order = np.lexsort(tuple(reversed(keys_low_first)))
    return int(j[order[0]]), int(k[order[0]])


def greedy_ems_of_each_state(env: TapEnv) -> np.ndarray:
    """``(n_states, M) bool``: of every box state's valid pairs, only the one Greedy EMS ranks first.

    This is the placement rule of the TAP-Net baseline (paper sec. 4.2), whose network only chooses
    the box state; Greedy EMS's own choice is the best of these.
    """
    j, k = np.nonzero(env.observation.valid)
    best = np.zeros_like(env.observation.valid)
    if len(j):
        key = placement_keys(env, j, k)
        order = np.lexsort((k, key["y"], key["x"], key["z"], key["top"], -key["step_C"], j))
        first = order[np.r_[True, j[order][1:] != j[order][:-1]]]
        best[j[first], k[first]] = True
    return best


class GreedyEMS:
    """Among all valid pairs, the highest step compactness; ties to the lowest resulting top, then
    the deepest-bottom-left corner (lowest z, then x, then y), then the lowest pair index."""

    name = "greedy-ems"

    def select(self, env: TapEnv) -> tuple[int, int]:
        j, k = valid_pairs(env)
        key = placement_keys(env, j, k)
        return _best(j, k, -key["step_C"], key["top"], key["z"], key["x"], key["y"], j, k)


class MaxContact:
    """The valid pair whose box touches the most: bottom plus side contact area, walls included
    (:mod:`tapnet_policy.contact`); ties to the lowest resulting top, then the DBL corner.

    Beyond the paper: a snug placement leaves no gap too thin for any later box, which is where a
    stability-checked packing loses its volume. It also serves as the behaviour-cloning teacher.
    """

    name = "max-contact"

    def select(self, env: TapEnv) -> tuple[int, int]:
        j, k = valid_pairs(env)
        key = placement_keys(env, j, k)
        bottom, side = pair_contacts(env, j, k)
        return _best(j, k, -(bottom + side), key["top"], key["z"], key["x"], key["y"], j, k)


class LowestTop:
    """The valid pair whose box top ends lowest; ties to the larger box, then the DBL corner."""

    name = "lowest-top"

    def select(self, env: TapEnv) -> tuple[int, int]:
        j, k = valid_pairs(env)
        key = placement_keys(env, j, k)
        return _best(j, k, key["top"], -key["volume"], key["z"], key["x"], key["y"], j, k)


class RandomPolicy:
    """A uniformly random valid pair, from its own seeded generator."""

    name = "random"

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def select(self, env: TapEnv) -> tuple[int, int]:
        j, k = valid_pairs(env)
        pick = self.rng.integers(len(j))
        return int(j[pick]), int(k[pick])


HEURISTICS = {"greedy-ems": GreedyEMS, "max-contact": MaxContact, "lowest-top": LowestTop,
              "random": RandomPolicy}
"""The heuristics by their policy names (``random`` takes a seed)."""
