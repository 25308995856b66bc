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
from tapnet_sim.renderer import load_renderer
from tapnet_sim.robot import Robot
from tapnet_sim.scene import Scene
from tapnet_sim.suction import SuctionGripper

CAMERA_NAMES = ("source", "container")
"""The two RGBD cameras; 'overview' is a third, for figures."""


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
        self.suction = SuctionGripper(self.robot, self.scene.box_bodies)
        cameras = {"source": config.source_camera, "container": config.container_camera,
                   "overview": config.overview_camera}
        self.cameras = {name: RgbdCamera(self.client, name, camera, self.renderer,
                                         config.depth_noise if name in CAMERA_NAMES else None)
                        for name, camera in cameras.items()}

    def capture(self, camera: str, rng: Optional[np.random.Generator] = None) -> RgbdFrame:
        """Render camera `camera` ('source', 'container' or 'overview'); `rng` feeds the depth noise."""
        return self.cameras[camera].capture(self.scene.box_bodies, rng)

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
