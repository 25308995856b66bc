"""The simulator's stand-in for holding a picked box over the measuring camera, measured by perception."""
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_perception.held_box import measure_held_box
from tapnet_perception.rgbd import RgbdFrame
from tapnet_sim.cell import Cell
from tapnet_sim.config import SimConfig
from tapnet_sim.frames import translation


def test_show_held_box__perception_measures_the_true_extents_and_the_pile_stays_put():
    config = SimConfig()
    sizes = np.array([[60, 45, 30], [50, 40, 70], [35, 30, 40]])
    with Cell(config, prefer_egl=False) as cell:
        cell.scene.add_boxes_stacked(sizes, np.random.default_rng(4))
        truth = cell.scene.boxes()
        box = max(truth, key=lambda b: _top_face_centre(b)[2])  # the highest: its top is free
        up = int(np.argmax(np.abs(box.world_T_box[2, :3])))  # the local axis nearest world z
        tip = np.eye(4)
        tip[:3, :3] = _z_along(box.world_T_box[:3, :3], up)
        tip[:3, 3] = _top_face_centre(box)
        before = [b.world_T_box for b in cell.scene.boxes()]
        frame, world_T_tip = cell.show_held_box(box.box_id, tip)
        after = [b.world_T_box for b in cell.scene.boxes()]
        camera = cell.cameras["held_box"]
        measured = measure_held_box(RgbdFrame(frame.color, frame.depth, camera.K, camera.world_T_camera, -10.0),
                                    world_T_tip)
    assert measured.status == "ok"
    grasp_axis_extent = box.size_m[up]
    across = sorted(np.delete(box.size_m, up), reverse=True)
    np.testing.assert_allclose(measured.size, [*across, grasp_axis_extent], atol=0.003)
    np.testing.assert_allclose(np.array(after), np.array(before), atol=1e-9)


def _z_along(rotation: np.ndarray, up: int) -> np.ndarray:
    """A tip rotation whose z points down into the box along its local axis `up` (a right-handed frame)."""
    down = -rotation[:, up] * np.sign(rotation[2, up])
    x = rotation[:, (up + 1) % 3]
    return np.column_stack([x, np.cross(down, x), down])


def _top_face_centre(box) -> np.ndarray:
    """(3,) centre of the face of ``box`` (a BoxTruth) that looks most upward."""
    up = int(np.argmax(np.abs(box.world_T_box[2, :3])))
    return box.world_T_box[:3, 3] + box.world_T_box[:3, up] * np.sign(box.world_T_box[2, up]) * box.size_m[up] / 2


def test_show_held_box__measured_sides_are_unbiased_so_they_round_to_their_grid_units():
    # a bias of a millimetre put most measured sides over a whole 4 mm unit, planned a unit larger. The cup
    # sits on the face perception saw, so the box hangs a degree or so off the tip's axis (as in the cell)
    rng = np.random.default_rng(7)
    errors = []
    with Cell(prefer_egl=False) as cell:
        camera = cell.cameras["held_box"]
        for _ in range(12):
            units = rng.integers(15, 75, 3)
            box = cell.scene.spawn_box(units, translation((0.0, -0.45, 0.751 + units[2] * 0.002)))
            tip = np.eye(4)
            tip[:3, :3] = Rotation.from_rotvec(rng.normal(0.0, 0.02, 3)).as_matrix() @ np.diag([1.0, -1.0, -1.0])
            tip[:3, 3] = cell.scene.world_T_box(box)[:3, 3] + [*rng.uniform(-0.02, 0.02, 2), units[2] * 0.002]
            frame, world_T_tip = cell.show_held_box(box, tip)
            measured = measure_held_box(RgbdFrame(frame.color, frame.depth, camera.K, camera.world_T_camera, -10.0),
                                        world_T_tip)
            true = np.append(sorted(units[:2] * 0.004, reverse=True), units[2] * 0.004)
            errors.append(measured.size - true)
            cell.scene.remove_last_box()
    errors = 1e3 * np.array(errors)
    assert np.abs(errors).max() < 1.5
    assert np.all(np.abs(errors.mean(axis=0)) < 0.4), errors.mean(axis=0)
