"""Many TAP environments stepped together, optionally spread over worker processes.

The trainer's main process runs the network on the whole batch; the workers step their environments
and compute the features of the next state, which is most of the per-step CPU time. Each environment
packs a fresh random instance every episode, from its own seeded generator.

Reward: a potential of the episode so far, handed out densely as ``R_t - R_{t-1}`` (0 before the first
box), so with ``gamma = 1`` the return is exactly the final potential. The default potential is the
paper's compactness ``C`` (:data:`REWARDS`); then in the single setting each step's reward is the
placed box's volume over the container's.
"""
from __future__ import annotations

import multiprocessing as mp
from dataclasses import dataclass

import numpy as np
import torch

from .baselines import HEURISTICS
from .env import EnvConfig, TapEnv
from .features import Features, features
from .generators import generate, source_layout
from .instances import Instance
from .metrics import fill_squared


def _compactness(env: TapEnv) -> float:
    return env.metrics().C


def _fill_squared(env: TapEnv) -> float:
    return fill_squared([c.packed_volume for c in env.containers], env.containers[0].volume)


REWARDS = {"compactness": _compactness, "fill-squared": _fill_squared}
"""The potentials a training can be rewarded by: the paper's final compactness ``C``, or the mean
squared container fill (:func:`tapnet_policy.metrics.fill_squared`), which in the multi settings
ranks packings with the same ``N_t``."""


@dataclass(frozen=True)
class Transition:
    """What one environment returns after a step."""

    features: Features
    """The next state (the first state of a new episode when ``done``)."""
    reward: float
    """``R_t - R_{t-1}`` of the reward potential ``R``."""
    done: bool
    """The step ended the episode."""
    final: tuple[float, int, int | None] | None
    """``(C, N_t, delta N_t)`` of the episode that just ended, else ``None``."""


class _Envs:
    """The environments of one worker."""

    def __init__(self, kind: str, n_boxes: int, config: EnvConfig, seeds: list[tuple[int, ...]],
                 action: str, expert: str, reward: str):
        self.kind, self.n_boxes, self.action = kind, n_boxes, action
        self.potential = REWARDS[reward]
        self.envs = [TapEnv(config) for _ in seeds]
        self.rngs = [np.random.default_rng(list(s)) for s in seeds]
        self.episodes = 0
        self.expert = HEURISTICS[expert]()

    def _new_episode(self, e: int, rng: np.random.Generator | None = None) -> Features:
        sizes = generate(self.kind, self.n_boxes, self.rngs[e] if rng is None else rng)
        self.envs[e].reset(Instance(f"train-{self.episodes}", sizes, source_layout(sizes)))
        self.episodes += 1
        return features(self.envs[e], self.action)

    def reset(self) -> list[Features]:
        return [self._new_episode(e) for e in range(len(self.envs))]

    def reset_instances(self, keys: list[tuple[int, ...]]) -> list[Features]:
        return [self._new_episode(e, np.random.default_rng(list(key))) for e, key in enumerate(keys)]

    def expert_actions(self) -> list[tuple[int, int]]:
        return [self.expert.select(env) for env in self.envs]

    def step(self, actions: list[tuple[int, int] | None]) -> list[Transition | None]:
        out = []
        for e, (env, action) in enumerate(zip(self.envs, actions)):
            if action is None:
                out.append(None)
                continue
            j, k = action
            before = self.potential(env)
            env.step(j, k)
            reward = self.potential(env) - before
            if env.done:
                metrics = env.metrics()
                out.append(Transition(self._new_episode(e), reward, True,
                                      (metrics.C, metrics.N_t, metrics.delta_N_t)))
            else:
                out.append(Transition(features(env, self.action), reward, False, None))
        return out


def _worker(pipe, kind, n_boxes, config, seeds, action, expert, reward) -> None:
    torch.set_num_threads(1)
    envs = _Envs(kind, n_boxes, config, seeds, action, expert, reward)
    while True:
        command, payload = pipe.recv()
        if command == "close":
            return
        pipe.send(getattr(envs, command)(*payload))


class EnvPool:
    """``num_envs`` environments, split over ``num_workers`` processes (0: all in this process).

    Environment ``e`` draws its instances from ``np.random.default_rng([seed, 7, e])``, so a run is
    reproducible whatever the number of workers. ``action`` is the features' (see
    :data:`tapnet_policy.features.ACTIONS`); ``expert`` names the heuristic of
    :meth:`expert_actions` (:data:`tapnet_policy.baselines.HEURISTICS`); ``reward`` the potential the
    transitions' rewards are steps of (:data:`REWARDS`).
    """

    def __init__(self, kind: str, n_boxes: int, config: EnvConfig, num_envs: int, num_workers: int,
                 seed: int, action: str = "pair", expert: str = "greedy-ems", reward: str = "compactness"):
        if reward not in REWARDS:
            raise ValueError(f"reward {reward!r} is not one of {sorted(REWARDS)}")
        seeds = [(seed, 7, e) for e in range(num_envs)]
        if num_workers == 0:
            self._local = _Envs(kind, n_boxes, config, seeds, action, expert, reward)
            return
        self._local = None
        chunks = np.array_split(np.arange(num_envs), num_workers)
        context = mp.get_context("spawn")  # a fork would copy the trainer's torch threads and state
        self._pipes, self._procs = [], []
        for chunk in chunks:
            ours, theirs = context.Pipe()
            proc = context.Process(target=_worker, daemon=True,
                                   args=(theirs, kind, n_boxes, config, [seeds[e] for e in chunk], action,
                                         expert, reward))
            proc.start()
            self._pipes.append(ours)
            self._procs.append(proc)
        self._chunks = [len(c) for c in chunks]

    def _call(self, command: str, per_env: list | None = None) -> list:
        if self._local is not None:
            return getattr(self._local, command)(*([per_env] if per_env is not None else []))
        start = 0
        for pipe, size in zip(self._pipes, self._chunks):
            payload = (per_env[start:start + size],) if per_env is not None else ()
            pipe.send((command, payload))
            start += size
        return [item for pipe in self._pipes for item in pipe.recv()]

    def reset(self) -> list[Features]:
        """Start an episode in every environment; the first states."""
        return self._call("reset")

    def reset_instances(self, keys: list[tuple[int, ...]]) -> list[Features]:
        """Start an episode in every environment on the instance drawn from
        ``np.random.default_rng(keys[e])`` (equal keys: the same instance); the first states.
        The environments' own instance streams are left where they were."""
        return self._call("reset_instances", keys)

    def expert_actions(self) -> list[tuple[int, int]]:
        """The expert heuristic's pair ``(j, k)`` for every environment's current state."""
        return self._call("expert_actions")

    def step(self, actions: list[tuple[int, int] | None]) -> list[Transition | None]:
        """Step environment ``e`` with pair ``actions[e]`` (``None``: leave it, and get ``None``);
        finished episodes restart at once."""
        return self._call("step", actions)

    def close(self) -> None:
        """Stop the worker processes."""
        if self._local is not None:
            return
        for pipe in self._pipes:
            pipe.send(("close", ()))
        for proc in self._procs:
            proc.join(timeout=5)
