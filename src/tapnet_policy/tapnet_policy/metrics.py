"""Packing quality measures of the benchmark (paper sec. 4.1).

Only boxes that are actually in a container count. A container is *used* when it holds a box.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class EpisodeMetrics:
    """Quality of one finished episode.

    ``C`` mean compactness over used containers (packed volume / container volume); ``N_t`` used
    containers; ``delta_N_t`` ``N_t - ceil(sum V_i / V_t)`` over all source boxes (``None`` in the
    single setting, where it means nothing); ``packed`` boxes packed of ``total``.
    """

    C: float
    N_t: int
    delta_N_t: int | None
    packed: int
    total: int


def episode_metrics(packed_volumes: list[int], container_volume: int, source_volume: int,
                    packed: int, total: int, multi: bool) -> EpisodeMetrics:
    """Metrics from the packed volume of each opened container and the total source volume."""
    used = [v for v in packed_volumes if v > 0]
    n_t = len(used)
    c = sum(v / container_volume for v in used) / n_t if n_t else 0.0
    delta = n_t - math.ceil(source_volume / container_volume) if multi else None
    return EpisodeMetrics(C=c, N_t=n_t, delta_N_t=delta, packed=packed, total=total)


def fill_squared(packed_volumes: list[int], container_volume: int) -> float:
    """Falkenauer's bin-packing fitness: the mean squared fill of the used containers (0 with none).

    With every box packed, ``C`` in the multi settings is the source volume over ``N_t`` containers, a
    step function of ``N_t`` that tells a learner nothing until a container is saved. For a fixed
    ``N_t`` the mean squared fill is highest when the early containers are full and the last one is
    nearly empty, the state one denser container away from needing one container fewer, so it ranks
    packings on the way there. In the single setting it orders packings as ``C`` does.
    """
    fills = [v / container_volume for v in packed_volumes if v > 0]
    return sum(f * f for f in fills) / len(fills) if fills else 0.0
