"""`tools/paired_difference.py`: per-instance differences of two benchmark runs."""
import importlib.util
import json
from pathlib import Path

import pytest

from tapnet_policy import bench

_spec = importlib.util.spec_from_file_location(
    "paired_difference", Path(__file__).resolve().parents[1] / "tools" / "paired_difference.py")
paired = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paired)


def test_paired_difference__of_two_real_runs_matches_their_instances(tmp_path, capsys):
    files = {}
    for policy in ("greedy-ems", "max-contact"):
        files[policy] = tmp_path / f"{policy}.json"
        assert bench.main(["--generate", "rand", "--count", "4", "--boxes", "10", "--seed", "2",
                           "--policy", policy, "--quiet", "--out", str(files[policy])]) == 0
    out = tmp_path / "d.json"
    assert paired.main([str(files["greedy-ems"]), str(files["max-contact"]), "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    a, b = (json.loads(files[p].read_text()) for p in ("greedy-ems", "max-contact"))
    diffs = [rb["C"] - ra["C"] for ra, rb in zip(a["instances"], b["instances"])]
    assert result["instances"] == 4
    assert result["mean"] == pytest.approx(sum(diffs) / 4)
    assert result["higher"] == pytest.approx(sum(d > 0 for d in diffs) / 4)
    assert "B - A" in capsys.readouterr().out


def test_paired_difference__runs_on_other_instances_are_refused():
    a = {"instances": [{"id": "x", "C": 0.5}]}
    b = {"instances": [{"id": "y", "C": 0.6}]}
    with pytest.raises(ValueError, match="different instances"):
        paired.paired_difference(a, b)
    with pytest.raises(ValueError, match="no 'delta_N_t'"):
        paired.paired_difference({"instances": [{"id": "x", "delta_N_t": None}]},
                                 {"instances": [{"id": "x", "delta_N_t": 1.0}]}, key="delta_N_t")


def test_paired_difference__pools_cell_summaries_of_several_seeds(tmp_path, capsys):
    def summary(seed, cs):
        return {"seed": seed, "episodes": [{"episode": e, "C": c} for e, c in enumerate(cs)]}
    files = []
    for name, doc in [("a0", summary(0, [0.5, 0.6])), ("b0", summary(0, [0.55, 0.6])),
                      ("a1", summary(1, [0.4])), ("b1", summary(1, [0.38]))]:
        files.append(tmp_path / f"{name}.json")
        files[-1].write_text(json.dumps(doc))
    out = tmp_path / "d.json"
    assert paired.main([str(f) for f in files] + ["--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["instances"] == 3
    assert result["mean"] == pytest.approx((0.05 + 0.0 - 0.02) / 3)
    assert result["higher"] == pytest.approx(1 / 3) and result["lower"] == pytest.approx(1 / 3)
    with pytest.raises(ValueError, match="in two runs of one side"):
        paired.paired_difference([summary(0, [0.5]), summary(0, [0.6])], [summary(0, [0.5])])
    with pytest.raises(SystemExit):
        paired.main([str(files[0])])
    assert "in pairs" in capsys.readouterr().err
