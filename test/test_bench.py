"""End-to-end runs of the benchmark commands, and their handling of bad input."""
import json
import os

import pytest

from tapnet_policy import bench, physics_check, speed_bench
from tapnet_policy.instances import InstanceFile, make_instances, save_instances


def test_bench__generated_run_writes_schema_and_render(tmp_path, capsys):
    out, render = tmp_path / "r.json", tmp_path / "png"
    assert bench.main(["--generate", "rand", "--count", "3", "--boxes", "12", "--seed", "4",
                       "--target", "multi-last", "--policy", "greedy-ems", "--out", str(out),
                       "--render", str(render), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["summary"]) == {"C", "N_t", "delta_N_t", "packed", "ms_per_decision"}
    assert [r["id"] for r in doc["instances"]] == [f"rand-12-s4-{k:04d}" for k in range(3)]
    assert all(r["packed"] == 12 and r["N_t"] >= 1 and 0 < r["C"] <= 1 for r in doc["instances"])
    assert doc["summary"]["packed"]["mean"] == 12.0
    assert sorted(os.listdir(render)) == [f"rand-12-s4-{k:04d}.png" for k in range(3)]
    assert "delta_N_t" in capsys.readouterr().out


def test_bench__same_seed_same_result(tmp_path):
    docs = []
    for name in ("a.json", "b.json"):
        bench.main(["--generate", "ppsg", "--count", "2", "--boxes", "10", "--seed", "1",
                    "--policy", "random", "--out", str(tmp_path / name), "--quiet"])
        docs.append(json.loads((tmp_path / name).read_text())["instances"])
    assert docs[0] == docs[1]


def test_bench__instance_file_round_trip(tmp_path):
    path = tmp_path / "inst.json"
    save_instances(path, InstanceFile(sets={"tiny": make_instances("fix", 2, 8, 0)}))
    out = tmp_path / "r.json"
    assert bench.main(["--instances", str(path), "--set", "tiny", "--out", str(out), "--quiet"]) == 0
    assert len(json.loads(out.read_text())["instances"]) == 2


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(format="other/v9"), "format"),
    (lambda d: d["sets"]["tiny"][0]["boxes"][0].update(size=[120, 10, 10]), "size"),
    (lambda d: d["sets"]["tiny"][1]["boxes"][2].update(size=[10, 0, 10]), "size"),
    (lambda d: d["sets"]["tiny"][0]["boxes"][1].pop("size"), "size"),
])
def test_bench__bad_instance_file_exits_2_and_writes_nothing(tmp_path, capsys, edit, message):
    path = tmp_path / "inst.json"
    save_instances(path, InstanceFile(sets={"tiny": make_instances("rand", 2, 5, 0)}))
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    out = tmp_path / "r.json"
    assert bench.main(["--instances", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "error" in err and message in err
    assert not out.exists()


def test_bench__unknown_policy_exits_2(tmp_path, capsys):
    assert bench.main(["--generate", "rand", "--count", "1", "--policy", "magic", "--quiet"]) == 2
    assert "unknown policy 'magic'" in capsys.readouterr().err


def test_bench__model_runs_only_with_the_packing_corners_it_was_trained_with(tmp_path, capsys):
    """A four-corner model (the Table 11 ablation) under the DBL rule alone would see a different
    action set than it learned on: refused by name, and run when the corners match."""
    import torch
    from tapnet_policy.export import export_actor
    from tapnet_policy.network import NetworkConfig, TapNetPP
    torch.manual_seed(0)
    path = tmp_path / "corners4.pt"
    export_actor(TapNetPP(NetworkConfig()), str(path), {"packing_corners": 4})
    run = ["--generate", "rand", "--count", "2", "--boxes", "8", "--policy", f"tapnet++:{path}", "--quiet"]
    assert bench.main(run) == 2
    assert "trained with 4 packing corner(s); run it with --packing-corners 4" in capsys.readouterr().err
    out = tmp_path / "r.json"
    assert bench.main(run + ["--packing-corners", "4", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["config"]["packing_corners"] == 4 and all(r["packed"] >= 1 for r in doc["instances"])
    assert len(doc["corner_share"]) == 4 and sum(doc["corner_share"]) == pytest.approx(1)


def test_speed_bench__writes_rows(tmp_path):
    out = tmp_path / "speed.json"
    assert speed_bench.main(["--count", "1", "--boxes", "10", "20", "--targets", "single",
                             "--out", str(out)]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert [r["boxes"] for r in rows] == [10, 20] and all(r["step_ms"]["median"] > 0 for r in rows)


def test_physics_check__stable_judgements_hold_in_pybullet():
    """At least 500 placements judged stable; at least 99 % of them stay put in physics."""
    report = physics_check.check_against_physics(episodes=26, boxes=20, seed=11, rejected_per_step=0,
                                                 progress=False)
    assert report.judged_stable >= 500
    assert report.stable_on_boxes >= 150  # enough of them actually stand on other boxes
    assert report.stable_stay_rate >= 0.99
