"""`tapnet-perception-bench`: accuracy and speed of perception on simulated scenes.

    tapnet-perception-bench --scenes K --seed S --out FILE [--look color|cardboard] [--noise]
                            [--boxes N] [--container-scenes M]

Source side: K casual scenes (N boxes of the benchmark's RAND sizes dropped into the source area and
settled, ``tapnet_sim``), each perceived from the source camera and scored by ``perception_scoring``.
Target side: M scenes with boxes placed axis-aligned into the container (stacked on a true height map,
then settled), perceived from the container camera; the height map is compared cell by cell with the
one rasterised from the settled true poses. ``heightmap_within_1_unit`` is over the cells the camera
observed; cells hidden in perspective shadows are filled conservatively (occupied, see
``container_perception``), and ``heightmap_within_1_unit_all_cells`` counts them too.

Each source scene's ``packing`` lists the correct detections (not cut by the border) with the true box
each matched: sizes (m) and ``world_T_box`` (16 numbers, row-major) of both and whether the true box
has a free top, so that
``tools/perception_compactness.py`` can pack the same boxes once as perceived and once as they are
(perception may not import the policy, which packs).

The simulator is imported with ``importlib`` inside functions: perception itself depends on no other
tapnet package (the import-direction test checks the static imports).

``ms_per_frame`` is the median CPU time of ``perceive_source`` in this process with OpenCV held to one
thread (the process's CPU time, so other load on the machine does not count); ``ms_per_frame_wall``
is the wall-clock median for reference.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import sys
import time

import cv2
import numpy as np

from . import perception_scoring as scoring
from .container_perception import ContainerGrid, container_heightmap
from .rgbd import RgbdFrame
from .source_perception import perceive_source


def _sim():
    """The simulator modules the bench uses, imported on first use."""
    return {name: importlib.import_module(f"tapnet_sim.{name}") for name in ("cell", "config", "cli")}


def _config(look: str, noise: bool):
    config = _sim()["config"]
    return dataclasses.replace(config.SimConfig(), look=config.LookConfig(style=look),
                               depth_noise=config.DepthNoiseConfig() if noise else None)


def _frame(cell, camera_name: str, rng) -> tuple[RgbdFrame, np.ndarray]:
    capture = cell.capture(camera_name, rng)
    camera = cell.cameras[camera_name]
    frame = RgbdFrame(color=capture.color, depth=capture.depth, K=camera.K, world_T_camera=camera.world_T_camera,
                      support_z=cell.config.table.top_z_m)
    return frame, capture.segmentation


def score_source_scene(seed: int, look: str, noise: bool, n_boxes: int) -> dict:
    """Drop, settle, perceive and score one source scene; returns its counts, errors and timings."""
    sim = _sim()
    rng = np.random.default_rng(seed)
    sizes_units = sim["cli"].generate_sizes("rand", n_boxes, rng)
    with sim["cell"].Cell(_config(look, noise)) as cell:
        cell.scene.add_boxes_stacked(sizes_units, rng)
        frame, box_ids = _frame(cell, "source", rng)
        truth = cell.scene.boxes()
    true_sizes = np.array([b.size_m for b in truth])
    true_poses = np.array([b.world_T_box for b in truth])
    start_cpu, start_wall = time.process_time(), time.perf_counter()
    result = perceive_source(frame)
    cpu_ms, wall_ms = 1e3 * (time.process_time() - start_cpu), 1e3 * (time.perf_counter() - start_wall)
    sizes = np.array([b.size for b in result.boxes]).reshape(-1, 3)
    poses = np.array([b.world_T_box for b in result.boxes]).reshape(-1, 4, 4)
    truncated = np.array([b.truncated for b in result.boxes], bool)
    free = scoring.free_tops(true_sizes, true_poses, box_ids, frame.K, frame.world_T_camera)
    matched = scoring.match(true_sizes, true_poses, [b.seen_top_centre for b in result.boxes],
                             poses[:, :3, 2])
    seen_errors, estimated_errors, yaw, tilt = [], [], [], []
    for k, t in enumerate(matched):
        if t >= 0 and free[t]:
            errors, yaw_k, tilt_k = scoring.size_and_yaw_errors(sizes[k], poses[k], true_sizes[t], true_poses[t])
            uncertain = result.boxes[k].uncertain
            seen_errors += errors[~uncertain].tolist()
            estimated_errors += errors[uncertain].tolist()
            yaw.append(yaw_k)
            tilt.append(tilt_k)
    relevant = free | np.isin(np.arange(len(true_sizes)), matched)
    found = np.flatnonzero((matched >= 0) & ~truncated)
    packing = {"metres_per_unit": cell.config.scale.metres_per_unit, "support_z": frame.support_z,
               "free_top": free[matched[found]].tolist(), "true_sizes_m": true_sizes[matched[found]].tolist(),
               "true_world_T_box": true_poses[matched[found]].reshape(-1, 16).tolist(),
               "sizes_m": sizes[found].tolist(), "world_T_box": poses[found].reshape(-1, 16).tolist()}
    edges = scoring.precedence_counts(true_sizes, true_poses, sizes, poses, matched, frame.support_z, relevant)
    return {"seed": seed, "status": result.status, "boxes": len(true_sizes), "free_tops": int(free.sum()),
            "recalled": int(np.isin(np.flatnonzero(free), matched).sum()), "detections": int((~truncated).sum()),
            "correct": int(((matched >= 0) & ~truncated).sum()), "truncated": int(truncated.sum()),
            "seen_size_errors_m": seen_errors, "estimated_size_errors_m": estimated_errors, "yaw_errors_deg": yaw,
            "tilt_errors_deg": tilt, "edges_tp_fp_fn": np.sum(list(edges.values()), axis=0).tolist(),
            "edges_tp_fp_fn_by_kind": edges, "cpu_ms": cpu_ms, "wall_ms": wall_ms,
            "packing": packing}


def true_heightmap(poses: np.ndarray, sizes: np.ndarray, grid: ContainerGrid) -> np.ndarray:
    """(L, W) int32 heights rasterised from box poses: the highest box corner over each cell centre."""
    length, width, _ = grid.inner_size_units
    m = grid.metres_per_unit
    container_T_world = np.linalg.inv(grid.world_T_container)
    xs, ys = np.meshgrid((np.arange(length) + 0.5) * m, (np.arange(width) + 0.5) * m, indexing="ij")
    h = np.zeros((length, width))
    for pose, size in zip(poses, sizes):
        local_pose = container_T_world @ pose
        rel = np.stack([xs - local_pose[0, 3], ys - local_pose[1, 3]], axis=-1) @ local_pose[:2, :2]
        inside = np.all(np.abs(rel[..., :2]) < size[:2] / 2, axis=-1)
        h[inside] = np.maximum(h[inside], (local_pose[2, 3] + size[2] / 2) / m)
    return np.rint(h).astype(np.int32)


def score_container_scene(seed: int, look: str, noise: bool, n_boxes: int = 12) -> dict:
    """Place boxes axis-aligned into the container, settle, and compare the perceived height map."""
    sim = _sim()
    rng = np.random.default_rng(seed)
    config = _config(look, noise)
    with sim["cell"].Cell(config) as cell:
        container = cell.scene.containers[0]
        inner = tuple(int(v) for v in config.containers[0].inner_size_units)
        grid = ContainerGrid(container.world_T_grid, inner, config.scale.metres_per_unit)
        h = np.zeros(inner[:2], np.int32)
        placed = []
        for _ in range(n_boxes * 4):
            if len(placed) == n_boxes:
                break
            size = rng.integers(15, 45, 3)
            x, y = rng.integers(0, inner[0] - size[0] + 1), rng.integers(0, inner[1] - size[1] + 1)
            under = h[x:x + size[0], y:y + size[1]]
            z = int(under.max())
            if z + size[2] > inner[2] or np.mean(under == z) < 0.8:
                continue
            centre = config.scale.to_m([x + size[0] / 2, y + size[1] / 2, z + size[2] / 2 + 0.1])
            world_T_box = container.world_T_grid.copy()
            world_T_box[:3, 3] = container.world_T_grid[:3, :3] @ centre + container.world_T_grid[:3, 3]
            cell.scene.spawn_box(size, world_T_box)
            h[x:x + size[0], y:y + size[1]] = z + size[2]
            placed.append(size)
        cell.scene.settle()
        frame, _ = _frame(cell, "container", rng)
        truth = cell.scene.boxes()
    expected = true_heightmap(np.array([b.world_T_box for b in truth]), np.array([b.size_m for b in truth]), grid)
    view = container_heightmap(frame, grid)
    within = np.abs(view.heightmap.astype(int) - expected) <= 1
    return {"seed": seed, "status": view.status, "cells": int(within.size), "observed": int(view.observed.sum()),
            "observed_within_1_unit": int(within[view.observed].sum()), "within_1_unit": int(within.sum())}


def _f1(tp, fp, fn) -> float:
    """F1 score of edge counts; 0 when there are no edges at all."""
    return float(2 * tp / max(2 * tp + fp + fn, 1))


def summarise(source: list[dict], container: list[dict]) -> dict:
    """The benchmark's headline figures over all scenes."""
    total = {key: sum(s[key] for s in source) for key in ("free_tops", "recalled", "detections", "correct")}
    seen = np.concatenate([s["seen_size_errors_m"] for s in source] + [[]]) * 1e3
    estimated = np.concatenate([s["estimated_size_errors_m"] for s in source] + [[]]) * 1e3
    yaw = np.concatenate([s["yaw_errors_deg"] for s in source] + [[]])
    tilt = np.concatenate([s["tilt_errors_deg"] for s in source] + [[]])
    tp, fp, fn = np.sum([s["edges_tp_fp_fn"] for s in source], axis=0)
    by_kind = {kind: np.sum([s["edges_tp_fp_fn_by_kind"][kind] for s in source], axis=0).reshape(3)
               for kind in scoring.EDGE_KINDS}

    def quantile(values, q):
        return float(np.quantile(values, q)) if len(values) else None

    cells = sum(c["cells"] for c in container)
    return {
        "scenes": len(source), "boxes": sum(s["boxes"] for s in source), "free_tops": total["free_tops"],
        "recall": total["recalled"] / max(total["free_tops"], 1),
        "precision": total["correct"] / max(total["detections"], 1),
        "truncated_detections": sum(s["truncated"] for s in source),
        "size_err_median_mm": quantile(seen, 0.5), "size_err_p95_mm": quantile(seen, 0.95),
        "estimated_extent_err_median_mm": quantile(estimated, 0.5),
        "estimated_extent_err_p95_mm": quantile(estimated, 0.95),
        "estimated_extents": int(len(estimated)), "seen_extents": int(len(seen)),
        "yaw_err_median_deg": quantile(yaw, 0.5), "yaw_err_p95_deg": quantile(yaw, 0.95),
        "tilt_err_median_deg": quantile(tilt, 0.5),
        "precedence_f1": _f1(tp, fp, fn), "precedence_tp_fp_fn": [int(tp), int(fp), int(fn)],
        "precedence_f1_by_kind": {kind: _f1(*counts) for kind, counts in by_kind.items()},
        "precedence_tp_fp_fn_by_kind": {kind: counts.tolist() for kind, counts in by_kind.items()},
        "container_scenes": len(container),
        "heightmap_within_1_unit": sum(c["observed_within_1_unit"] for c in container)
        / max(sum(c["observed"] for c in container), 1),
        "heightmap_observed_fraction": sum(c["observed"] for c in container) / max(cells, 1),
        "heightmap_within_1_unit_all_cells": sum(c["within_1_unit"] for c in container) / max(cells, 1),
        "ms_per_frame": quantile([s["cpu_ms"] for s in source], 0.5),
        "ms_per_frame_p95": quantile([s["cpu_ms"] for s in source], 0.95),
        "ms_per_frame_wall": quantile([s["wall_ms"] for s in source], 0.5),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tapnet-perception-bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, required=True, help="number of source scenes")
    parser.add_argument("--seed", type=int, default=0, help="first scene seed; scene k uses seed + k")
    parser.add_argument("--out", required=True, help="JSON file to write")
    parser.add_argument("--look", choices=("color", "cardboard"), default="color", help="box appearance")
    parser.add_argument("--noise", action="store_true", help="add the default depth noise model")
    parser.add_argument("--boxes", type=int, default=8, help="boxes per source scene")
    parser.add_argument("--container-scenes", type=int, default=None, help="container scenes (default K / 4, >= 1)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    cv2.setNumThreads(1)
    n_container = max(1, args.scenes // 4) if args.container_scenes is None else args.container_scenes
    source, container = [], []
    for k in range(max(args.scenes, 1)):
        # Container scenes are spread among the source scenes and the file is rewritten after each one,
        # so that a long run can be read while it goes.
        if k < args.scenes:
            source.append(score_source_scene(args.seed + k, args.look, args.noise, args.boxes))
        while len(container) < (k + 1) * n_container // max(args.scenes, 1):
            container.append(score_container_scene(args.seed + len(container), args.look, args.noise))
        summary = summarise(source, container)
        with open(args.out, "w") as f:
            json.dump({"settings": vars(args), "summary": summary, "source_scenes": source,
                       "container_scenes": container}, f, indent=1)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
