"""Bookkeeping of one cell episode without ROS: placements, episode metrics, the result line.

Grid units throughout (the packing core's); a placement is ``(container, pick, state, corner, extent)``.
"""
from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from ..metrics import episode_metrics
from ..render import render_containers
from ..decision import placements_by_container


def episode_result(records, containers_opened: int, container_size, true_sizes_units: np.ndarray,
                   multi: bool) -> dict:
    """C, N_t, delta_N_t, packed and total of an episode from its placements and the true source boxes."""
    volumes = [0] * max(containers_opened, 1)
    for container, _, _, _, extent in records:
        volumes[container] += int(np.prod(extent))
    source_volume = int(np.prod(np.asarray(true_sizes_units).reshape(-1, 3), axis=1).sum())
    metrics = episode_metrics(volumes, int(np.prod(container_size)), source_volume, packed=len(records),
                              total=len(true_sizes_units), multi=multi)
    return asdict(metrics)


def render_episode(records, containers_opened: int, container_size, path: str, title: str) -> None:
    """PNG of the packed containers of an episode."""
    render_containers(placements_by_container(records, containers_opened - 1), container_size, path, title)


def mean_of(results: list[dict], key: str) -> float | None:
    """Mean of ``key`` over episode results where it is a number; None when none is."""
    values = [r[key] for r in results if isinstance(r.get(key), (int, float)) and not isinstance(r.get(key), bool)]
    return float(np.mean(values)) if values else None


def lower_bound_containers(true_sizes_units: np.ndarray, container_size) -> int:
    """``ceil(sum V_i / V_t)``: the fewest containers the source could fill."""
    total = int(np.prod(np.asarray(true_sizes_units).reshape(-1, 3), axis=1).sum())
    return math.ceil(total / int(np.prod(container_size)))
