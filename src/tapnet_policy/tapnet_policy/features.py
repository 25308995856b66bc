"""What the TAP-Net++ network reads: one environment state as normalised arrays, and a padded batch.

Only the boxes still in the source enter the network (``nb`` of them, with their ``Ns = 6 nb`` packing
states; :attr:`~tapnet_policy.env.TapEnv.known`, which under the ``seen`` observation keeps only
those a camera above the source sees): a packed box can never be chosen again and no longer blocks
anything, so dropping it changes no valid pair and makes later decisions cheaper. Lengths are
divided by the container size, volumes by its volume.

Layout version :data:`LAYOUT_VERSION` names this exact set of fields and their order; an exported
model records it, and the loader refuses a model made for another layout.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from tapnet_perception.boxes import N_STATES

from .baselines import greedy_ems_of_each_state
from .contact import contact_areas, gap_volumes, placements
from .env import TapEnv

LAYOUT_VERSION = 4
"""Version of the feature layout below; bump it whenever a field or its meaning changes."""

GLOBAL_FEATURES = 4
"""``[known boxes / n, their volume / V_t, newest container's packed volume / V_t, its top / H]``
(:attr:`~tapnet_policy.env.TapEnv.known`, ``n`` its ``known_count``: the boxes still in the source and
the instance's size, unless under the ``seen`` observation)."""
PRECEDENCE_ROWS = 4
"""Rows of a box's precedence ``P_i = [P^M_i, P^XA_i, P^YA_i, P^ZA_i]`` (paper sec. 3.1)."""
BOX_FEATURES = 4 + 3 + PRECEDENCE_ROWS + GLOBAL_FEATURES
"""``[size / container (3), volume / V_t, accessible along X, Y, Z, blockers per row / n (4)]`` +
the globals."""
STATE_FEATURES = 7
"""``[b_j / container (3), accessible, vertical axis one-hot (3)]``."""
EMS_FEATURES = 10
"""``[E_k / container (6), in the newest container, containers opened after it / 4, packed against
the far x side, against the far y side]`` (the last two are the packing corner, zero for DBL)."""
PAIR_FEATURES = 11
"""``[z_rest / H, top / H, (z_rest - EMS bottom) / H, container top after the placement / H,
box volume / V_t, container's packed volume / V_t]`` (what the step compactness is made of), then
the contact of :mod:`tapnet_policy.contact`: ``[bottom contact / footprint, side contact / side
area, (bottom + side contact) / (L W)]``, then the space sealed off under the box: ``[gap volume /
box volume, gap volume / V_t]`` (all zero on invalid pairs)."""
PAIR_FEATURES_OF_LAYOUT = {1: 6, 2: 9, 3: 11, LAYOUT_VERSION: PAIR_FEATURES}
"""Pair features each layout reads. Layouts 2 and 3 only appended features (contact, then the gap)
to the one before, so an older model is served its first ones (:mod:`tapnet_policy.policy_io`)."""
EMS_FEATURES_OF_LAYOUT = {1: 8, 2: 8, 3: 8, LAYOUT_VERSION: EMS_FEATURES}
"""EMS features each layout reads: layout 4 appended the packing corner, which is zero for every
EMS of a DBL-only environment, so an older model is served its first ones there unchanged."""


@dataclass(frozen=True)
class Features:
    """One state as the network reads it (``nb`` known boxes, ``Ns = 6 nb`` box states, ``M`` EMS).

    - ``boxes (nb, BOX_FEATURES) float32``; ``precedence (nb, 4, nb) float32``: ``P_i`` restricted to
      the known boxes, ``precedence[i, r, i']`` = box ``i'`` blocks box ``i`` in row ``r``. An access
      row holds the blockers of the face that is easier to free (``state_precedence``).
    - ``states (Ns, STATE_FEATURES) float32``; ``box_index (Ns,) int64``: each state's box row.
    - ``ems (M, EMS_FEATURES) float32``.
    - ``valid (Ns, M) bool``: the validity mask ``V``; ``pairs (Ns, M, PAIR_FEATURES) float32``.
    - ``global_ (GLOBAL_FEATURES,) float32``.
    - ``state_index (Ns,) int64``: the environment's state index ``j`` of each row.
    """

    boxes: np.ndarray
    precedence: np.ndarray
    states: np.ndarray
    box_index: np.ndarray
    ems: np.ndarray
    valid: np.ndarray
    pairs: np.ndarray
    global_: np.ndarray
    state_index: np.ndarray

    def env_action(self, row: int, k: int) -> tuple[int, int]:
        """The environment pair ``(j, k)`` of feature row ``row`` and EMS ``k``."""
        return int(self.state_index[row]), int(k)

    def row_of(self, j: int) -> int:
        """The feature row of environment state ``j`` (which must be alive)."""
        return int(np.searchsorted(self.state_index, j))


ACTIONS = ("pair", "state")
"""What a network chooses: a (box state, EMS) pair (TAP-Net++), or the box state alone with the EMS
by the Greedy EMS rule (the TAP-Net baseline; its validity mask keeps one EMS per state)."""


def features(env: TapEnv, action: str = "pair") -> Features:
    """The network's view of ``env``'s current state (see :class:`Features`) for ``action``."""
    if action not in ACTIONS:
        raise ValueError(f"action {action!r} is not one of {ACTIONS}")
    obs = env.observation
    size = np.asarray(env.config.container_size, dtype=np.float32)
    volume = float(size.prod())
    known = np.flatnonzero(env.known)
    nb = len(known)
    rows = (N_STATES * known[:, None] + np.arange(N_STATES)).ravel()
    # States 0, 2, 4 of a box stand on its X, Y, Z axis: their rows hold P^M and P^XA, P^YA, P^ZA.
    by_axis = obs.state_precedence[N_STATES * known[:, None] + np.array([0, 2, 4])]  # (nb, 3, 2, n)
    prec = np.concatenate([by_axis[:, :1, 0], by_axis[:, :, 1]], axis=1)[:, :, known]
    newest = env.containers[-1]
    global_ = np.array([nb / env.known_count, env.volumes[known].sum() / volume,
                        newest.packed_volume / volume, newest.heightmap.max() / size[2]],
                       dtype=np.float32)
    local = env.sizes[known].astype(np.float32)
    boxes = np.concatenate([local / size, local.prod(axis=1, keepdims=True) / volume,
                            obs.state_accessible[N_STATES * known[:, None] + np.array([0, 2, 4])],
                            prec.sum(axis=2) / env.known_count,
                            np.broadcast_to(global_, (nb, GLOBAL_FEATURES))], axis=1)
    b = obs.state_sizes[rows].astype(np.float32)
    axis = np.eye(3, dtype=np.float32)[np.tile(np.arange(N_STATES) // 2, nb)]
    states = np.concatenate([b / size, obs.state_accessible[rows, None], axis], axis=1)
    last = len(env.containers) - 1
    age = (last - obs.ems_container).astype(np.float32)[:, None]
    far = np.stack([obs.ems_corner & 1, obs.ems_corner & 2], axis=1) > 0
    ems = np.concatenate([obs.ems / np.tile(size, 2), age == 0, age / 4, far], axis=1)
    z = obs.z_rest[rows].astype(np.float32)
    top = z + b[:, 2:3]
    highest = np.array([c.heightmap.max() for c in env.containers], np.float32)[obs.ems_container]
    packed = np.array([c.packed_volume for c in env.containers], np.float32)[obs.ems_container]
    shape = z.shape
    pairs = np.zeros(shape + (PAIR_FEATURES,), np.float32)
    pairs[..., :6] = np.stack([z / size[2], top / size[2], (z - obs.ems[None, :, 2]) / size[2],
                               np.maximum(top, highest[None]) / size[2],
                               np.broadcast_to(b.prod(axis=1, keepdims=True) / volume, shape),
                               np.broadcast_to(packed[None] / volume, shape)], axis=-1)
    valid = (obs.valid if action == "pair" else greedy_ems_of_each_state(env))[rows]
    r, k = np.nonzero(valid)
    placed = placements(env, rows[r], k)
    bottom, side = contact_areas(*placed)
    ext = b[r]
    pairs[r, k, 6] = bottom / (ext[:, 0] * ext[:, 1])
    pairs[r, k, 7] = side / (2 * ext[:, 2] * (ext[:, 0] + ext[:, 1]))
    pairs[r, k, 8] = (bottom + side) / (size[0] * size[1])
    gap = gap_volumes(*placed)
    pairs[r, k, 9] = gap / ext.prod(axis=1)
    pairs[r, k, 10] = gap / volume
    return Features(boxes=boxes.astype(np.float32), precedence=prec.astype(np.float32),
                    states=states, box_index=np.repeat(np.arange(nb), N_STATES),
                    ems=ems.astype(np.float32), pairs=pairs,
                    valid=valid, global_=global_, state_index=rows)


def collate(batch: list[Features]) -> dict[str, torch.Tensor]:
    """Pad a list of states into the network's batch tensors (``B`` states).

    Returns ``boxes (B, nb, Fb)``, ``box_mask (B, nb) bool``, ``precedence (B, nb, 4, nb)``,
    ``states (B, Ns, Fs)``, ``box_index (B, Ns) int64``,
    ``ems (B, M, Fe)``, ``ems_mask (B, M) bool``, ``valid (B, Ns, M) bool``,
    ``pairs (B, Ns, M, Fp)``, ``global_ (B, G)``; padding is zero / False.
    """
    nb = max(len(f.boxes) for f in batch)
    ns = max(len(f.states) for f in batch)
    m = max(len(f.ems) for f in batch)
    size = len(batch)
    out = {"boxes": np.zeros((size, nb, BOX_FEATURES), np.float32),
           "box_mask": np.zeros((size, nb), bool),
           "precedence": np.zeros((size, nb, PRECEDENCE_ROWS, nb), np.float32),
           "states": np.zeros((size, ns, STATE_FEATURES), np.float32),
           "box_index": np.zeros((size, ns), np.int64),
           "ems": np.zeros((size, m, EMS_FEATURES), np.float32),
           "ems_mask": np.zeros((size, m), bool),
           "valid": np.zeros((size, ns, m), bool),
           "pairs": np.zeros((size, ns, m, PAIR_FEATURES), np.float32),
           "global_": np.stack([f.global_ for f in batch])}
    for i, f in enumerate(batch):
        b, s, e = len(f.boxes), len(f.states), len(f.ems)
        out["boxes"][i, :b] = f.boxes
        out["box_mask"][i, :b] = True
        out["precedence"][i, :b, :, :b] = f.precedence
        out["states"][i, :s] = f.states
        out["box_index"][i, :s] = f.box_index
        out["ems"][i, :e] = f.ems
        out["ems_mask"][i, :e] = True
        out["valid"][i, :s, :e] = f.valid
        out["pairs"][i, :s, :e] = f.pairs
    return {key: torch.from_numpy(value) for key, value in out.items()}


def to_pairs(flat: torch.Tensor, feats: list[Features]) -> tuple[list, list]:
    """Flat pair indices of a :func:`collate` batch -> per-state ``(row, k)`` in each state's own
    layout, and the environment pairs."""
    m = max(len(f.ems) for f in feats)
    rows_k = [divmod(int(a), m) for a in flat]
    return rows_k, [f.env_action(r, k) for f, (r, k) in zip(feats, rows_k)]


def flat_actions(rows_k: list, m: int) -> torch.Tensor:
    """Per-state ``(row, k)`` -> flat indices in a batch padded to ``m`` EMS."""
    return torch.tensor([r * m + k for r, k in rows_k])
