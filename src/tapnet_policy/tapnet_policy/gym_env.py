"""The TAP environment as a gymnasium environment with fixed-size, padded observations.

Use it with any gymnasium tooling; our own trainer steps :class:`tapnet_policy.env.TapEnv` directly
and pads per batch instead.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tapnet_perception.boxes import N_STATES

from .env import EnvConfig, TapEnv
from .instances import make_instances


class TapGymEnv(gym.Env):
    """Transport-and-pack with at most ``max_boxes`` boxes and ``max_ems`` candidate EMS.

    Observation (a ``Dict``; ``N = 6 * max_boxes`` box states, ``n = max_boxes``, ``M = max_ems``):

    - ``state_sizes``: ``(N, 3) float32``, ``b_j``: extent of box state ``j = 6 i + s`` in grid units,
      zero for padding.
    - ``state_precedence``: ``(N, 2, n) float32`` in {0, 1}, ``p_j = [P^M_i, P^{sA}_i]``: which boxes
      still block box ``i``'s movement, and its access along state ``s``'s grasp axis.
    - ``state_mask``: ``(N,) int8``, 1 where box ``i`` exists and is still in the source.
    - ``ems``: ``(M, 6) float32``, ``E_k = [cx, cy, cz, dx, dy, dz]`` in grid units, zero for padding.
    - ``ems_container``: ``(M,) int32``, the container each EMS lies in (0 = first opened).
    - ``ems_corner``: ``(M,) int8``, the packing corner the EMS is offered with (0 = DBL; see
      :class:`tapnet_policy.env.Observation`).
    - ``ems_mask``: ``(M,) int8``, 1 for a real EMS.
    - ``valid``: ``(N, M) int8``, the validity mask V: the box is in the source, accessible along the
      state's axis, fits the EMS under the lid, and rests stably.

    Action: ``MultiDiscrete([N, M])``, the pair ``(j, k)``; it must be valid (``ValueError`` otherwise).

    Reward: 0 until the episode ends, then the final compactness C (mean over used containers).

    Termination: the target setting's end (paper sec. 4.1; see :mod:`tapnet_policy.settings`). There is
    no truncation. ``info`` holds ``C``, ``N_t``, ``delta_N_t`` and ``packed`` at the end.

    When a state has more than ``M`` EMS, those with a valid pair are kept first (in the core's
    deterministic order), then the rest, up to ``M``.

    Episodes draw instances of generator ``source`` with ``n_boxes`` boxes from the ``seed`` given to
    ``reset``; ``options={"instance": Instance}`` packs a given instance instead.
    """

    metadata = {"render_modes": []}

    def __init__(self, config: EnvConfig = EnvConfig(), source: str = "rand", n_boxes: int = 20,
                 max_boxes: int = 20, max_ems: int = 128):
        if n_boxes > max_boxes:
            raise ValueError(f"n_boxes {n_boxes} exceeds max_boxes {max_boxes}")
        self.core = TapEnv(config)
        self.source, self.n_boxes, self.max_boxes, self.max_ems = source, n_boxes, max_boxes, max_ems
        n_states, top = N_STATES * max_boxes, float(max(config.container_size))
        self.observation_space = spaces.Dict({
            "state_sizes": spaces.Box(0.0, top, (n_states, 3), np.float32),
            "state_precedence": spaces.Box(0.0, 1.0, (n_states, 2, max_boxes), np.float32),
            "state_mask": spaces.MultiBinary(n_states),
            "ems": spaces.Box(0.0, top, (max_ems, 6), np.float32),
            "ems_container": spaces.Box(0, np.iinfo(np.int32).max, (max_ems,), np.int32),
            "ems_corner": spaces.Box(0, 3, (max_ems,), np.int8),
            "ems_mask": spaces.MultiBinary(max_ems),
            "valid": spaces.MultiBinary((n_states, max_ems)),
        })
        self.action_space = spaces.MultiDiscrete([n_states, max_ems])
        self._episode = 0
        self._ems_index = np.zeros(0, dtype=np.int64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if options and "instance" in options:
            instance = options["instance"]
        else:
            episode_seed = int(self.np_random.integers(2**31))
            instance = make_instances(self.source, 1, self.n_boxes, episode_seed)[0]
        if len(instance.sizes) > self.max_boxes:
            raise ValueError(f"instance {instance.id!r} has {len(instance.sizes)} boxes, more than "
                             f"max_boxes {self.max_boxes}")
        self.core.reset(instance)
        return self._padded(), {}

    def step(self, action):
        j, k = int(action[0]), int(action[1])
        if not (0 <= k < len(self._ems_index)) or j >= len(self.core.observation.valid):
            raise ValueError(f"action ({j}, {k}) points at padding")
        _, reward, done, _ = self.core.step(j, int(self._ems_index[k]))
        info = {}
        if done:
            m = self.core.metrics()
            info = {"C": m.C, "N_t": m.N_t, "delta_N_t": m.delta_N_t, "packed": m.packed}
        return self._padded(), float(reward), done, False, info

    def _padded(self) -> dict:
        obs = self.core.observation
        n = self.core.n
        has_pair = obs.valid.any(axis=0)
        order = np.concatenate([np.flatnonzero(has_pair), np.flatnonzero(~has_pair)])
        self._ems_index = order[:self.max_ems]
        kept = len(self._ems_index)
        n_states = N_STATES * self.max_boxes
        out = {
            "state_sizes": np.zeros((n_states, 3), np.float32),
            "state_precedence": np.zeros((n_states, 2, self.max_boxes), np.float32),
            "state_mask": np.zeros(n_states, np.int8),
            "ems": np.zeros((self.max_ems, 6), np.float32),
            "ems_container": np.zeros(self.max_ems, np.int32),
            "ems_corner": np.zeros(self.max_ems, np.int8),
            "ems_mask": np.zeros(self.max_ems, np.int8),
            "valid": np.zeros((n_states, self.max_ems), np.int8),
        }
        out["state_sizes"][:6 * n] = obs.state_sizes
        out["state_precedence"][:6 * n, :, :n] = obs.state_precedence
        out["state_mask"][:6 * n] = obs.state_alive
        out["ems"][:kept] = obs.ems[self._ems_index]
        out["ems_container"][:kept] = obs.ems_container[self._ems_index]
        out["ems_corner"][:kept] = obs.ems_corner[self._ems_index]
        out["ems_mask"][:kept] = 1
        out["valid"][:6 * n, :kept] = obs.valid[:, self._ems_index]
        return out
