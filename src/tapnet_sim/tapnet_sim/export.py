"""The scene folder on disk: per camera color.png, depth.npy, camera.json; ground_truth.json; overview.png.

camera.json: `width`, `height`, `K` (9 numbers, row-major), `world_T_camera` (16 numbers, row-major; camera
frame OpenCV: x right, y down, z forward; world z up), `table_z` (support surface height in world, m),
`renderer`. ground_truth.json: `metres_per_unit` and per box `id`, `size_m`, `size_units`, `world_T_box`
(16 numbers, row-major) and `visible_pixels` per camera; `container_contents` (box ids per container).
"""
import json
import os

import cv2
import numpy as np

from tapnet_sim.camera import RgbdCamera, RgbdFrame
from tapnet_sim.cell import Cell


def camera_json(camera: RgbdCamera, table_z_m: float) -> dict:
    """The camera.json content of `camera`."""
    return {"width": camera.config.width, "height": camera.config.height,
            "K": camera.K.flatten().tolist(), "world_T_camera": camera.world_T_camera.flatten().tolist(),
            "table_z": table_z_m, "renderer": camera.renderer.name}


def write_camera_folder(folder: str, camera: RgbdCamera, frame: RgbdFrame, table_z_m: float) -> None:
    """Write color.png (8-bit RGB), depth.npy (float32 m, NaN: no return) and camera.json into `folder`."""
    os.makedirs(folder, exist_ok=True)
    write_png(os.path.join(folder, "color.png"), frame.color)
    np.save(os.path.join(folder, "depth.npy"), frame.depth.astype(np.float32))
    with open(os.path.join(folder, "camera.json"), "w") as f:
        json.dump(camera_json(camera, table_z_m), f, indent=1)


def write_png(path: str, rgb: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 RGB image as PNG."""
    if not cv2.imwrite(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")


def ground_truth_json(cell: Cell, frames: dict[str, RgbdFrame]) -> dict:
    """ground_truth.json content: every box, its pixels in each of `frames` (camera name -> frame)."""
    boxes = []
    for box in cell.scene.boxes():
        visible = {name: int(np.count_nonzero(frame.segmentation == box.box_id)) for name, frame in frames.items()}
        boxes.append({"id": box.box_id, "size_m": box.size_m.tolist(), "size_units": box.size_units.tolist(),
                      "world_T_box": box.world_T_box.flatten().tolist(), "visible_pixels": visible})
    return {"metres_per_unit": cell.config.scale.metres_per_unit, "boxes": boxes,
            "container_contents": cell.scene.container_contents()}


def write_scene_folder(out: str, cell: Cell, rng: np.random.Generator) -> dict:
    """Capture both cameras and the overview of `cell` and write the whole folder; returns the ground truth."""
    table_z = cell.config.table.top_z_m
    frames = {name: cell.capture(name, rng) for name in ("source", "container")}
    for name, frame in frames.items():
        write_camera_folder(os.path.join(out, name), cell.cameras[name], frame, table_z)
    write_png(os.path.join(out, "overview.png"), cell.capture("overview").color)
    truth = ground_truth_json(cell, frames)
    with open(os.path.join(out, "ground_truth.json"), "w") as f:
        json.dump(truth, f, indent=1)
    return truth
