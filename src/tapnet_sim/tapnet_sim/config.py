"""Everything that fixes the simulated cell, as frozen dataclasses with one docstring a field.

Frames: the world frame has z up and its origin on the floor below the robot base; the table top is the
plane z = `TableConfig.top_z_m`. The robot sits at the world origin on a pedestal between the source area
(y < 0) and the container(s) (y > 0). Sizes of boxes and containers are in integer grid units and turn into
metres only through `SimConfig.scale` (see `units.py`).
"""
from dataclasses import dataclass, field
from typing import Literal, Optional

from tapnet_sim.units import GridScale

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class TableConfig:
    """The workspace table: a solid block standing on the floor, centred on the world origin in x, y."""

    top_z_m: float = 0.75
    """Height of the support surface in world (m); written to camera.json as `table_z`."""
    size_xy_m: tuple[float, float] = (1.6, 2.2)
    """Table top extent along world x and y (m): room around the source area for boxes that spill."""


@dataclass(frozen=True)
class AreaConfig:
    """The source area: the rectangle on the table where boxes are dropped or laid out."""

    centre_xy_m: tuple[float, float] = (0.0, -0.46)
    """Centre of the rectangle in world x, y (m): its near edge 0.18 m from the robot base axis
    (`RobotConfig.min_reach_m`), its far corners 0.82 m (`max_reach_m`)."""
    size_xy_m: tuple[float, float] = (0.70, 0.56)
    """Extent along world x and y (m): 175 x 140 units, the widest rectangle in the robot's reach that still
    holds the benchmark's 140 x 140 layout. 20 RAND boxes hold about 0.12 m^3 (1.8 containers), so however
    they are dropped a casual pile over this area stands about 0.6 m tall (0.8 m at most): over the
    0.56 m square it stood 0.86 m (up to 1.3 m), above the arm's shoulder. No box's longest edge may exceed
    the shorter side."""
    wall_height_m: float = 0.25
    """Height above the table top of the walls around the area (m), so that dropped boxes that tumble off
    the pile stay in it; 0 for no walls. Below the wrist of the arm whenever the cup reaches the table."""
    wall_m: float = 0.01
    """Thickness of those walls (m); they stand just outside the area."""


@dataclass(frozen=True)
class ContainerConfig:
    """One open-top target container standing on the table, axis-aligned with the world."""

    centre_xy_m: tuple[float, float] = (0.0, 0.52)
    """Centre of the container's inner floor in world x, y (m)."""
    inner_size_units: tuple[int, int, int] = (100, 100, 100)
    """Inner length, width and wall height in grid units (the benchmark's 100 x 100 x 100)."""
    wall_m: float = 0.01
    """Thickness of the floor plate and of each wall (m)."""


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole RGBD camera given by where it looks from and to; intrinsics fx, fy in pixels."""

    eye_m: Vec3
    """Optical centre in world (m)."""
    target_m: Vec3
    """World point on the optical axis (m)."""
    up_world: Vec3 = (1.0, 0.0, 0.0)
    """World direction that appears as up (-y of the OpenCV camera frame) in the image; not the view axis."""
    width: int = 640
    """Image width (px)."""
    height: int = 480
    """Image height (px)."""
    fx: float = 600.0
    """Focal length along image x (px)."""
    fy: float = 600.0
    """Focal length along image y (px)."""
    near_m: float = 0.1
    """Near clipping plane along the optical axis (m)."""
    far_m: float = 3.0
    """Far clipping plane (m); depth at or beyond it reads NaN (no return)."""


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Axial depth noise of a structured-light sensor: sigma(z) = sigma0 + k * z**2, plus random dropout.

    The quadratic growth follows the Kinect-style model of Nguyen et al. (2012); pixels that drop out read
    NaN, as a real sensor's holes do. Noise is drawn from the generator the caller passes (seeded).
    """

    sigma0_m: float = 0.0005
    """Noise standard deviation at zero range (m)."""
    k_per_m: float = 0.0015
    """Quadratic coefficient (1/m): at 1 m range sigma is sigma0 + k."""
    dropout: float = 0.002
    """Fraction of valid pixels set to NaN at random."""


@dataclass(frozen=True)
class LookConfig:
    """How boxes look to the cameras."""

    style: Literal["color", "cardboard"] = "color"
    """`color`: one distinct flat colour a box; `cardboard`: a uniform brown texture with darker edges."""
    seam_m: float = 0.0005
    """Each box's collision and visual shape is this much smaller than its nominal size along every axis,
    so that touching boxes show a seam instead of merging into one solid."""


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulation rates and settling rule."""

    physics_hz: int = 1000
    """Physics step rate (Hz); a multiple of `control_hz`."""
    control_hz: int = 500
    """Joint position controller rate (Hz), the UR e-series servo rate."""
    settle_hz: int = 240
    """Physics step rate while boxes drop and settle with the robot idle (Hz): pybullet's default, 4x cheaper."""
    settle_max_s: float = 4.0
    """Longest simulated time a settle may take (s) before it gives up and reports not settled."""
    settle_speed_mps: float = 0.002
    """A scene is settled once every box moves slower than this (m/s) ..."""
    settle_spin_radps: float = 0.02
    """... and turns slower than this (rad/s)."""
    box_density_kgpm3: float = 150.0
    """Density of a box (kg/m^3): light, as packed cartons are; mass = density * volume."""
    friction: float = 0.6
    """Lateral friction coefficient of boxes, table and containers."""


@dataclass(frozen=True)
class RobotConfig:
    """The UR5e on its pedestal and the suction cup at tool0."""

    pedestal_height_m: float = 0.60
    """Height of the pedestal block under the robot base, above the table top (m): the shoulder stands
    0.76 m above the table, over the casual pile (about 0.6 m), so the upper arm reaches out above it
    rather than through it; the container floor and the far corners of the source area stay in reach."""
    pedestal_side_m: float = 0.18
    """Side of the square block the robot base stands on (m)."""
    home_q_rad: tuple[float, ...] = (3.1416, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)
    """Joint positions at start, shoulder_pan ... wrist_3 (rad): arm over the back of the table, out of both
    cameras' views."""
    min_reach_m: float = 0.18
    """Targets closer than this to the base axis, horizontally, are refused (m): the arm's inner dead zone."""
    max_reach_m: float = 0.82
    """Targets farther than this from the base axis, horizontally, are refused (m): a top-down pick at table
    height is still possible there with the cup fitted (UR5e nominal reach 0.85 m)."""
    cup_length_m: float = 0.30
    """Length of the suction tool (an extension with the cup at its end) along tool0's z axis (m); its tip is
    the grasp point. Long enough that the wrist stays clear of the neighbours of a box picked from the pile
    and, but for the smallest boxes, above the rim of the 0.4 m deep container while the cup places a box on
    its floor."""
    cup_radius_m: float = 0.02
    """Radius of the suction cup (m)."""
    grip_distance_m: float = 0.003
    """Activation holds the nearest box whose surface is within this distance of the cup tip (m)."""
    position_gain: float = 0.2
    """pybullet position-control gain (dimensionless, per physics step) of every joint motor."""


@dataclass(frozen=True)
class SimConfig:
    """The whole cell. `SimConfig()` is the default cell: one container, robot between it and the source."""

    scale: GridScale = field(default_factory=GridScale)
    """Grid units to metres (4 mm a unit by default)."""
    table: TableConfig = field(default_factory=TableConfig)
    """The workspace table."""
    source: AreaConfig = field(default_factory=AreaConfig)
    """Where source boxes are dropped or laid out."""
    containers: tuple[ContainerConfig, ...] = (ContainerConfig(),)
    """Target containers, one or more."""
    source_camera: CameraConfig = CameraConfig(eye_m=(0.0, -0.47, 2.55), target_m=(0.0, -0.47, 0.75))
    """RGBD camera over the source area, 1.8 m above the table: a casual pile of 20 boxes stands up to 0.8 m."""
    container_camera: CameraConfig = CameraConfig(eye_m=(0.0, 0.52, 1.75), target_m=(0.0, 0.52, 0.75))
    """RGBD camera over the container(s), 1 m above the table."""
    held_box_tip_m: Vec3 = (3.0, 0.0, 1.5)
    """Where the suction tip holds a picked box over the measuring camera (world, m; tip pointing down),
    far from everything else, so that the camera sees the box alone."""
    held_box_camera: CameraConfig = CameraConfig(eye_m=(3.0, 0.0, 0.6), target_m=(3.0, 0.0, 1.5), fx=500.0,
                                                 fy=500.0)
    """Measuring camera looking straight up at the held box's bottom face from 0.9 m below the tip: it sees
    the face opposite the grasped one, whose distance from the tip is the box's hidden extent."""
    overview_camera: CameraConfig = CameraConfig(
        eye_m=(1.7, 0.0, 1.9), target_m=(0.0, 0.0, 0.85), up_world=(0.0, 0.0, 1.0), fx=450.0, fy=450.0)
    """Oblique view of the whole cell, for figures only."""
    look: LookConfig = field(default_factory=LookConfig)
    """Box appearance and seam."""
    depth_noise: Optional[DepthNoiseConfig] = None
    """Depth noise model; None gives exact depth."""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    """Rates and settling."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """Robot placement and suction."""

    def __post_init__(self):
        if self.physics.physics_hz % self.physics.control_hz:
            raise ValueError(f"physics_hz {self.physics.physics_hz} is not a multiple of control_hz "
                             f"{self.physics.control_hz}")
        if not self.containers:
            raise ValueError("SimConfig needs at least one container")
