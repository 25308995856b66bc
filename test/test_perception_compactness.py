"""`tools/perception_compactness.py`: the same boxes packed as perceived and as they are, scored by true volume."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "perception_compactness", Path(__file__).resolve().parents[1] / "tools" / "perception_compactness.py")
compactness = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compactness)

MPU = 0.004
TABLE_Z = 0.75
SIZES_UNITS = np.array([[40, 30, 20], [50, 40, 30], [30, 30, 30]])


def packing(perceived_sizes_m) -> dict:
    """A bench ``packing`` record: the boxes side by side on the table, axis-aligned, found exactly there."""
    true_m = SIZES_UNITS * MPU
    poses = []
    for k, size in enumerate(true_m):
        pose = np.eye(4)
        pose[:3, 3] = [0.3 * k, 0.0, TABLE_Z + size[2] / 2]
        poses.append(pose.ravel().tolist())
    return {"metres_per_unit": MPU, "support_z": TABLE_Z, "free_top": [True, True, False],
            "true_sizes_m": true_m.tolist(), "true_world_T_box": poses,
            "sizes_m": np.asarray(perceived_sizes_m).tolist(), "world_T_box": poses}


def test_perception_compactness__exact_sizes_give_the_true_compactness():
    exact = SIZES_UNITS * MPU + 0.0003  # a fraction of a millimetre over: rounds down to the same units
    scene = compactness.scene_compactness(packing(exact), margin_m=0.0, subset="all")
    expected = SIZES_UNITS.prod(axis=1).sum() / 100 ** 3
    assert scene["C_true"] == pytest.approx(expected)
    assert scene["C_perceived"] == pytest.approx(expected)
    assert scene["too_small"] == 0


def test_perception_compactness__a_box_planned_too_small_does_not_count():
    short = SIZES_UNITS * MPU
    short[1, 2] -= 0.006  # its height seen 6 mm short: planned 2 units too low
    scene = compactness.scene_compactness(packing(short), margin_m=0.0, subset="all")
    assert scene["too_small"] == 1
    assert scene["C_perceived"] == pytest.approx((SIZES_UNITS.prod(axis=1).sum() - 50 * 40 * 30) / 100 ** 3)
    enlarged = compactness.scene_compactness(packing(short), margin_m=0.008, subset="all")
    assert enlarged["too_small"] == 0 and enlarged["C_perceived"] == pytest.approx(scene["C_true"])


def test_perception_compactness__free_tops_subset_packs_only_those():
    scene = compactness.scene_compactness(packing(SIZES_UNITS * MPU), margin_m=0.0, subset="free_tops")
    assert scene["boxes"] == 2
    assert scene["C_true"] == pytest.approx((40 * 30 * 20 + 50 * 40 * 30) / 100 ** 3)


def test_perception_compactness__main_writes_both_subsets(tmp_path):
    bench = tmp_path / "bench.json"
    bench.write_text(json.dumps({"source_scenes": [{"seed": 0, "packing": packing(SIZES_UNITS * MPU)}]}))
    out = tmp_path / "c.json"
    assert compactness.main([str(bench), "--out", str(out)]) == 0
    report = json.loads(out.read_text())["files"][str(bench)]
    assert set(report) == {"free_tops", "all"}
    assert report["all"]["summary"]["C_diff"] == pytest.approx(0.0)
