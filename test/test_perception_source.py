"""Source-box perception on analytic frames: sizes, poses, touching boxes, tilted boxes, bad input."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tapnet_perception.face_segmentation import pixels_by_label
from tapnet_perception.rgbd import RgbdFrame
from tapnet_perception.source_perception import over_area, perceive_source
from tapnet_perception.synthetic_rgbd import SyntheticBox, render, top_down_camera

TABLE_Z = 0.75
K, WORLD_T_CAMERA = top_down_camera((0.0, -0.45), TABLE_Z + 1.0)


def pose(xyz, rotation=None) -> np.ndarray:
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = np.eye(3) if rotation is None else rotation.as_matrix()
    world_T_box[:3, 3] = xyz
    return world_T_box


def on_table(size, x, y, yaw_deg=0.0, **look) -> SyntheticBox:
    return SyntheticBox(size, pose((x, y, TABLE_Z + size[2] / 2), Rotation.from_euler("z", yaw_deg, degrees=True)),
                        **look)


def perceive(*boxes):
    return perceive_source(render(list(boxes), K, WORLD_T_CAMERA, TABLE_Z))


def test_perceive_source__single_box_gives_its_size_and_pose():
    result = perceive(on_table((0.20, 0.12, 0.10), 0.02, -0.43, yaw_deg=30))
    assert result.status == "ok" and len(result.boxes) == 1
    box = result.boxes[0]
    np.testing.assert_allclose(box.size, [0.20, 0.12, 0.10], atol=0.002)
    np.testing.assert_allclose(box.world_T_box[:3, 3], [0.02, -0.43, TABLE_Z + 0.05], atol=0.002)
    yaw = np.degrees(np.arctan2(box.world_T_box[1, 0], box.world_T_box[0, 0])) % 180
    assert yaw == pytest.approx(30, abs=0.5)
    assert box.world_T_box[2, 2] == pytest.approx(1.0, abs=1e-3)
    assert box.uncertain.tolist() == [False, False, True]  # the height is inferred from the table


@pytest.mark.parametrize("look", [dict(rgb=None), dict(rgb=(190, 150, 100), border_fraction=0.05)])
def test_perceive_source__touching_boxes_of_one_height_are_two_boxes(look):
    first = dict(look, rgb=look["rgb"] or (220, 60, 60))
    second = dict(look, rgb=look["rgb"] or (60, 200, 90))
    result = perceive(on_table((0.16, 0.12, 0.10), 0.0, -0.51, **first),
                      on_table((0.12, 0.10, 0.10), 0.0, -0.51 + 0.06 + 0.05 + 0.0005, **second))
    assert len(result.boxes) == 2
    centres = sorted(b.world_T_box[1, 3] for b in result.boxes)
    np.testing.assert_allclose(centres, [-0.51, -0.3995], atol=0.004)


def test_perceive_source__touching_boxes_of_two_colours_get_their_own_sizes():
    result = perceive(on_table((0.16, 0.12, 0.10), 0.0, -0.51, rgb=(220, 60, 60)),
                      on_table((0.12, 0.10, 0.10), 0.0, -0.3995, rgb=(60, 200, 90)))
    sizes = sorted(np.round(b.size[:2], 3).tolist() for b in result.boxes)
    np.testing.assert_allclose(sizes, [[0.12, 0.10], [0.16, 0.12]], atol=0.002)


def test_perceive_source__tilted_box_gives_its_tilt_and_yaw():
    rotation = Rotation.from_euler("zx", [25, 20], degrees=True)
    box = SyntheticBox((0.18, 0.14, 0.08), pose((0.0, -0.45, TABLE_Z + 0.12), rotation))
    result = perceive(box)
    assert len(result.boxes) == 1
    found = result.boxes[0].world_T_box[:3, :3]
    truth = rotation.as_matrix()
    assert abs(found[:, 2] @ truth[:, 2]) == pytest.approx(1.0, abs=2e-4)  # top normal within about 1 degree
    assert abs(found[:, 0] @ truth[:, 0]) == pytest.approx(1.0, abs=2e-4)
    np.testing.assert_allclose(result.boxes[0].size[:2], [0.18, 0.14], atol=0.002)


def test_perceive_source__box_cut_by_the_image_border_is_flagged():
    result = perceive(on_table((0.20, 0.20, 0.10), 0.0, -0.45 - 0.52))  # half out of the image on the right
    assert result.status == "partial_view"
    assert result.boxes[0].truncated and result.boxes[0].uncertain[:2].any()


def test_perceive_source__empty_table_has_no_boxes():
    assert perceive().status == "no_boxes"


def _frame(depth=None, K_=K, color=None):
    frame = render([on_table((0.2, 0.1, 0.1), 0.0, -0.45)], K, WORLD_T_CAMERA, TABLE_Z)
    return RgbdFrame(frame.color if color is None else color, frame.depth if depth is None else depth, K_,
                     WORLD_T_CAMERA, TABLE_Z)


@pytest.mark.parametrize("frame, message", [
    (_frame(depth=np.full((480, 640), np.nan, np.float32)), "depth pixels have a return"),
    (_frame(depth=np.zeros((480, 640), np.float32)), "depth pixels have a return"),
    (_frame(K_=np.array([[600, 0, 639.5], [0, 600, 479.5], [0, 0, 1.0]]) * [[2], [2], [1]]), "principal point"),
    (_frame(color=np.zeros((240, 320, 3), np.uint8)), "differ in size"),
])
def test_perceive_source__bad_input_is_a_status_not_a_crash(frame, message):
    result = perceive_source(frame)
    assert result.status.startswith("bad_input:") and message in result.status
    assert result.boxes == []


def test_perceive_source__box_on_a_larger_box_stands_on_its_top_not_on_the_table():
    lower = on_table((0.30, 0.26, 0.10), 0.0, -0.45, rgb=(60, 120, 200))
    upper = SyntheticBox((0.16, 0.12, 0.08), pose((0.02, -0.44, TABLE_Z + 0.14)), rgb=(220, 60, 60))
    result = perceive(lower, upper)
    top = max(result.boxes, key=lambda b: b.world_T_box[2, 3])
    np.testing.assert_allclose(top.size, [0.16, 0.12, 0.08], atol=0.003)
    assert top.uncertain.tolist() == [False, False, True]


def test_perceive_source__depth_noise_of_a_far_sensor_still_gives_the_box():
    frame = render([on_table((0.20, 0.12, 0.10), 0.02, -0.43, yaw_deg=30)], K, WORLD_T_CAMERA, TABLE_Z)
    noise = np.random.default_rng(0).normal(0.0, 0.005, frame.depth.shape).astype(np.float32)  # 5 mm
    result = perceive_source(RgbdFrame(frame.color, frame.depth + noise, K, WORLD_T_CAMERA, TABLE_Z))
    assert result.status == "ok" and len(result.boxes) == 1
    np.testing.assert_allclose(result.boxes[0].size[:2], [0.20, 0.12], atol=0.004)


def test_over_area__keeps_only_boxes_centred_over_the_source_area():
    """Two boxes in one frame, one over the source area and one beside it (the container's, say)."""
    found = perceive(on_table((0.12, 0.10, 0.08), -0.12, -0.45), on_table((0.12, 0.10, 0.08), 0.15, -0.45)).boxes
    assert len(found) == 2
    kept = over_area(found, (-0.3, -0.6), (0.0, -0.3))
    assert len(kept) == 1 and kept[0].world_T_box[0, 3] == pytest.approx(-0.12, abs=0.01)


def test_pixels_by_label__lists_each_labels_pixels_in_order_and_skips_the_background():
    labels = np.random.default_rng(4).integers(0, 6, (30, 40))
    labels[labels == 3] = 0  # a label with no pixels still gets its (empty) entry
    got = pixels_by_label(labels)
    assert len(got) == labels.max()
    for label, index in enumerate(got, start=1):
        np.testing.assert_array_equal(index, np.flatnonzero(labels.ravel() == label))
    assert pixels_by_label(np.zeros((4, 4), int)) == []
