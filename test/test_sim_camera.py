"""RGBD cameras: frames, projection against the rendered segmentation, depth, noise, errors."""
import dataclasses

import numpy as np
import pytest

from tapnet_sim.camera import CameraError, depth_from_buffer, look_at
from tapnet_sim.cell import Cell
from tapnet_sim.config import CameraConfig, DepthNoiseConfig, SimConfig

LAYOUT_SIZES = np.array([[30, 20, 10], [25, 25, 25], [20, 30, 20], [15, 40, 15]])
LAYOUT_CORNERS = np.array([[0, 0, 0], [50, 0, 0], [0, 50, 0], [100, 95, 0]])


@pytest.fixture(scope="module")
def layout_frames():
    """Four separate boxes in the source area, captured by both cameras."""
    with Cell() as cell:
        cell.scene.add_boxes_layout(LAYOUT_SIZES, LAYOUT_CORNERS)
        yield cell, cell.capture("source"), cell.capture("container")


def test_camera__without_segmentation_gives_the_same_colour_and_depth_and_no_mask(layout_frames):
    cell, _, _ = layout_frames
    camera = cell.cameras["source"]
    # Two successive EGL frames of a still scene need not match in colour (shadows): compare frames 2 and 3.
    camera.capture(cell.scene.box_bodies)
    full = camera.capture(cell.scene.box_bodies)
    rgbd = camera.capture(cell.scene.box_bodies, segmentation=False)
    assert rgbd.segmentation is None and full.segmentation is not None
    np.testing.assert_array_equal(rgbd.depth, full.depth)
    assert np.count_nonzero(np.any(rgbd.color != full.color, axis=-1)) < 0.1 * rgbd.color.shape[0] * rgbd.color.shape[1]


def test_look_at__is_a_rotation_with_up_world_at_the_image_top():
    world_T_camera = look_at((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    R = world_T_camera[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1])   # optical axis points down
    np.testing.assert_allclose(R[:, 1], [-1, 0, 0])   # image down is world -x (up_world is +x)
    np.testing.assert_allclose(R[:, 0], [0, -1, 0])   # right-handed: image right is world -y


def test_look_at__up_parallel_to_view_raises():
    with pytest.raises(CameraError, match="parallel"):
        look_at((0, 0, 2), (0, 0, 0), (0, 0, 1))


def test_depth_from_buffer__inverts_the_opengl_depth_and_marks_far_plane_nan():
    near, far, z = 0.1, 3.0, 0.7
    buffer = (far - far * near / z) / (far - near)
    depth = depth_from_buffer(np.array([buffer, 1.0]), near, far)
    assert depth[0] == pytest.approx(z, abs=1e-6)
    assert np.isnan(depth[1]) and depth.dtype == np.float32


def test_camera__projected_box_centres_land_on_that_box_in_segmentation(layout_frames):
    cell, source, _ = layout_frames
    camera = cell.cameras["source"]
    for box in cell.scene.boxes():
        top_centre = box.world_T_box[:3, 3] + [0, 0, box.size_m[2] / 2]
        u, v, z = camera.project(top_centre[None])[0]
        assert source.segmentation[round(v), round(u)] == box.box_id
        assert source.depth[round(v), round(u)] == pytest.approx(z, abs=1.5e-3)


def test_camera__table_depth_is_the_distance_to_the_table(layout_frames):
    cell, source, _ = layout_frames
    # Camera straight above the table; the centre pixel sees the empty middle of the area: bare table.
    config = cell.config
    height = config.source_camera.eye_m[2] - config.source_camera.target_m[2]
    assert source.depth[240, 320] == pytest.approx(height, abs=1e-3)
    assert source.segmentation[240, 320] == -1
    assert source.color.dtype == np.uint8 and source.color.shape == (480, 640, 3)


def test_camera__container_camera_sees_no_source_box(layout_frames):
    _, _, container = layout_frames
    assert np.all(container.segmentation == -1)
    assert np.nanmin(container.depth) == pytest.approx(1.0 - 0.41, abs=1e-3)   # wall tops: 10 mm floor plate + 0.4 m


def test_camera__looking_at_nothing_raises_naming_the_camera():
    sky = CameraConfig(eye_m=(0.0, 0.0, 2.0), target_m=(0.0, 0.0, 3.0))
    with Cell(dataclasses.replace(SimConfig(), source_camera=sky)) as cell:
        with pytest.raises(CameraError, match="camera 'source' .* sees nothing"):
            cell.capture("source")


def test_depth_noise__is_seeded_with_the_documented_sigma_and_dropout():
    noise = DepthNoiseConfig(dropout=0.01)
    with Cell(dataclasses.replace(SimConfig(), depth_noise=noise)) as cell:
        a = cell.capture("source", np.random.default_rng(7)).depth
        b = cell.capture("source", np.random.default_rng(7)).depth
        c = cell.capture("source", np.random.default_rng(8)).depth
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))
    camera = SimConfig().source_camera
    z = camera.eye_m[2] - camera.target_m[2]
    bare_table = a[200:280, 280:360]
    assert np.nanstd(bare_table) == pytest.approx(noise.sigma0_m + noise.k_per_m * z ** 2, rel=0.15)
    assert np.isnan(a).mean() == pytest.approx(0.01, abs=0.004)


def test_camera__box_pixel_count_matches_its_projected_top_face(layout_frames):
    cell, source, _ = layout_frames
    camera = cell.cameras["source"]
    for box in cell.scene.boxes():
        half = box.size_m / 2
        corners = np.array([[sx * half[0], sy * half[1], half[2], 1.0]
                            for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        u, v, _ = camera.project((corners @ box.world_T_box.T)[:, :3]).T
        top_face_px = 0.5 * abs(np.dot(u, np.roll(v, 1)) - np.dot(v, np.roll(u, 1)))
        # Perspective also shows a sliver of the side faces away from the image centre: more, never less.
        pixels = np.count_nonzero(source.segmentation == box.box_id)
        assert 0.97 * top_face_px < pixels < 1.3 * top_face_px
