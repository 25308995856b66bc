"""`tapnet-perception-bench` smoke run: one simulated source scene and one container scene."""
import json

from tapnet_perception.perception_bench import main


def test_perception_bench__one_scene_writes_the_summary(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["--scenes", "1", "--seed", "3", "--boxes", "4", "--container-scenes", "1", "--out", str(out)]) == 0
    summary = json.loads(out.read_text())["summary"]
    for key in ("recall", "precision", "size_err_median_mm", "size_err_p95_mm", "yaw_err_median_deg",
                "precedence_f1", "heightmap_within_1_unit", "ms_per_frame"):
        assert key in summary
    assert 0 <= summary["recall"] <= 1 and summary["heightmap_within_1_unit"] > 0.9
    by_kind = summary["precedence_tp_fp_fn_by_kind"]
    assert set(by_kind) == set(summary["precedence_f1_by_kind"]) == {"MB", "XAB", "YAB", "ZAB", "self"}
    assert [sum(counts[k] for counts in by_kind.values()) for k in range(3)] == summary["precedence_tp_fp_fn"]
