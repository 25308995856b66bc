"""The simulated packing cell: one pybullet client holding the scene, the UR5e with suction and the cameras.

Use it as a context manager so the client is disconnected:

    with Cell(SimConfig()) as cell:
        cell.scene.add_boxes_stacked(sizes_units, np.random.default_rng(0))
        frame = cell.capture("source", np.random.default_rng(1))
"""
from typing import Optional

import numpy as np
import pybullet as p

from tapnet_sim.camera import RgbdCamera, RgbdFrame
from tapnet_sim.config import SimConfig
from tapnet_sim.frames import pose_from_matrix
from tapnet_sim.renderer import load_renderer
from tapnet_sim.robot import Robot
from tapnet_sim.scene import Scene
from tapnet_sim.suction import SuctionGripper


def held_tip_pose(tip_m) -> np.ndarray:
    """(4, 4) world_T_tip of a suction tip at `tip_m` pointing straight down (z down, x along world x)."""
    pose = np.diag([1.0, -1.0, -1.0, 1.0])
    pose[:3, 3] = tip_m
    return pose


CAMERA_NAMES = ("source", "container")
"""The two RGBD cameras that stream; 'held_box' measures a held box on request, 'overview' is for figures."""


class Cell:
    """A fresh pybullet client (DIRECT: headless) with everything of `config` spawned in it."""

    def __init__(self, config: SimConfig = SimConfig(), prefer_egl: bool = True):
        self.config = config
        self.client = p.connect(p.DIRECT)
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setTimeStep(1.0 / config.physics.physics_hz, physicsClientId=self.client)
        self.renderer = load_renderer(self.client, prefer_egl)
        """Which renderer draws the images ('egl' or 'tiny')."""
        self.scene = Scene(self.client, config)
        self.robot = Robot(self.client, config, self.scene.world_T_robot_base, self.name_of_body)
        self.scene.arm_brake = self.robot.braked
        self.suction = SuctionGripper(self.robot, self.scene.box_bodies)
        cameras = {"source": config.source_camera, "container": config.container_camera,
                   "held_box": config.held_box_camera, "overview": config.overview_camera}
        self.cameras = {name: RgbdCamera(self.client, name, camera, self.renderer,
                                         config.depth_noise if name != "overview" else None)
                        for name, camera in cameras.items()}

    def capture(self, camera: str, rng: Optional[np.random.Generator] = None) -> RgbdFrame:
        """Render camera `camera` ('source', 'container', 'held_box' or 'overview'); `rng` feeds the depth
        noise."""
        return self.cameras[camera].capture(self.scene.box_bodies, rng)

    def show_held_box(self, box_id: int, world_T_tip_pick: np.ndarray,
                      rng: Optional[np.random.Generator] = None) -> tuple[RgbdFrame, np.ndarray]:
        """Frame of the measuring camera with box `box_id` held as a suction tip at `world_T_tip_pick`
        (on the grasped face, z into the box) would hold it once lifted to the measuring station, and
        that station's world_T_tip. The box is put back exactly where it was (no physics step runs in
        between): the shortcut shows the measurement of a held box without moving the pile."""
        station = held_tip_pose(self.config.held_box_tip_m)
        body = self.scene.box_bodies[box_id]
        before = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        held = station @ np.linalg.inv(world_T_tip_pick) @ self.scene.world_T_box(box_id)
        p.resetBasePositionAndOrientation(body, *pose_from_matrix(held), physicsClientId=self.client)
        try:
            frame = self.cameras["held_box"].capture(self.scene.box_bodies, rng, segmentation=False)
        finally:
            p.resetBasePositionAndOrientation(body, *before, physicsClientId=self.client)
        return frame, station

    def name_of_body(self, body: int) -> str:
        """Human-readable name of a pybullet body, for collision reports and errors."""
        scene = self.scene
        names = {scene.floor: "floor", scene.table: "table", scene.pedestal: "pedestal"}
        if scene.source_walls is not None:
            names[scene.source_walls] = "source walls"
        names.update({c.body: f"container {i}" for i, c in enumerate(scene.containers)})
        if body in names:
            return names[body]
        box = scene.box_id_of_body(body)
        return f"box {box}" if box >= 0 else ("robot" if body == self.robot.body else f"body {body}")

    def close(self) -> None:
        """Disconnect the pybullet client."""
        if p.isConnected(self.client):
            p.disconnect(self.client)

    def __enter__(self) -> "Cell":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
