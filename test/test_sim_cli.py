"""Smoke tests of the two command-line entry points: `tapnet-sim scene` and the benchmark."""
import json
import sys
import types

import cv2
import numpy as np
import pytest

from tapnet_sim import bench, cli
from tapnet_sim.config import SimConfig


@pytest.fixture
def fake_generators(monkeypatch):
    """A stand-in for tapnet_policy.generators (written elsewhere): fixed-range random sizes in units."""
    module = types.ModuleType("tapnet_policy.generators")
    module.generate = lambda kind, n, rng: rng.integers(12, 35, (n, 3))
    module.source_layout = lambda sizes: np.column_stack([np.cumsum(sizes[:, 0]) - sizes[:, 0],
                                                          np.zeros((len(sizes), 2), int)])
    monkeypatch.setitem(sys.modules, "tapnet_policy.generators", module)


def test_cli__scene_writes_both_camera_folders_and_ground_truth(tmp_path, fake_generators):
    assert cli.main(["scene", "--seed", "1", "--boxes", "6", "--out", str(tmp_path), "--look", "cardboard",
                     "--noise"]) == 0
    for camera in ("source", "container"):
        info = json.loads((tmp_path / camera / "camera.json").read_text())
        assert (info["width"], info["height"], info["table_z"]) == (640, 480, 0.75)
        assert len(info["K"]) == 9 and len(info["world_T_camera"]) == 16
        depth = np.load(tmp_path / camera / "depth.npy")
        assert depth.dtype == np.float32 and depth.shape == (480, 640)
        color = cv2.imread(str(tmp_path / camera / "color.png"), cv2.IMREAD_UNCHANGED)
        assert color.dtype == np.uint8 and color.shape == (480, 640, 3)
    truth = json.loads((tmp_path / "ground_truth.json").read_text())
    assert [box["id"] for box in truth["boxes"]] == list(range(6))
    assert all(len(box["world_T_box"]) == 16 for box in truth["boxes"])
    assert sum(box["visible_pixels"]["source"] for box in truth["boxes"]) > 1000
    assert (tmp_path / "overview.png").exists()


def test_cli__layout_puts_boxes_at_the_source_layout_corners(tmp_path, fake_generators):
    assert cli.main(["scene", "--seed", "2", "--boxes", "3", "--out", str(tmp_path), "--layout"]) == 0
    truth = json.loads((tmp_path / "ground_truth.json").read_text())
    sizes = np.array([box["size_units"] for box in truth["boxes"]])
    centres_x = np.array([box["world_T_box"][3] for box in truth["boxes"]])
    area = SimConfig().source
    min_x = area.centre_xy_m[0] - area.size_xy_m[0] / 2
    expected = min_x + 0.004 * (np.cumsum(sizes[:, 0]) - sizes[:, 0] / 2)   # area min corner x, 4 mm a unit
    np.testing.assert_allclose(centres_x, expected, atol=5e-4)


def test_bench__writes_settle_and_render_figures(tmp_path):
    out = tmp_path / "bench.json"
    assert bench.main(["--out", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["settled"] and figures["boxes"] == 20
    assert figures["renderer"] in ("egl", "tiny") and figures["render_both_640x480_s"] > 0
