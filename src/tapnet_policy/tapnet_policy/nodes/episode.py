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


def episode_result(records, locations, containers_opened: int, container_size, true_sizes_units: np.ndarray,
                   multi: bool) -> dict:
    """C, N_t, delta_N_t, packed and total of an episode, measured on what really is in the containers.

    ``locations`` (n,) is where the simulator finds each source box at the end (``k >= 0``: container
    ``k``): C and N_t count the true volumes of the boxes in each container, so a box perceived larger
    than it is cannot raise C, and one that fell out does not count. ``C_planned`` is the same figure
    from the planned extents of the cell's placements (``records``), what the policy believed.
    """
    sizes = np.asarray(true_sizes_units).reshape(-1, 3)
    locations = np.asarray(locations)
    volume = int(np.prod(container_size))
    opened = max(containers_opened, 1)
    true_volumes = [int(np.prod(sizes[locations == c], axis=1).sum()) for c in range(opened)]
    planned_volumes = [0] * opened
    for container, _, _, _, extent in records:
        planned_volumes[container] += int(np.prod(extent))
    source_volume = int(np.prod(sizes, axis=1).sum())
    metrics = episode_metrics(true_volumes, volume, source_volume, packed=len(records), total=len(sizes),
                              multi=multi)
    planned = episode_metrics(planned_volumes, volume, source_volume, packed=len(records), total=len(sizes),
                              multi=multi)
    return {**asdict(metrics), "C_planned": planned.C}


def render_episode(records, containers_opened: int, container_size, path: str, title: str) -> None:
    """PNG of the packed containers of an episode."""
    render_containers(placements_by_container(records, containers_opened - 1), container_size, path, title)


def mean_of(results: list[dict], key: str) -> float | None:
    """Mean of ``key`` over episode results where it is a number; None when none is."""
    values = [r[key] for r in results if isinstance(r.get(key), (int, float)) and not isinstance(r.get(key), bool)]
    return float(np.mean(values)) if values else None


def stats_ms(values) -> dict | None:
    """p50, p95, max, mean and count of millisecond figures; None when there are none."""
    values = np.asarray(values, float)
    if not len(values):
        return None
    return {"p50": float(np.percentile(values, 50)), "p95": float(np.percentile(values, 95)),
            "max": float(values.max()), "mean": float(values.mean()), "count": int(len(values))}


def lower_bound_containers(true_sizes_units: np.ndarray, container_size) -> int:
    """``ceil(sum V_i / V_t)``: the fewest containers the source could fill."""
    total = int(np.prod(np.asarray(true_sizes_units).reshape(-1, 3), axis=1).sum())
    return math.ceil(total / int(np.prod(container_size)))
