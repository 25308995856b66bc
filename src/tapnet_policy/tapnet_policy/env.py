"""The transport-and-pack (TAP) environment: source boxes with precedence, target containers, EMS.

:class:`TapEnv` is the fast core every policy, trainer and benchmark steps; :mod:`tapnet_policy.gym_env`
wraps it as a gymnasium environment with padded observations.

One step: the policy picks a pair ``(j, k)`` of a box packing state ``j = 6 i + s`` and a candidate EMS
``k``; box ``i`` is taken from the source in state ``s`` and dropped at the EMS's deepest-bottom-left
corner (or, with ``packing_corners=4``, at the bottom corner the candidate EMS is offered with). A
pair is valid when the box is still in the source, accessible along the state's axis (precedence,
paper sec. 3.1), fits in the EMS and under the lid, and rests stably
(:mod:`tapnet_policy.stability`). Only valid pairs may be chosen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tapnet_perception.boxes import N_STATES, oriented_sizes
from tapnet_perception.precedence import Precedence, extract_precedence, source_state

from .container import Container, Placement
from .instances import Instance
from .metrics import EpisodeMetrics, episode_metrics
from .settings import Target
from .source_view import seen_from_above
from .stability import SHRINK


@dataclass(frozen=True)
class EnvConfig:
    """How the TAP environment is set up."""

    container_size: tuple[int, int, int] = (100, 100, 100)
    """Inner size ``(L, W, H)`` of every target container, grid units."""
    target: Target = Target.SINGLE
    """Target setting: single, multi-all or multi-last (paper sec. 4.1)."""
    gripper_width: int = 10
    """Gripper width ``g`` for access-block precedence, grid units."""
    constrained_ems: bool = True
    """Add the paper's constrained EMS to the original EMS (the ablation turns it off)."""
    shrink: float = SHRINK
    """Scale of the contact hull the centre of mass must lie in (stability rule)."""
    packing_corners: int = 1
    """Bottom corners of an EMS a box may be packed into: 1, the DBL corner (the paper's rule), or 4,
    each EMS offered once per corner (the paper's Table 11 ablation)."""
    observation: str = "full"
    """Which source boxes a policy knows of (:attr:`TapEnv.known`): ``full``, every box still in the
    source (the paper's setting); ``seen``, only those a camera above the source sees
    (:mod:`tapnet_policy.source_view`), as the cell knows them."""

    def __post_init__(self):
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"observation {self.observation!r} is not one of {OBSERVATIONS}")


OBSERVATIONS = ("full", "seen")
"""Values of :attr:`EnvConfig.observation`."""


@dataclass(frozen=True)
class Observation:
    """What a policy sees before a decision (``n`` boxes, ``N = 6 n`` states, ``M`` EMS).

    - ``state_sizes (N, 3) int32``: ``b_j``, the oriented extent of state ``j = 6 i + s``.
    - ``state_precedence (N, 2, n) float32``: ``p_j = [P^M_i, P^{sA}_i]``, blockers still in the source.
    - ``state_alive (N,) bool``: box ``i`` is still in the source.
    - ``state_accessible (N,) bool``: alive and accessible along the state's grasp axis.
    - ``ems (M, 6) int32``: ``E_k = [cx, cy, cz, dx, dy, dz]`` in its container's frame.
    - ``ems_container (M,) int32``: index of the container the EMS lies in.
    - ``ems_corner (M,) int8``: the packing corner the EMS is offered with (0: DBL; bit 0 far x,
      bit 1 far y); all zero with one packing corner.
    - ``valid (N, M) bool``: the validity mask ``V``.
    - ``z_rest (N, M) int32``: height the box would rest at (meaningful where valid).
    - ``heightmap (L, W) int32``: the newest container's height map.
    """

    state_sizes: np.ndarray
    state_precedence: np.ndarray
    state_alive: np.ndarray
    state_accessible: np.ndarray
    ems: np.ndarray
    ems_container: np.ndarray
    ems_corner: np.ndarray
    valid: np.ndarray
    z_rest: np.ndarray
    heightmap: np.ndarray

    def footprint(self, j, k) -> tuple[np.ndarray, np.ndarray]:
        """Footprint min corners ``(x, y)`` of states ``j`` packed at EMS ``k`` (arrays or scalars):
        :func:`tapnet_policy.stability.footprint_corner`, the mask's own rule, for many pairs at once."""
        ems, corner = self.ems[k], self.ems_corner[k]
        sizes = self.state_sizes[j]
        x = ems[..., 0] + np.where(corner & 1, ems[..., 3] - sizes[..., 0], 0)
        y = ems[..., 1] + np.where(corner & 2, ems[..., 4] - sizes[..., 1], 0)
        return x, y

    def corner_used(self, j: int, k: int) -> int:
        """The bottom corner of EMS ``k`` that state ``j``'s box really sits in: bit 0 when it is
        pushed off the EMS's near x side, bit 1 off its near y side. A box as long as its EMS is in
        both corners of that side and counts as near, so a corner offered in name only counts as DBL."""
        x, y = self.footprint(j, k)
        return int(x != self.ems[k, 0]) + 2 * int(y != self.ems[k, 1])


class TapEnv:
    """The TAP problem for one instance at a time: ``reset(instance)``, then ``step(j, k)``.

    The reward is 0 until the episode ends and then the final compactness ``C`` (mean over used
    containers), as in the paper.
    """

    def __init__(self, config: EnvConfig = EnvConfig()):
        self.config = config
        self.instance: Instance | None = None

    # -- episode ------------------------------------------------------------------------------
    def reset(self, instance: Instance) -> Observation:
        """Start packing ``instance``; raises ``ValueError`` if a box fits no empty container."""
        sizes = self._checked_sizes(instance.sizes, instance.id)
        self.instance = instance
        self._set_source(sizes, extract_precedence(sizes, instance.positions, self.config.gripper_width))
        self.containers: list[Container] = []
        self._evaluations: list[tuple[np.ndarray, np.ndarray] | None] = []
        self.done = False
        self.stuck = False
        self._open_container()
        self._observe()
        self._settle()
        return self.observation

    def restore(self, sizes, precedence: Precedence, placements: list[list[Placement]],
                state_filter: np.ndarray | None = None, sure: np.ndarray | None = None) -> Observation:
        """Rebuild a live cell's state: a perceived source and containers already packed.

        The cell re-perceives its source after every pick, so the boxes (``sizes (n, 3)`` in grid
        units, as perceived, with their ``precedence``) are new each time, while the containers hold
        what was really placed; ``placements`` replays them, one list a container, the last one open.
        ``state_filter (6 n,)`` bool restricts the states a decision may use (the re-evaluation of a
        box already held along one axis). ``sure (n,)`` bool marks the boxes whose every extent was
        seen or measured (default: all); a rollout search packs only those (:meth:`stop_revealing`).
        A perceived box that fits the container in no orientation (an estimated hidden extent can be
        far off) stays in the source as a blocker but none of its states is valid; ``self.unpackable``
        lists such boxes. Containers are not opened here: when nothing fits, the observation has no
        valid pair and the cell decides.
        """
        sizes = np.asarray(sizes, dtype=np.int64).reshape(-1, 3)
        fits_some_state = self._fitting_boxes(sizes)
        self.unpackable = np.flatnonzero(~fits_some_state)
        allowed = np.repeat(fits_some_state, N_STATES)
        if state_filter is not None:
            allowed &= np.asarray(state_filter, dtype=bool)
        self.instance = None
        self._set_source(sizes, precedence, allowed, sure)
        self.containers, self._evaluations = [], []
        for packed in placements or [[]]:
            self._open_container(capacity=len(packed) + self.n)
            for p in packed:
                self.containers[-1].place(p.box, p.state, p.extent, p.position[0], p.position[1])
        self.done = self.stuck = False
        self._observe()
        return self.observation

    def step(self, j: int, k: int) -> tuple[Observation, float, bool, dict]:
        """Pack state ``j`` at EMS ``k``; returns ``(observation, reward, done, info)``.

        Raises ``ValueError`` for an invalid pair or a step after the end: no silent fallback.
        """
        if self.done:
            raise ValueError("episode is over; call reset()")
        obs = self.observation
        if not (0 <= j < len(obs.valid) and 0 <= k < obs.valid.shape[1]) or not obs.valid[j, k]:
            raise ValueError(f"pair (state {j}, EMS {k}) is not valid in this state")
        box, state = divmod(int(j), N_STATES)
        c = int(obs.ems_container[k])
        x, y = obs.footprint(j, k)
        self.containers[c].place(box, state, self.extents[j], int(x), int(y))
        self.alive[box] = False
        self._update_known()
        self._evaluations[c] = None
        self._observe()
        self._settle()
        reward = self.metrics().C if self.done else 0.0
        return self.observation, reward, self.done, {"placed_in": c}

    def metrics(self) -> EpisodeMetrics:
        """Metrics of the episode so far (final once ``done``)."""
        return episode_metrics([c.packed_volume for c in self.containers],
                               self.containers[0].volume, int(self.volumes.sum()),
                               packed=int((~self.alive).sum()), total=self.n,
                               multi=self.config.target.multi)

    @property
    def placements(self) -> list[list[Placement]]:
        """The placements of every opened container."""
        return [c.placements for c in self.containers]

    # -- internals ----------------------------------------------------------------------------
    def _fitting_boxes(self, sizes: np.ndarray) -> np.ndarray:
        """``(n,)`` bool: the box fits an empty container in at least one packing state."""
        fits = np.all(oriented_sizes(sizes) <= np.array(self.config.container_size), axis=1)
        return fits.reshape(len(sizes), N_STATES).any(axis=1)

    def _checked_sizes(self, sizes, name: str) -> np.ndarray:
        sizes = np.asarray(sizes, dtype=np.int64).reshape(-1, 3)
        too_big = ~self._fitting_boxes(sizes)
        if too_big.any():
            i = int(np.flatnonzero(too_big)[0])
            raise ValueError(f"{name!r}: box {i} of size {sizes[i].tolist()} fits the container "
                             f"{list(self.config.container_size)} in no orientation")
        return sizes

    def _set_source(self, sizes: np.ndarray, precedence: Precedence, state_filter=None, sure=None) -> None:
        self.n = len(sizes)
        self.sizes = sizes
        self.extents = oriented_sizes(sizes)
        self.volumes = sizes.prod(axis=1)
        self.precedence = precedence
        self.alive = np.ones(self.n, dtype=bool)
        self.state_filter = (np.ones(self.n * N_STATES, dtype=bool) if state_filter is None
                             else np.asarray(state_filter, dtype=bool))
        self.sure = np.ones(self.n, dtype=bool) if sure is None else np.asarray(sure, dtype=bool).reshape(self.n)
        self.reveals = True
        self._update_known()

    def _update_known(self) -> None:
        """Refresh :attr:`known` and :attr:`known_count` after the source changed.

        ``known (n,) bool``: the boxes a policy's network reads. ``known_count``: what its counts are
        divided by. Under the ``full`` observation these are the alive boxes and the instance's
        size. Under ``seen`` they are the alive boxes a camera above the source sees, and their
        number, as in the state the cell restores from its perceived boxes (where every box is
        seen). A restored state has no instance positions and is seen whole. A copy that stopped
        revealing (:meth:`stop_revealing`) only loses the boxes it packs.
        """
        seen_view = self.config.observation == "seen" and self.instance is not None
        if not self.reveals:
            self.known = self.known & self.alive
        elif seen_view:
            self.known = seen_from_above(self.instance.sizes, self.instance.positions, self.alive)
        else:
            self.known = self.alive.copy()
        self.known_count = max(1, int(self.known.sum())) if seen_view else self.n

    def stop_revealing(self) -> None:
        """From now on, treat the known boxes whose size is sure as all there are: a picked box
        uncovers nothing, and a box of guessed size (``restore``'s ``sure``) is never packed.

        A lookahead from the cell's view must not see the boxes under the ones it packs, which the
        cell's camera sees only once they are really picked, nor plan with a box whose hidden extent
        is a guess, which the cell measures before it may be placed: a rollout search's copies stop
        revealing (:mod:`tapnet_policy.search`). The box being decided is placed first, whatever it is.
        """
        self.reveals = False
        self.known = self.known & self.sure

    def _open_container(self, capacity: int | None = None) -> None:
        """Add an empty container with room for ``capacity`` boxes (default: the source's)."""
        self.containers.append(Container(self.config.container_size, capacity or self.n,
                                         self.config.constrained_ems, self.config.shrink,
                                         self.config.packing_corners))
        self._evaluations.append(None)

    def _usable(self) -> list[int]:
        """Containers that take boxes under the target setting."""
        if self.config.target is Target.MULTI_ALL:
            return list(range(len(self.containers)))
        return [len(self.containers) - 1]

    def _observe(self) -> None:
        alive_states = np.repeat(self.alive, N_STATES)
        access, state_rows = source_state(self.precedence, self.alive)  # (n, 3), (6 n, 2, n)
        # Only a known box can be chosen (under the seen observation a box under others is not).
        accessible = np.repeat(self.known, N_STATES) & self.state_filter & access[
            np.arange(self.n * N_STATES) // N_STATES, np.tile(np.arange(N_STATES) // 2, self.n)]
        usable = self._usable()
        for c in usable:
            if self._evaluations[c] is None:
                self._evaluations[c] = self.containers[c].evaluate(self.extents, alive_states)
        valid = [self._evaluations[c][0] & accessible[:, None] for c in usable]
        self.observation = Observation(
            state_sizes=self.extents.astype(np.int32),
            state_precedence=state_rows,
            state_alive=alive_states,
            state_accessible=accessible,
            ems=np.concatenate([self.containers[c].ems for c in usable]),
            ems_container=np.concatenate([np.full(len(self.containers[c].ems), c, np.int32)
                                          for c in usable]),
            ems_corner=np.concatenate([self.containers[c].ems_corner for c in usable]),
            valid=np.concatenate(valid, axis=1),
            z_rest=np.concatenate([self._evaluations[c][1] for c in usable], axis=1),
            heightmap=self.containers[-1].heightmap,
        )

    def _settle(self) -> None:
        """Apply the target setting's rules: end the episode, or open a new container."""
        if not self.known.any():  # every box packed (or, for a copy that stopped revealing, every one known)
            self.done = True
            return
        if self.observation.valid.any():
            return
        fresh = not self.containers[-1].placements
        if not self.config.target.multi or fresh:
            self.done = True
            self.stuck = self.config.target.multi
            return
        self._open_container()
        self._observe()
        self._settle()
